"""Phase portraits and time series (the paper's Fig. 11)."""

from __future__ import annotations

import numpy as np

from ._common import new_axes


def phase_portrait_figure(
    osc,
    sol,
    *,
    ax=None,
    mark_stick: bool = True,
    stick_line: bool = True,
    steady_state: bool = True,
    color=None,
    label=None,
    linewidth: float = 0.9,
):
    r"""Phase portrait $(\xi, \xi')$ of simulated trajectories, stick phases marked.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][] that was simulated.
    - `sol`: a [`jaxfric.Solution`][] saved at many times (`SaveAt(ts=...)`); any batch shape.
    - `ax`: matplotlib axes to draw on (default: a new figure).
    - `mark_stick`: draw the saved points in stick ($w = 0$) thick in red.
    - `stick_line`: draw the stick segment $\xi' = V_0$, $|\xi + 2 D V_0| \le \mu(0)$.
    - `steady_state`: mark the steady sliding state $(\xi_S, 0)$.

    **Returns:** `(fig, ax)`: the matplotlib figure and axes.
    """
    fig, ax = new_axes(ax)
    ys = np.asarray(sol.ys).reshape(-1, np.shape(sol.ys)[-2], 2)
    modes = np.asarray(sol.modes).reshape(-1, np.shape(sol.modes)[-1])
    colors = [color] * len(ys) if color is not None else [None] * len(ys)
    stick_labelled = False
    for k, (y, m) in enumerate(zip(ys, modes)):
        lines = ax.plot(
            y[:, 0], y[:, 1], lw=linewidth, color=colors[k], label=label if k == 0 else None
        )
        if mark_stick and np.any(m == 0):
            stick = np.where(m == 0, y[:, 1], np.nan)
            ax.plot(
                y[:, 0],
                stick,
                lw=3.0,
                color="tab:red",
                solid_capstyle="butt",
                label=None if stick_labelled else "stick",
            )
            stick_labelled = True
        ax.plot(y[0, 0], y[0, 1], "o", ms=3, color=lines[0].get_color())
    V0 = float(osc.V0)
    mu0 = float(osc.mu_static)
    D = float(osc.D)
    if stick_line:
        ax.plot(
            [-mu0 - 2 * D * V0, mu0 - 2 * D * V0],
            [V0, V0],
            ":",
            color="k",
            lw=1.0,
            label=r"stick line $\xi' = V_0$",
        )
    if steady_state:
        ax.plot(float(osc.steady_state()), 0.0, "k+", ms=10, mew=1.5, label=r"steady state $\xi_S$")
    ax.set_xlabel(r"$\xi = x / L$")
    ax.set_ylabel(r"$\xi' = \dot x / (\omega_0 L)$")
    ax.set_title(f"D = {D:.4g}, V0 = {V0:.4g}")
    ax.legend(loc="lower left", fontsize=8)
    return fig, ax


def time_series_figure(osc, sol, *, ax=None, index=0):
    r"""Position $\xi(\tau)$ of one simulated trajectory (`index` into the flattened batch),
    stick phases shaded."""
    fig, ax = new_axes(ax)
    ts = np.asarray(sol.ts)
    ys = np.asarray(sol.ys).reshape(-1, len(ts), 2)[index]
    m = np.asarray(sol.modes).reshape(-1, len(ts))[index]
    ax.plot(ts, ys[:, 0], lw=0.9, label=r"$\xi$")
    ax.plot(ts, ys[:, 1], lw=0.9, label=r"$\xi'$")
    ax.fill_between(
        ts,
        0,
        1,
        where=m == 0,
        color="tab:red",
        alpha=0.15,
        transform=ax.get_xaxis_transform(),
        label="stick",
    )
    ax.set_xlabel(r"$\tau = \omega_0 t$")
    ax.legend(fontsize=8)
    return fig, ax
