r"""The averaged amplitude equation $A' = g(A)$ (eqs. 15-18, 34) for any friction law:
quadrature on the circle (split at the stick-line kinks beyond $V_0$) and the closed forms of
the exponential, rational and cubic laws.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._friction import _float_array, Cubic, ExponentialDecay, RationalDecay
from .._oscillator import BeltOscillator
from ._common import (
    batch_shape,
    check_method,
    check_nodes,
    check_osc,
    dtype_of,
    flatten,
    map_points,
    unflatten,
)
from ._cubic import _local_K


def _gauss_legendre(n: int, dtype):
    x, w = np.polynomial.legendre.leggauss(n)
    return jnp.asarray(x, dtype), jnp.asarray(w, dtype)


# ----------------------------------------------------------------------------- g(A)
def _friction_average_quadrature(osc: BeltOscillator, A: Array, n: int, branch="both") -> Array:
    r"""$\frac{1}{2\pi}\int [F(V_0 - A\cos t) - \mu(V_0)]\cos t\,dt$ for scalar `A >= 0`.

    `branch="slide"` / `"cross"` evaluate only the formula of $A \le V_0$ / $A > V_0$, for
    callers that know on which side `A` lies (the other formula would be discarded anyway).
    """
    law, V0 = osc.law, osc.V0
    dtype = jnp.result_type(A, dtype_of(osc))
    muV = law(V0)
    sliding = A <= V0
    if branch == "slide":
        return _slide_average(osc, A, n, dtype, muV)
    if branch == "cross":
        return _cross_average(osc, A, n, dtype, muV)
    slide = _slide_average(osc, jnp.where(sliding, A, jnp.zeros_like(A)), n, dtype, muV)
    cross = _cross_average(osc, jnp.where(sliding, 2 * V0, A), n, dtype, muV)
    return jnp.where(sliding, slide, cross)


def _slide_average(osc, A, n, dtype, muV):
    """Sliding branch (w >= 0 on the whole circle): trapezoid on the circle."""
    t = jnp.arange(n, dtype=dtype) * (2 * jnp.pi / n)
    c = jnp.cos(t)
    return jnp.mean((osc.law(osc.V0 - A * c) - muV) * c)


def _cross_average(osc, A_c, n, dtype, muV):
    """Crossing branch: [0, pi] split at the kink t_k = arccos(V0/A) (integrand even in t)."""
    law, V0 = osc.law, osc.V0
    x, wq = _gauss_legendre(n, dtype)
    tk = jnp.arccos(V0 / A_c)
    t1 = tk * (x + 1) / 2
    c1 = jnp.cos(t1)
    p1 = tk / 2 * jnp.sum(wq * (-law(A_c * c1 - V0) - muV) * c1)  # w < 0: F = -mu(|w|)
    t2 = tk + (jnp.pi - tk) * (x + 1) / 2
    c2 = jnp.cos(t2)
    p2 = (jnp.pi - tk) / 2 * jnp.sum(wq * (law(V0 - A_c * c2) - muV) * c2)
    return (p1 + p2) / jnp.pi


def _friction_average_sliding(osc: BeltOscillator, A: Array, n: int) -> Array:
    """As the quadrature, but with the forward-slip law mu(w) for every w (no sign switch)."""
    law, V0 = osc.law, osc.V0
    dtype = jnp.result_type(A, dtype_of(osc))
    t = jnp.arange(n, dtype=dtype) * (2 * jnp.pi / n)
    c = jnp.cos(t)
    return jnp.mean((law(V0 - A * c) - law(V0)) * c)


def _friction_average_closed(osc: BeltOscillator, A: Array, method: str, n_terms) -> Array:
    law, V0 = osc.law, osc.V0
    if isinstance(law, ExponentialDecay):
        gamma = law.dmu * jnp.exp(-law.alpha * V0)
        x = law.alpha * A
        if method == "series":
            # eq. (18): sum_k alpha^(2k-1) <C^2k> A^(2k-1) / ((2k-1)! 2 pi)
            #         = sum_k (x/2)^(2k-1) / (k! (k-1)!)
            total = jnp.zeros_like(x)
            for k in range(1, int(n_terms) + 1):
                total = total + (x / 2) ** (2 * k - 1) / (math.factorial(k) * math.factorial(k - 1))
            return gamma * total
        return gamma * jax.scipy.special.i1(x)
    if isinstance(law, RationalDecay):
        # (1/2pi) int dmu cos t / (a - b cos t) dt = dmu b / (s (a + s)), s = sqrt(a^2 - b^2)
        a = 1.0 + law.alpha * V0
        b = law.alpha * A
        s2 = a**2 - b**2
        ok = s2 > 0
        s = jnp.sqrt(jnp.where(ok, s2, 1.0))
        return jnp.where(ok, law.dmu * b / (s * (a + s)), jnp.nan)
    if isinstance(law, Cubic):
        K = _local_K(osc)
        return -(K[0] - 2 * osc.D) * A / 2 - 3 * K[2] * A**3 / 8
    raise ValueError(f"no closed form for {type(law).__name__}")  # pragma: no cover


def _rate_scalar(
    osc: BeltOscillator, A: Array, method: str, n_nodes: int, n_terms, branch="both"
) -> Array:
    A = jnp.asarray(A)
    sgn = jnp.where(A < 0, -1.0, 1.0).astype(jnp.result_type(A, float))
    a = jnp.abs(A)
    if method == "quadrature":
        if branch == "slide" and isinstance(osc.law, (ExponentialDecay, Cubic)):
            # the closed form is the same integral, to rounding, at a fraction of the cost
            fr = _friction_average_closed(osc, a, "closed", None)
        else:
            fr = _friction_average_quadrature(osc, a, n_nodes, branch)
    elif method == "sliding":
        fr = _friction_average_sliding(osc, a, n_nodes)
    else:
        fr = _friction_average_closed(osc, a, method, n_terms)
    return sgn * (-osc.D * a + fr)


def amplitude_rate(
    osc: BeltOscillator,
    A: ArrayLike,
    *,
    method: str = "quadrature",
    n_nodes: int = 64,
    n_terms: int | None = None,
) -> Array:
    r"""The averaged amplitude equation $A' = g(A)$ (eqs. 15-18, 34), elementwise in `A`.

    $$g(A) = -D A + \frac{1}{2\pi}\int_0^{2\pi}\big[\operatorname{sign}(w)\mu(|w|) - \mu(V_0)\big]
    \cos\theta\, d\theta, \qquad w = V_0 - A\cos\theta.$$

    Closed forms (`method="closed"`), exact on the sliding branch $A \le V_0$:

    - exponential law: $g = -DA + \gamma I_1(\alpha A)$, $\gamma = \Delta\mu\, e^{-\alpha V_0}$;
    - rational law: $g = -DA + \Delta\mu\, b / (s (a + s))$ with $a = 1 + \alpha V_0$,
      $b = \alpha A$, $s = \sqrt{a^2 - b^2}$ (NaN for $b \ge a$);
    - cubic law: $g = -K_1 A / 2 - 3 K_3 A^3 / 8$ (eq. 34).

    `method="series"` is the paper's eq. (18) truncated after `n_terms` terms (exponential law).

    For $A > V_0$ the harmonic orbit would cross the stick line; such amplitudes are invalid
    (cond. 3) and there are two ways to continue $g$: `method="quadrature"` uses
    $\operatorname{sign}(w)\mu(|w|)$ (the Filippov right-hand side: $g$ then drops steeply just
    above $V_0$, which produces a spurious root there, flagged invalid), while
    `method="sliding"` (trapezoid, any law) and the closed forms continue the forward-slip law
    $\mu(w)$ to $w < 0$, as the paper's analysis of section 4 does (the borders B1/B2 of Fig. 15
    refer to this continuation). Both agree for $A \le V_0$. $g$ is extended to $A < 0$ as an
    odd function.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][]; with batched fields (arrays for `D`, `V0` or
      law fields) $g$ is evaluated for each oscillator of the batch.
    - `A`: amplitudes (any shape).
    - `method`: `"quadrature"` (any law), `"sliding"` (any law, analytic continuation beyond
      $V_0$), `"closed"` or `"series"`.
    - `n_nodes`: quadrature nodes (trapezoid on the circle; Gauss-Legendre per smooth piece).
    - `n_terms`: number of series terms for `method="series"`.

    **Returns:** $g(A)$, shape `A.shape` (the batch shape + `A.shape` for a batched `osc`,
    the values of `jax.vmap` over the batch).
    """
    check_osc(osc)
    check_method(method, osc, n_terms)
    check_nodes(n_nodes)
    return rate(osc, A, method, n_nodes, n_terms)


def _node_cost(method, n_nodes):
    """Elements of the widest intermediate of one g(A) evaluation."""
    return 3 * int(n_nodes) if method in ("quadrature", "sliding") else 1


def _rate_point(A, osc, method, n_nodes, n_terms):
    return _rate_scalar(osc, A, method, n_nodes, n_terms)


def _slope_point(A, osc, method, n_nodes, n_terms):
    return jax.grad(lambda a: _rate_scalar(osc, a, method, n_nodes, n_terms))(A)


def _rate_all(osc, A, method, n_nodes, n_terms):
    return jnp.vectorize(lambda a: _rate_scalar(osc, a, method, n_nodes, n_terms))(A)


def _slope_all(osc, A, method, n_nodes, n_terms):
    return jnp.vectorize(lambda a: _slope_point(a, osc, method, n_nodes, n_terms))(A)


def _evaluate(point, every, osc, A, method, n_nodes, n_terms):
    """`point` at every amplitude, or `every` over `A` for each oscillator of a batch; in
    chunks of bounded size (output shape: the batch shape + `A.shape`)."""
    A = _float_array(A)
    statics = (method, int(n_nodes), n_terms)
    cost = _node_cost(method, n_nodes)
    shape = batch_shape(osc)
    if shape == ():
        if A.size * cost <= (1 << 20):
            return _evaluate_small(point, osc, A, statics)
        flat = map_points(point, A.reshape(-1), osc, statics, cost=cost)
        return flat.reshape(A.shape)
    flat = map_points(every, flatten(osc, shape), A, statics, cost=cost * max(A.size, 1))
    return unflatten(flat, shape)


@eqx.filter_jit
def _evaluate_small(point, osc, A, statics):
    return jnp.vectorize(lambda a: point(a, osc, *statics))(A)


def rate(osc, A, method, n_nodes, n_terms):
    """g(A) for an oscillator or a batch (no input checks)."""
    return _evaluate(_rate_point, _rate_all, osc, A, method, n_nodes, n_terms)


def rate_slope(osc, A, method, n_nodes, n_terms):
    """dg/dA for an oscillator or a batch (no input checks)."""
    return _evaluate(_slope_point, _slope_all, osc, A, method, n_nodes, n_terms)


# ----------------------------------------------------------------------------- signs of g(A)
# The cycle search uses the values of g on its scan grid and at its bisection points only
# through their signs. The functions below give those signs at a fraction of the cost of the
# quadrature: the same sums, but with a polynomial cosine (XLA's float64 cosine dominates the
# cost of the crossing branch), together with a bound on how far the value can be from the
# value the quadrature computes; a sign is certain where the value exceeds its bound, and the
# caller evaluates the quadrature itself where it does not.


def _cos_0_pi(t):
    """cos(t) for t in [0, pi], as -sin(t - pi/2) by its Taylor polynomial (error below the
    rounding of t's precision on the whole interval; vectorises, unlike the library
    cosine)."""
    s = t - np.asarray(np.pi / 2, t.dtype)
    s2 = s * s
    # p(s^2) = sin(s) / s up to the term s^(top - 1); the remainder is (pi/2)^(top+2)/(top+2)!
    top = 21 if t.dtype == jnp.float64 else 13
    p = jnp.full_like(s, (-1.0) ** ((top - 1) // 2) / math.factorial(top))
    for k in range(top - 2, 0, -2):
        p = p * s2 + np.asarray((-1.0) ** ((k - 1) // 2) / math.factorial(k), t.dtype)
    return -s * p


def has_fast_signs(law) -> bool:
    """Whether `rate_sign_parts` supports the law: it needs bounds of mu and mu' for w >= 0,
    which the exponential and rational laws give (mu between mu_inf and mu_inf + dmu,
    |mu'| <= alpha |dmu|)."""
    return isinstance(law, (ExponentialDecay, RationalDecay))


def _sign_bound(osc, A, n, dtype, muV):
    """A bound of the distance between the quadrature's value of the friction average at `A`
    and the value of `_cross_parts` / `_slide_parts`. Each sum has `n` terms of size at most
    `|mu - mu(V0)| <= |mu_inf| + |dmu| + |mu(V0)|`: a term rounds by a few units of the last
    place of that size (mu, the difference, the product), the sum by at most `n` units; the
    cosines of `_cross_parts` differ from the library's by a few units, which moves a term
    by at most `alpha |dmu| A` times as much (|mu'| <= alpha |dmu|); in a lower precision
    `dtype` the inputs round too, by the same relative amount (the kink angle, ill-conditioned
    near V0, is computed in the full precision). Twice that for the two sums, and a margin
    of 2."""
    law = osc.law
    size = jnp.abs(law.mu_inf) + jnp.abs(law.dmu) + 2 * jnp.abs(muV)
    return 4 * (n + 16) * jnp.finfo(dtype).eps * (size + jnp.abs(law.alpha * law.dmu) * A)


def _cross_parts(osc, A_c, n, dtype, muV, work=None):
    """`_cross_average` with the polynomial cosine (see `_sign_bound`), evaluated in the
    precision `work` if given (the kink angle in `dtype`: it is ill-conditioned near V0)."""
    law, V0 = osc.law, osc.V0
    tk = jnp.arccos(V0 / A_c)
    if work is not None:
        cast = lambda x: jnp.asarray(x).astype(work)
        law = jax.tree.map(cast, law)
        V0, A_c, muV, tk, dtype = cast(V0), cast(A_c), cast(muV), cast(tk), work
    x, wq = _gauss_legendre(n, dtype)
    # (the barrier keeps XLA from recomputing arccos at every node of a fused loop)
    tk = jax.lax.optimization_barrier(tk)
    c1 = _cos_0_pi(tk * (x + 1) / 2)
    c2 = _cos_0_pi(tk + (jnp.pi - tk) * (x + 1) / 2)
    # the node sums as matrix-vector products (faster than XLA's fused reductions here)
    p1 = tk / 2 * (((-law(A_c * c1 - V0) - muV) * c1) @ wq)  # w < 0: F = -mu(|w|)
    p2 = (jnp.pi - tk) / 2 * (((law(V0 - A_c * c2) - muV) * c2) @ wq)
    return (p1 + p2) / jnp.pi


def _slide_parts(osc, A, n, dtype, muV):
    """`_slide_average` as a matrix-vector product (see `_sign_bound`)."""
    t = jnp.arange(n, dtype=dtype) * (2 * jnp.pi / n)
    c = jnp.cos(t)
    return ((osc.law(osc.V0 - A * c) - muV) * c) @ jnp.full((n,), 1 / n, dtype)


def _alias_bound(osc, A, n, dtype):
    r"""A bound of |trapezoid - closed form| of the exponential law's sliding average: the
    `n`-point trapezoid rule adds $\gamma \sum_{k \ge 1} (I_{kn-1} + I_{kn+1})(\alpha A)$ to
    $\gamma I_1(\alpha A)$, at most $4 \gamma I_{n-1}$ while $\alpha A \le n/2$, with
    $I_\nu(x) \le (x/2)^\nu e^{x^2/(4(\nu+1))} / \nu!$ (infinite beyond)."""
    law = osc.law
    x = jnp.abs(law.alpha) * A
    nu = n - 1
    log_i = nu * jnp.log(x / 2) + x**2 / (4 * (nu + 1)) - math.lgamma(nu + 1)
    gamma = jnp.abs(law.dmu) * jnp.exp(-law.alpha * osc.V0)
    return jnp.where(x <= n / 2, 4 * gamma * jnp.exp(log_i), jnp.inf).astype(dtype)


def rate_sign_parts(osc, a, n_nodes, branch, work=None):
    """`(v, bound)` for one amplitude `a > 0`: `v` is within `bound` of the value of
    `_rate_scalar(osc, a, "quadrature", n_nodes, None, branch)`, so where `|v| > bound` the
    two have the same sign. `branch="cross"` needs `a > V0`, `"slide"` `a <= V0` (the same
    as `"both"` there); `"both"` picks the branch as the quadrature does (below V0, for the
    exponential law, from the closed form with the trapezoid's aliasing bound). `work` (a dtype, `"cross"` only) evaluates the node sums
    in that precision, with the bound of that precision."""
    dtype = jnp.result_type(a, dtype_of(osc))
    muV = osc.law(osc.V0)
    damp = -osc.D * a
    alias = jnp.zeros((), dtype)
    sums = dtype
    if branch == "cross":
        fr = _cross_parts(osc, a, n_nodes, dtype, muV, work).astype(dtype)
        sums = dtype if work is None else work
    elif branch == "slide" and isinstance(osc.law, ExponentialDecay):
        fr = _friction_average_closed(osc, a, "closed", None)
        alias = _alias_bound(osc, a, n_nodes, dtype)
    elif branch == "slide":
        fr = _slide_parts(osc, a, n_nodes, dtype, muV)
    else:
        sliding = a <= osc.V0
        a_sl = jnp.where(sliding, a, jnp.zeros_like(a))
        if isinstance(osc.law, ExponentialDecay):
            sl = _friction_average_closed(osc, a_sl, "closed", None)
            alias = jnp.where(sliding, _alias_bound(osc, a_sl, n_nodes, dtype), 0.0)
        else:
            sl = _slide_parts(osc, a_sl, n_nodes, dtype, muV)
        cr = _cross_parts(osc, jnp.where(sliding, 2 * osc.V0, a), n_nodes, dtype, muV)
        fr = jnp.where(sliding, sl, cr)
    eps = jnp.finfo(dtype).eps
    bound = _sign_bound(osc, a, n_nodes, sums, muV).astype(dtype)
    bound = bound + 4 * eps * (jnp.abs(damp) + jnp.abs(fr))
    return damp + fr, bound + alias
