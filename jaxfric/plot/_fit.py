"""Figures of friction-law fits: data, fitted curve, confidence band, residuals."""

from __future__ import annotations

import numpy as np

from ._common import plt


def fit_figure(
    fit,
    w,
    mu,
    *,
    ax=None,
    fig=None,
    speed_unit: str = "m/s",
    speed_factor: float = 1.0,
    level: float = 0.95,
    n_grid: int = 300,
    others=(),
    title: str | None = None,
):
    r"""Measured friction curve with the fitted law, its confidence band, and residuals.

    Upper panel: the data $(w_i, \mu_i)$, the fitted $\mu(w;\hat\theta)$ and its pointwise
    `level` confidence band from the delta method ([`jaxfric.FitResult.predict`][]); lower
    panel: the residuals $\mu(w_i;\hat\theta) - \mu_i$ with $\pm 2s$ lines.

    **Arguments:**

    - `fit`: an unbatched [`jaxfric.FitResult`][].
    - `w`, `mu`: the data (speeds in the law's unit).
    - `fig`: a matplotlib figure to draw into (default: a new one).
    - `speed_unit`, `speed_factor`: the axis shows `w * speed_factor` labelled `speed_unit`
      (e.g. `"mm/s"`, `1e3` for data read in m/s).
    - `level`: confidence level of the band; `n_grid`: points of the curve.
    - `others`: further `FitResult`s drawn as dashed curves (e.g. from `compare_laws`).
    - `title`: optional figure title.

    - `ax`: optional axes to draw on: a pair `(data, residuals)`, or one axes (no residual
      panel); default: a new figure with both (or two new panels of `fig`).

    **Returns:** `(fig, (ax, axr))`: the figure and the data and residual axes (`axr` is None
    when one axes was given).
    """
    w = np.asarray(w, dtype=float)
    mu = np.asarray(mu, dtype=float)
    if ax is not None:
        ax, axr = (ax, None) if not isinstance(ax, (tuple, list)) else tuple(ax)
        fig = ax.figure
    else:
        if fig is None:
            fig = plt.figure(figsize=(6.4, 5.6), layout="constrained")
        ax, axr = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1.2])
    lo = 0.0 if w.min() >= 0 else w.min()
    grid = np.linspace(min(lo, w.min()), w.max(), n_grid)
    m, lower, upper = (np.asarray(a) for a in fit.predict(grid, level=level))
    x = grid * speed_factor
    name = type(fit.law).__name__
    ax.fill_between(x, lower, upper, color="C1", alpha=0.3, lw=0, label=f"{level:.0%} band")
    ax.plot(x, m, color="C1", lw=1.6, label=f"fit: {name}")
    for k, other in enumerate(others):
        ax.plot(
            x,
            np.asarray(other.law(grid)),
            ls="--",
            lw=1.0,
            color=f"C{k + 2}",
            label=type(other.law).__name__,
        )
    ax.plot(w * speed_factor, mu, "o", ms=3.5, color="C0", label="data")
    ax.set_ylabel(r"friction coefficient $\mu$")
    ax.legend(fontsize="small")
    params = ", ".join(
        f"{n} = {float(v):.4g} ± {float(s):.2g}"
        for n, v, s in zip(fit.names, fit.values, fit.stderr)
    )
    ax.set_title(title or params, fontsize="small")
    if axr is None:
        ax.set_xlabel(f"sliding speed w [{speed_unit}]")
        return fig, (ax, None)
    res = np.asarray(fit.residuals)
    s = float(fit.sigma)
    axr.axhline(0.0, color="k", lw=0.8)
    axr.axhline(2 * s, color="0.5", lw=0.8, ls=":")
    axr.axhline(-2 * s, color="0.5", lw=0.8, ls=":")
    axr.plot(w * speed_factor, res, "o", ms=3, color="C0")
    axr.set_ylabel("residual")
    axr.set_xlabel(f"sliding speed w [{speed_unit}]")
    return fig, (ax, axr)
