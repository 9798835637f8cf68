r"""Figures of the averaging analysis: parameter maps and averaged bifurcation diagrams
(the paper's Figs. 7/13, 9, 10, 12/15, 14, 16, 17). Each takes a data Module of
`jaxfric._averaging` and returns the matplotlib `Figure`."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from ._common import new_axes, plt


_QUADRANT_COLORS = ["#cfe8cf", "#cfd8f0", "#f5e3c0", "#f3c9c9"]  # S/x, S/U, U/S, U/x
_QUADRANT_NAMES = ["S/x", "S/U", "U/S", "U/x"]
_KIND_COLORS = {
    -2: "#e8a0a0",
    -1: "#f3c9c9",
    0: "#dddddd",
    1: "#cfe8cf",
    2: "#a8d8a8",
}
_KIND_NAMES = {
    -2: "unstable node",
    -1: "unstable focus",
    0: "center",
    1: "stable focus",
    2: "stable node",
}


def amplitude_rate_figure(av, A=None, *, ax=None, title: str | None = None):
    r"""The amplitude growth $A' = g(A)$ of an [`jaxfric.Averaging`][] (Figs. 7, 13), with its
    stationary amplitudes (filled: stable, open: unstable) and the validity limit $A = V_0$.

    **Arguments:** `av`; `A` (amplitudes to draw, default 400 points on `av.amplitude_range`);
    `ax`; `title`. **Returns:** `(fig, ax)`.
    """
    fig, ax = new_axes(ax)
    lo, hi = (float(x) for x in np.asarray(av.amplitude_range))
    A = np.linspace(0.0, hi, 400) if A is None else np.asarray(A)
    g = np.asarray(av.rate(A))
    ax.plot(A, g, "k-", lw=1.5, label="$A' = g(A)$")
    ax.axhline(0.0, color="0.6", lw=0.8)
    V0 = float(av.oscillator.V0)
    ax.axvline(V0, color="tab:red", ls=":", lw=1.0, label="$A = V_0$ (stick line)")
    st0 = bool(av.steady_state_stable)
    ax.plot([0.0], [0.0], "o", color="k", mfc="k" if st0 else "w", zorder=5)
    for c in av.cycles:
        a = float(c.amplitude)
        ax.plot(
            [a], [0.0], "o", color="tab:blue", mfc="tab:blue" if bool(c.stable) else "w", zorder=5
        )
    ax.set_xlabel("amplitude $A$")
    ax.set_ylabel("$A'$")
    ax.set_title(title or f"averaged amplitude equation ({av.hopf_type} Hopf)")
    ax.legend(loc="best", fontsize=8)
    return fig, ax


def stability_map_figure(smap, *, ax=None, levels: int = 21, title: str | None = None):
    r"""Fig. 9: filled contours of $f = K_1 = 2D + \mu'(V_0)$ over a
    [`jaxfric.StabilityMap`][], with cond. 2 ($f = 0$, Hopf border, black), cond. 1 and 4
    ($f = \pm 2$, white) and cond. 3 ($A_2 = V_0$, dashed).

    **Returns:** `(fig, ax)`.
    """
    fig, ax = new_axes(ax)
    x, y = np.asarray(smap.x), np.asarray(smap.y)
    f = np.asarray(smap.extended_damping)
    cs = ax.contourf(x, y, f, levels=levels, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="$f = 2D + \\mu'(V_0)$")
    if np.nanmin(f) < 0 < np.nanmax(f):
        c2 = ax.contour(x, y, f, levels=[0.0], colors="k", linewidths=1.8)
        ax.clabel(c2, fmt={0.0: "cond. 2"}, fontsize=8)
    for lev, name in ((2.0, "cond. 1"), (-2.0, "cond. 4")):
        if np.nanmin(f) < lev < np.nanmax(f):
            c = ax.contour(x, y, f, levels=[lev], colors="w", linewidths=1.4)
            ax.clabel(c, fmt={lev: name}, fontsize=8)
    margin = np.asarray(smap.cycle_margin)
    if np.any(np.isfinite(margin)) and np.nanmin(margin) < 0 < np.nanmax(margin):
        # no cycle found: on the side where the cycles live it lies beyond the search range
        # (margin < 0), on the other side there is none (margin > 0)
        side = np.nanmean(np.where(np.isfinite(margin), np.sign(f), np.nan)) >= 0
        filler = np.where((f > 0) == side, -1.0, 1.0)
        m = np.where(np.isfinite(margin), margin, filler)
        c3 = ax.contour(x, y, m, levels=[0.0], colors="w", linestyles="--", linewidths=1.4)
        ax.clabel(c3, fmt={0.0: "cond. 3"}, fontsize=8)
    ax.set_xlabel(smap.x_name)
    ax.set_ylabel(smap.y_name)
    ax.set_title(title or "parameter map (Fig. 9)")
    return fig, ax


def _draw_branches(ax, diagram, *, show_V0=True):
    p = np.asarray(diagram.values)
    A = np.asarray(diagram.amplitudes)
    st = np.asarray(diagram.stable)
    va = np.asarray(diagram.valid)
    s0 = np.asarray(diagram.steady_state_stable)
    # steady state A = 0
    ax.plot(p, np.where(s0, 0.0, np.nan), "k-", lw=2.0, label="steady state, stable")
    ax.plot(p, np.where(~s0, 0.0, np.nan), "k--", lw=2.0, label="steady state, unstable")
    first = {"stable": True, "unstable": True}
    for j in range(A.shape[1]):
        for stable, ls, key in ((True, "-", "stable"), (False, "--", "unstable")):
            y = np.where((st[:, j] == stable) & va[:, j], A[:, j], np.nan)
            if np.any(np.isfinite(y)):
                ax.plot(
                    p,
                    y,
                    ls,
                    color="tab:blue",
                    lw=1.6,
                    label=f"cycle, {key}" if first[key] else None,
                )
                first[key] = False
            yi = np.where((st[:, j] == stable) & ~va[:, j], A[:, j], np.nan)
            if np.any(np.isfinite(yi)):
                ax.plot(p, yi, ls, color="0.65", lw=1.0)
    if show_V0:
        ax.plot(p, np.asarray(diagram.V0), ":", color="tab:red", lw=1.0, label="$A = V_0$ (B1)")
    ax.set_xlabel(diagram.parameter)
    ax.set_ylabel("amplitude $A$")


def averaged_bifurcation_figure(
    diagram, *, ax=None, show_V0: bool = True, title: str | None = None
):
    r"""Fig. 14: averaged bifurcation diagram from a [`jaxfric.AveragedBifurcationDiagram`][]: the
    steady state $A = 0$ and the cycle amplitudes against the parameter, stable solid,
    unstable dashed; cycles beyond the stick line ($A \ge V_0$, invalid) in grey.

    **Returns:** `(fig, ax)`.
    """
    fig, ax = new_axes(ax)
    _draw_branches(ax, diagram, show_V0=show_V0)
    top = np.nanmax(np.concatenate([np.asarray(diagram.V0).ravel() * 1.3, [1e-3]]))
    ax.set_ylim(-0.03 * top, top)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "averaged bifurcation diagram (Fig. 14)")
    return fig, ax


def averaged_section_figure(diagram, *, ax=None, title: str | None = None):
    r"""Fig. 10: a section through the parameter map (e.g. $D$ varied at constant $\alpha$):
    bands coloured by the type of the steady state (node/focus, stable/unstable; cond. 1, 2, 4)
    with the averaged cycle amplitudes on top, from a [`jaxfric.AveragedBifurcationDiagram`][].

    **Returns:** `(fig, ax)`.
    """
    fig, ax = new_axes(ax)
    p = np.asarray(diagram.values)
    codes = np.asarray(diagram.portrait_code)
    edges = np.concatenate([[p[0]], (p[1:] + p[:-1]) / 2, [p[-1]]])
    seen = set()
    i = 0
    while i < len(p):
        j = i
        while j + 1 < len(p) and codes[j + 1] == codes[i]:
            j += 1
        c = int(codes[i])
        ax.axvspan(
            edges[i],
            edges[j + 1],
            color=_KIND_COLORS[c],
            alpha=0.8,
            lw=0,
            label=_KIND_NAMES[c] if c not in seen else None,
        )
        seen.add(c)
        i = j + 1
    _draw_branches(ax, diagram)
    top = np.nanmax(np.concatenate([np.asarray(diagram.V0).ravel() * 1.3, [1e-3]]))
    ax.set_ylim(-0.03 * top, top)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(title or "phase-portrait types along a section (Fig. 10)")
    return fig, ax


def quadrant_map_figure(qmap, *, ax=None, title: str | None = None):
    r"""Figs. 12/15: the $(K_1, K_3)$ plane coloured by the codes S/x, S/U, U/S, U/x of a
    [`jaxfric.QuadrantMap`][], with the validity borders B1 ($A_2 = V_0$) and B2 ($A_2 = R$).

    **Returns:** `(fig, ax)`.
    """
    fig, ax = new_axes(ax)
    K1, K3 = np.asarray(qmap.K1), np.asarray(qmap.K3)
    code = np.asarray(qmap.code)
    ax.pcolormesh(
        K1, K3, code, cmap=ListedColormap(_QUADRANT_COLORS), vmin=-0.5, vmax=3.5, shading="auto"
    )
    invalid = np.asarray(qmap.validity_code) > 0
    if np.any(invalid):
        ax.contourf(K1, K3, invalid.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
    k = np.linspace(K1.min(), K1.max(), 200)
    for fn, name, ls in (
        (qmap.border_B1, "B1 ($A_2 = V_0$)", "-"),
        (qmap.border_B2, "B2 ($A_2 = R$)", "--"),
    ):
        y = np.asarray(fn(k))
        if np.all(np.isfinite(y)):
            ax.plot(k, y, "k", ls=ls, lw=1.2, label=name)
    ax.axhline(0, color="k", lw=0.8)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(K1.min(), K1.max())
    ax.set_ylim(K3.min(), K3.max())
    handles = [Patch(color=c, label=n) for c, n in zip(_QUADRANT_COLORS, _QUADRANT_NAMES)]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="best", fontsize=8)
    ax.set_xlabel("$K_1$")
    ax.set_ylabel("$K_3$")
    ax.set_title(title or "steady state / cycle (Figs. 12, 15)")
    return fig, ax


def friction_plane_map_figure(fmap, *, ax=None, title: str | None = None):
    r"""Fig. 17: a section $k_2 =$ const of friction-parameter space from a
    [`jaxfric.FrictionPlaneMap`][]: the codes as in Fig. 12, and the lines $S_1 = 0$ (Hopf
    border) and $S_2 = 0$; cycles exist only in the wedge between them.

    **Returns:** `(fig, ax)`.
    """
    fig, ax = new_axes(ax)
    k1, k3 = np.asarray(fmap.k1), np.asarray(fmap.k3)
    ax.pcolormesh(
        k1,
        k3,
        np.asarray(fmap.code),
        cmap=ListedColormap(_QUADRANT_COLORS),
        vmin=-0.5,
        vmax=3.5,
        shading="auto",
    )
    S1, S2 = np.asarray(fmap.S1), np.asarray(fmap.S2)
    if S1.min() < 0 < S1.max():
        ax.contour(k1, k3, S1, levels=[0.0], colors="k", linewidths=1.6)
        ax.plot([], [], "k-", label="$S_1 = 0$ (Hopf border)")
    if S2.min() < 0 < S2.max():
        ax.contour(k1, k3, S2, levels=[0.0], colors="k", linestyles="--", linewidths=1.2)
        ax.plot([], [], "k--", label="$S_2 = 0$ ($K_3 = 0$)")
    handles = [Patch(color=c, label=n) for c, n in zip(_QUADRANT_COLORS, _QUADRANT_NAMES)]
    handles += ax.get_legend_handles_labels()[0]
    ax.legend(handles=handles, loc="best", fontsize=8)
    ax.set_xlabel("$k_1$")
    ax.set_ylabel("$k_3$")
    ax.set_title(title or f"friction parameters at $k_2$ = {float(fmap.k2):g} (Fig. 17)")
    return fig, ax


def friction_planes_figure(
    planes, *, limits=((-2, 2), (-2, 2), (-2, 2)), point=None, ax=None, title: str | None = None
):
    r"""Fig. 16: the planes $S_1 = 0$ and $S_2 = 0$ of a [`jaxfric.FrictionPlanes`][] in the
    space $(k_1, k_2, k_3)$ (3-D axes), optionally with a parameter point `point = (k1, k2, k3)`
    and its signed distance $S_1$.

    **Returns:** `(fig, ax)`.
    """
    if ax is None:
        fig = plt.figure(figsize=(6.5, 5.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    else:
        fig = ax.figure
    (a0, a1), (b0, b1), (c0, c1) = limits
    k2, k3 = np.meshgrid(np.linspace(b0, b1, 12), np.linspace(c0, c1, 12))
    n1 = np.asarray(planes.normal1)
    c1v = float(planes.offset1)
    k1 = -(n1[1] * k2 + n1[2] * k3 + c1v) / n1[0]
    k1 = np.where((k1 >= a0) & (k1 <= a1), k1, np.nan)
    ax.plot_surface(k1, k2, k3, color="tab:blue", alpha=0.45)
    g1, g2 = np.meshgrid(np.linspace(a0, a1, 2), np.linspace(b0, b1, 2))
    ax.plot_surface(g1, g2, np.zeros_like(g1), color="tab:orange", alpha=0.35)
    if point is not None:
        p = np.asarray(point, float)
        ax.scatter([p[0]], [p[1]], [p[2]], color="k")
        ax.text(p[0], p[1], p[2], f"  $S_1$ = {float(planes.S1(p)):.3g}", fontsize=8)
    ax.set_xlabel("$k_1$")
    ax.set_ylabel("$k_2$")
    ax.set_zlabel("$k_3$")
    ax.set_xlim(a0, a1)
    ax.set_ylim(b0, b1)
    ax.set_zlim(c0, c1)
    ax.set_title(title or "planes $S_1 = 0$ (blue) and $S_2 = 0$ (orange) (Fig. 16)")
    return fig, ax
