r"""The one search for fixed points of a return map $P$ on the section (sliding cycles).

Both the shooting of [`jaxfric.find_limit_cycles`][] (the high-order map) and the attractor
search of the basins (the labeller's own numerical map, so that the interval table is exact
for the labels) use these two steps:

1. `sign_changes`: the brackets where $F(A) = P(A) - A$ changes sign on a vectorised grid
   (one return-map evaluation of all grid points at once).
2. `polish`: all brackets at once, either by a safeguarded Newton iteration with the
   derivative $P'(A) - 1$ (Newton steps that leave their bracket are replaced by bisection) or,
   for a map without a derivative, by multisection: every evaluation splits each bracket into
   as many sub-intervals as the evaluation's lanes allow.

The evaluator is a numpy function of a 1-D array of amplitudes; padding to fixed sizes is its
own business (so that a compiled map is reused).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def sign_changes(grid: np.ndarray, F: np.ndarray, ok: np.ndarray) -> list[int]:
    """Indices `i` with a sign change (or a zero at the left end) of `F` on `[grid[i],
    grid[i + 1]]`, both ends valid; a zero at a grid point is reported once."""
    idx = [
        i
        for i in range(len(grid) - 1)
        if ok[i] and ok[i + 1] and (F[i] == 0 or np.sign(F[i]) != np.sign(F[i + 1]))
    ]
    return [i for i in idx if not (F[i + 1] == 0 and i + 1 in idx)]


def polish_newton(
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    *,
    rtol: float,
    atol: float,
    max_iter: int = 40,
) -> np.ndarray:
    """Safeguarded Newton in the brackets `[a, b]` (`fa = F(a)`); `evaluate(x) -> (F, F')`.

    **Returns:** the roots (same shape as `a`)."""
    x = 0.5 * (a + b)
    sa = np.sign(fa)
    for _ in range(max_iter):
        F, dF = evaluate(x)
        F = np.where(np.isfinite(F), F, np.nan)
        left = np.sign(F) == sa
        a = np.where(left, x, a)
        b = np.where(left, b, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - F / dF
        inside = np.isfinite(xn) & (xn > np.minimum(a, b)) & (xn < np.maximum(a, b))
        xn = np.where(inside, xn, 0.5 * (a + b))
        xn = np.where(F == 0, x, xn)
        step = np.abs(xn - x)
        x = xn
        if np.all(step <= rtol * np.abs(x) + atol):
            break
    return x


def polish_multisection(
    evaluate: Callable[[np.ndarray], np.ndarray],
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    *,
    lanes: int,
    rtol: float = 1e-14,
    max_rounds: int = 40,
) -> np.ndarray:
    r"""Shrink all brackets `[a, b]` (`fa = F(a)`, a sign change inside) together: each
    evaluation of `F` (`evaluate(x) -> F`, NaN where undefined) at `lanes` points splits every
    bracket into `lanes // len(a) + 1` parts and keeps the part with the sign change. Stops
    when every bracket is narrower than `rtol * max(1, b)`.

    **Returns:** the bracket midpoints."""
    a, b, fa = (np.array(x, float) for x in (a, b, fa))
    k = len(a)
    if k == 0:
        return a
    m = max(1, lanes // k)
    frac = np.arange(1, m + 1) / (m + 1)
    for _ in range(max_rounds):
        if np.all(b - a < rtol * np.maximum(1.0, b)):
            break
        pts = a[:, None] + (b - a)[:, None] * frac[None, :]
        F = np.asarray(evaluate(pts.ravel())).reshape(k, m)
        # the first sub-point whose sign differs from the left end closes the bracket
        diff = ~(np.sign(F) == np.sign(fa)[:, None])
        j = np.where(diff.any(axis=1), np.argmax(diff, axis=1), m)
        rows = np.arange(k)
        lo = np.where(j > 0, pts[rows, np.maximum(j - 1, 0)], a)
        flo = np.where(j > 0, F[rows, np.maximum(j - 1, 0)], fa)
        hi = np.where(j < m, pts[rows, np.minimum(j, m - 1)], b)
        a, b, fa = lo, hi, flo
    return 0.5 * (a + b)
