"""Basin-of-attraction figures: the basin map with its attractors, and the sweep plot."""

from __future__ import annotations

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.patches import Patch

from .. import averaging, SLIDING_CYCLE
from .._basins._codes import label_name
from ._common import new_axes


_COLORS = {
    -1: "#bdbdbd",  # unresolved
    1: "#9ecae1",  # steady sliding
    2: "#fdae6b",  # stick-slip
    3: "#636363",  # diverged
}
_CYCLE_COLORS = ["#a1d99b", "#c994c7", "#fee391", "#9e9ac8", "#fc9272", "#74c476", "#bcbddc"]


def _color(label):
    if label >= SLIDING_CYCLE:
        return _CYCLE_COLORS[(label - SLIDING_CYCLE) % len(_CYCLE_COLORS)]
    return _COLORS[label]


def basin_map_figure(bm, ax=None, *, averaged=True, cycles: bool = True, legend=True):
    r"""Draw a basin map with the stick line $\xi' = V_0$, the steady state, the computed
    cycles (dashed: unstable), the stick-slip orbit, and the first-order averaged cycle
    (the circle of radius $A$ around $(\xi_S, 0)$, from `jf.averaging`).

    **Arguments:**

    - `bm`: a [`jaxfric.BasinMap`][] (grid, samples or states).
    - `ax`: optional matplotlib axes. `averaged`, `cycles`, `legend`: what to overlay;
      `averaged` may also be the [`jaxfric.Averaging`][] of `bm.osc` (default method) computed
      before, drawn instead of calling `jf.averaging` again.

    **Returns:** `(fig, ax)`: the matplotlib figure and axes.
    """
    fig, ax = new_axes(ax)
    labs = sorted(set(np.unique(bm.labels).tolist()))
    att = bm.attractors
    if bm.kind == "grid":
        codes = np.array(labs)
        idx = np.searchsorted(codes, bm.labels)
        cmap = ListedColormap([_color(c) for c in codes])
        norm = BoundaryNorm(np.arange(len(codes) + 1) - 0.5, len(codes))
        dx = (bm.xg[-1] - bm.xg[0]) / max(len(bm.xg) - 1, 1) / 2
        dv = (bm.vg[-1] - bm.vg[0]) / max(len(bm.vg) - 1, 1) / 2
        ax.imshow(
            idx.T,
            origin="lower",
            extent=(bm.xg[0] - dx, bm.xg[-1] + dx, bm.vg[0] - dv, bm.vg[-1] + dv),
            aspect="auto",
            cmap=cmap,
            norm=norm,
            interpolation="nearest",
        )
    else:
        for c in labs:
            m = bm.labels == c
            ax.scatter(bm.states[m, 0], bm.states[m, 1], s=4, color=_color(c), lw=0)
    V0 = float(bm.parameters["V0"])
    ax.axhline(V0, color="k", lw=1.2, label=r"stick line $\xi' = V_0$")
    xs = att.steady_state[0]
    ax.plot([xs], [0.0], "k+", ms=10, mew=2, label=r"steady state $(\xi_S, 0)$")
    if cycles:
        for c in att.cycles:
            ls = "-" if c.stable else "--"
            ax.plot(
                c.orbit[:, 0],
                c.orbit[:, 1],
                ls,
                color="C3",
                lw=1.4,
                label=f"{'stable' if c.stable else 'unstable'} cycle A = {c.section_amplitude:.4g}",
            )
        if att.stick_slip.exists:
            o = att.stick_slip.orbit
            ax.plot(o[:, 0], o[:, 1], "-", color="saddlebrown", lw=1.2, label="stick-slip cycle")
    given = None if isinstance(averaged, bool | int | None) else averaged
    if given is not None or averaged:
        try:
            av = averaging(bm.osc) if given is None else given
            th = np.linspace(0, 2 * np.pi, 200)
            first = True
            for cyc in av.cycles:
                if not bool(getattr(cyc, "valid", True)):
                    continue
                A = float(cyc.amplitude)
                ax.plot(
                    xs + A * np.sin(th),
                    A * np.cos(th),
                    ":",
                    color="k",
                    lw=1.2,
                    label="averaged cycle (1st order)" if first else None,
                )
                first = False
        except Exception:  # averaging not applicable (e.g. law without expansion)
            pass
    ax.set_xlabel(r"$\xi$")
    ax.set_ylabel(r"$\xi'$")
    if bm.kind == "grid":
        ax.set_xlim(bm.xg[0], bm.xg[-1])
        ax.set_ylim(bm.vg[0], bm.vg[-1])
    D = bm.parameters["D"]
    ax.set_title(f"basins, D = {D:.4g}, V0 = {V0:.4g} ({bm.parameters['law']})")
    if legend:
        handles, names = ax.get_legend_handles_labels()
        for c in labs:
            handles.append(Patch(color=_color(c)))
            names.append(f"{label_name(c)} {100 * bm.fraction(c):.1f}%")
        ax.legend(handles, names, fontsize=7, loc="lower left", framealpha=0.85)
    return fig, ax


def basin_sweep_figure(sw, ax=None):
    """Basin fractions (with standard errors when sampled) and the minimal disturbance against
    the swept parameter; the averaged cycle amplitude and the Hopf border overlaid.

    **Arguments:** `sw`: a [`jaxfric.BasinSweep`][]; `ax`: optional axes.

    **Returns:** `(fig, ax)`: the matplotlib figure and axes.
    """
    fig, ax = new_axes(ax)
    x = sw.values
    for k, c in enumerate(sw.label_codes):
        f = sw.fractions[:, k]
        if not np.any(f > 0):
            continue
        e = sw.stderr[:, k]
        ax.plot(x, f, "o-", color=_color(c) if c != 1 else "C0", label=label_name(c))
        if np.all(np.isfinite(e)):
            ax.fill_between(x, f - 2 * e, f + 2 * e, color=_color(c), alpha=0.3)
    ax.set_xlabel(sw.name)
    ax.set_ylabel("basin fraction")
    ax.set_ylim(-0.02, 1.02)
    ax2 = ax.twinx()
    md = np.where(np.isfinite(sw.min_disturbance_exact), sw.min_disturbance_exact, np.nan)
    ax2.plot(x, md, "s--", color="C3", ms=4, label="minimal disturbance (cycle orbit)")
    ax2.plot(x, sw.min_disturbance, "x", color="C3", label="minimal disturbance (map)")
    if np.any(np.isfinite(sw.averaged_amplitude)):
        ax2.plot(x, sw.averaged_amplitude, ":", color="k", label="averaged cycle amplitude")
    ax2.set_ylabel("disturbance / amplitude")
    if np.isfinite(sw.hopf_border):
        ax.axvline(sw.hopf_border, color="k", lw=1, alpha=0.6)
        ax.text(sw.hopf_border, 1.0, " Hopf border", fontsize=8, va="top")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, fontsize=7, loc="center right")
    return fig, ax
