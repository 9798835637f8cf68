r"""Numerical bifurcation diagrams (the paper's Fig. 14, with the exact periodic orbits)."""

from __future__ import annotations

import numpy as np

from ._common import new_axes


def numerical_bifurcation_figure(
    diagram,
    *,
    ax=None,
    quantity: str = "velocity_amplitude",
    averaged: bool = True,
    stick_slip: bool = True,
    show_V0: bool = True,
    title: str | None = None,
):
    r"""Draw a [`jaxfric.NumericalBifurcationDiagram`][]: sliding-cycle branches from shooting
    and continuation (stable solid, unstable dashed, parts touching $w = 0$ dotted), the
    stick-slip cycle, the first-order averaged amplitudes (thin grey, when available), the
    steady state ($A = 0$, stable solid / unstable dashed), the Hopf and grazing points, and the
    stick line level $V_0$.

    **Arguments:**

    - `diagram`: the data from [`jaxfric.numerical_bifurcation_diagram`][].
    - `ax`: matplotlib axes (default: a new figure).
    - `quantity`: `"velocity_amplitude"` (default, $\max|\xi'|$: comparable with the averaged
      amplitude and with $V_0$) or `"section_amplitude"` ($\xi - \xi_S$ on $\xi' = 0$; the
      stick-slip cycle is then drawn with its half position range).
    - `averaged`, `stick_slip`, `show_V0`: switch the overlays.
    - `title`: axes title (default: none).

    **Returns:** `(fig, ax)`: the matplotlib figure and axes.
    """
    if quantity not in ("velocity_amplitude", "section_amplitude"):
        raise ValueError(
            f"quantity must be 'velocity_amplitude' or 'section_amplitude', got {quantity!r}"
        )
    fig, ax = new_axes(ax)
    name = diagram.parameter_name
    grid = np.asarray(diagram.parameter_grid, float)

    # steady state A = 0: stable where the extended damping is positive (dashed otherwise)
    border = float(diagram.linear_border)
    lo, hi = grid.min(), grid.max()
    for b in diagram.branches:
        p = np.asarray(b.parameter, float)
        if p.size:
            lo, hi = min(lo, p.min()), max(hi, p.max())
    if np.isfinite(border):
        K1_lo_stable = _steady_stable_at(diagram, lo)
        ax.plot([lo, border], [0, 0], "k-" if K1_lo_stable else "k--", lw=1.5)
        ax.plot([border, hi], [0, 0], "k--" if K1_lo_stable else "k-", lw=1.5)
    else:
        ax.plot([lo, hi], [0, 0], "k-" if _steady_stable_at(diagram, lo) else "k--", lw=1.5)

    labelled = set()

    def lab(key, text):
        if key in labelled:
            return None
        labelled.add(key)
        return text

    for b in diagram.branches:
        p = np.asarray(b.parameter, float)
        y = np.asarray(getattr(b, quantity), float)
        st = np.asarray(b.stable, bool)
        touch = np.asarray(b.touches_stick, bool)
        for i in range(len(p) - 1):
            if touch[i] or touch[i + 1]:
                style, key, text = ":", "touch", "sliding cycle (reaches w = 0)"
            elif st[i] and st[i + 1]:
                style, key, text = "-", "stable", "stable sliding cycle"
            else:
                style, key, text = "--", "unstable", "unstable sliding cycle"
            ax.plot(p[i : i + 2], y[i : i + 2], style, color="C0", lw=2, label=lab(key, text))
        if np.isfinite(float(b.hopf)):
            ax.plot([float(b.hopf)], [0.0], "o", color="C3", ms=6, label=lab("hopf", "Hopf point"))
        if np.isfinite(float(b.grazing)):
            k = int(np.nanargmin(np.abs(p - float(b.grazing))))
            ax.plot(
                [float(b.grazing)],
                [y[k]],
                "s",
                color="C2",
                ms=6,
                label=lab("graze", "grazing (cycle reaches w = 0)"),
            )
        for f in b.folds:
            k = int(np.nanargmin(np.abs(p - f)))
            ax.plot([f], [y[k]], "^", color="C4", ms=6, label=lab("fold", "fold"))

    if stick_slip and diagram.stick_slip is not None:
        ss = diagram.stick_slip.cycles
        p = np.asarray(diagram.stick_slip.parameter, float)
        ex = np.asarray(ss.exists, bool)
        y = np.asarray(
            ss.amplitude if quantity == "velocity_amplitude" else ss.position_amplitude, float
        )
        y = np.where(ex, y, np.nan)
        ax.plot(p, y, "-", color="C1", lw=2.5, label="stick-slip cycle")

    if averaged and diagram.averaged is not None:
        av = diagram.averaged
        p = np.asarray(av.values, float)
        A = np.asarray(av.amplitudes, float)
        S = np.asarray(av.stable, bool)
        A = np.where(np.asarray(av.valid, bool), A, np.nan)  # only cycles below the stick line
        for j in range(A.shape[1]):
            a = A[:, j]
            if not np.any(np.isfinite(a)):
                continue
            for mask, style in ((S[:, j], "-"), (~S[:, j], "--")):
                if not np.any(mask & np.isfinite(a)):
                    continue
                ax.plot(
                    p,
                    np.where(mask, a, np.nan),
                    style,
                    color="0.55",
                    lw=1,
                    label=lab("av" + style, "averaged" + (" (stable)" if style == "-" else "")),
                )

    if show_V0:
        V0 = np.asarray(diagram.V0, float)
        ax.plot(grid, V0, ":", color="C3", lw=1, label="V0 (w = 0 reached)")

    ax.set_xlabel(name)
    ax.set_ylabel(
        "velocity amplitude max|xi'|" if quantity == "velocity_amplitude" else "amplitude"
    )
    ax.set_ylim(bottom=-0.02 * max(1e-12, float(np.nanmax(np.asarray(diagram.V0, float)))))
    ax.legend(fontsize=8, loc="best")
    if title:
        ax.set_title(title)
    return fig, ax


def _steady_stable_at(diagram, p) -> bool:
    """Stability of the steady state at parameter `p` (extended damping on the grid)."""
    vals = np.asarray(diagram.parameter_grid, float)
    K1 = np.asarray(diagram.extended_damping, float)
    return bool(K1[int(np.argmin(np.abs(vals - p)))] > 0)
