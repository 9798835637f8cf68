r"""Statistics shared by the fits: outcome codes, the Student $t$ quantile and the linearised
covariance with its identifiability diagnosis.

Both `fit_friction` and `fit_trajectory` end with a residual vector $r(\theta)$ and its
Jacobian $J = \partial r/\partial\theta$ at the optimum. `linearised_covariance` turns them into the
covariance $s^2 (J^TJ)^{-1}$ and decides identifiability in one way for both: the Jacobian's
columns are normalised, its singular values $\sigma_1 \ge \dots \ge \sigma_p$ taken, singular
values below the numerical-rank tolerance $\max(n, p)\,\varepsilon\,\sigma_1$ (as
`numpy.linalg.matrix_rank`) count as zero, and the fit is identifiable when the condition
number $\sigma_1/\sigma_p$ is finite and below the caller's threshold.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from .._enum import _entries_doc, _Meta as _EnumMeta


__all__ = [
    "FIT_RESULTS",
    "IdentifiabilityWarning",
    "student_t_quantile",
    "normal_cdf",
    "linearised_covariance",
    "identifiability_message",
    "indistinguishable",
    "result_name",
]


class FIT_RESULTS(optx.RESULTS, metaclass=_EnumMeta):  # pyright: ignore
    """Outcome codes of the fits: the optimistix least-squares outcomes, with their messages.

    A fit result's `result` field is an item of this enumeration; compare it with
    `fit.result == jf.FIT_RESULTS.successful`, read the message with
    `jf.FIT_RESULTS[fit.result]`, and the name with `fit.result_name`.
    """


class IdentifiabilityWarning(UserWarning):
    """The data cannot tell some fitted parameters apart (rank-deficient or badly
    conditioned Jacobian). The message names the parameters."""


_entries_doc(FIT_RESULTS)


def result_name(result: FIT_RESULTS) -> str:
    """Name of an unbatched `FIT_RESULTS` item (`"successful"`, `"max_steps_reached"`, ...)."""
    return FIT_RESULTS.name_of(result)


@jax.jit
def student_t_quantile(p: ArrayLike, df: ArrayLike) -> Array:
    r"""Quantile (inverse CDF) of Student's $t$ distribution with `df` degrees of freedom.

    Solves $F_\nu(t) = p$ with $1 - F_\nu(t) = \tfrac12 I_{\nu/(\nu+t^2)}(\nu/2, 1/2)$ for
    $t \ge 0$ (regularised incomplete beta function, `jax.scipy.special.betainc`) by bisection
    on $x = \nu/(\nu + t^2) \in (0, 1]$, then mirrors for $p < 1/2$. Jittable and vmappable;
    no scipy needed. Accurate to a few ulps of $x$ (about 1e-12 relative in $t$ in float64).

    **Arguments:**

    - `p`: probability in (0, 1).
    - `df`: degrees of freedom, > 0 (need not be an integer).

    **Returns:** the quantile $t_{p,\nu}$, broadcast over `p` and `df`.
    """
    p = jnp.asarray(p)
    df = jnp.asarray(df)
    dtype = jnp.result_type(p, df, float)
    p, df = jnp.broadcast_arrays(p.astype(dtype), df.astype(dtype))
    q = jnp.where(p < 0.5, p, 1.0 - p)  # upper tail of |t|: 1 - F(|t|) = q
    target = 2.0 * q  # I_x(df/2, 1/2) = 2 q, increasing in x

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        below = jax.scipy.special.betainc(0.5 * df, 0.5, mid) < target
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    # 200 halvings of (0, 1] reach the float64 resolution of x
    lo, hi = jax.lax.fori_loop(0, 200, body, (jnp.zeros_like(df), jnp.ones_like(df)))
    x = 0.5 * (lo + hi)
    t = jnp.sqrt(df * (1.0 - x) / x)
    t = jnp.where(p < 0.5, -t, t)
    return jnp.where(p == 0.5, jnp.zeros_like(t), t)


def normal_cdf(x: ArrayLike) -> Array:
    """The standard normal distribution function."""
    return 0.5 * (1.0 + jax.scipy.special.erf(x / jnp.sqrt(2.0)))


def linearised_covariance(
    J: Array, s2: ArrayLike, cond_threshold: ArrayLike
) -> tuple[Array, Array, Array, Array]:
    r"""Covariance and identifiability of a least-squares fit from its Jacobian.

    $(J^TJ)^{-1} = C^{-1} V S^{-2} V^T C^{-1}$ with $C = \mathrm{diag}$(column norms) and
    $J C^{-1} = U S V^T$, computed in this scaled form for stability. Where the scaled
    Jacobian is rank deficient (a zero column, or a singular value below
    $\max(n, p)\,\varepsilon\,\sigma_1$) the condition number is infinite and the
    covariance is `inf`. Jittable; `J` must have at least one column.

    **Arguments:**

    - `J`: Jacobian of the (weighted) residuals, shape `(n, p)`.
    - `s2`: the residual variance factor ($\mathrm{rss}/(n - p)$, or 1 for absolute weights).
    - `cond_threshold`: largest condition number counted as identifiable.

    **Returns:** `(covariance, condition_number, null_direction, identifiable)`: the
    `(p, p)` covariance, the condition number of the column-normalised Jacobian, the right
    singular vector of its smallest singular value (sign fixed so that its largest component
    is positive) and `condition_number < cond_threshold`.
    """
    n, p = J.shape
    dtype = J.dtype
    colnorm = jnp.linalg.norm(J, axis=0)
    safe_norm = jnp.where(colnorm > 0, colnorm, 1.0)
    _, sv, vt = jnp.linalg.svd(J / safe_norm, full_matrices=False)
    rank_tol = max(n, p) * jnp.finfo(dtype).eps * sv[0]
    cond = jnp.where(sv[-1] > rank_tol, sv[0] / jnp.maximum(sv[-1], jnp.finfo(dtype).tiny), jnp.inf)
    cond = jnp.where(jnp.all(colnorm > 0), cond, jnp.inf)
    null = vt[-1]
    null = null * jnp.sign(null[jnp.argmax(jnp.abs(null))])
    vs = vt.T / sv  # (p, p), inf where singular
    cov = s2 * (vs @ vs.T) / (safe_norm[:, None] * safe_norm[None, :])
    cov = jnp.where(jnp.isfinite(cond), cov, jnp.inf)
    return cov, cond, null, cond < cond_threshold


def indistinguishable(names: tuple[str, ...], null_direction: ArrayLike) -> tuple[str, ...]:
    """The parameters with large components (>= 1/4 of the largest) in the near-null
    direction, largest first."""
    v = np.abs(np.asarray(null_direction))
    return tuple(names[i] for i in np.argsort(-v) if v[i] >= 0.25 * v.max())


def identifiability_message(
    names: tuple[str, ...],
    null_direction: ArrayLike,
    correlation: ArrayLike,
    corr_threshold: float = 0.99,
) -> str:
    """Which parameters the data cannot tell apart: the near-null direction of the
    column-scaled Jacobian and the correlations beyond `corr_threshold` (unbatched)."""
    v = np.asarray(null_direction)
    corr = np.asarray(correlation)
    pairs = [
        f"corr({names[i]}, {names[j]}) = {corr[i, j]:+.4f}"
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if np.isfinite(corr[i, j]) and abs(corr[i, j]) >= corr_threshold
    ]
    combo = " ".join(
        f"{'+' if v[i] >= 0 else '-'} {abs(v[i]):.3f} {names[i]}"
        for i in range(len(names))
        if abs(v[i]) >= 0.05
    )
    msg = (
        f"parameters {', '.join(indistinguishable(names, v))} cannot be told apart by these "
        f"data (near-null direction of the column-scaled Jacobian: {combo.lstrip('+ ')}"
    )
    if pairs:
        msg += "; " + ", ".join(pairs)
    return msg + ")"
