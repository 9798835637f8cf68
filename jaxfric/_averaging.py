r"""First-order averaging of the mass-on-a-belt oscillator for any friction law
(THEORY.md sections 5-6, the paper's eqs. (12)-(49)).

With $z = \xi - \xi_S$ the sliding equation is $z'' + z = f(z, z')$,

$$f = -2 D z' + \operatorname{sign}(w)\,\mu(|w|) - \mu(V_0), \qquad w = V_0 - z'.$$

The harmonic ansatz $z = A \sin\theta$, $z' = A\cos\theta$ and first-order averaging give the
amplitude equation (eqs. 15, 34)

$$A' = g(A) = \frac{1}{2\pi}\int_0^{2\pi} f(A\sin\theta, A\cos\theta)\cos\theta\,d\theta
       = -D A + \frac{1}{2\pi}\int_0^{2\pi}\big[F(V_0 - A\cos\theta) - \mu(V_0)\big]\cos\theta\,d\theta,$$

$F(w) = \operatorname{sign}(w)\mu(|w|)$, and $\psi' = 0$ (eq. 19). Everything here is derived
from $g$:

- [`jaxfric.amplitude_rate`][] evaluates $g$ by quadrature for any law, or by a closed form
  (exponential: $-DA + \gamma I_1(\alpha A)$; the paper's series eq. (18); rational; cubic eq. 34);
- [`jaxfric.averaging`][] finds the stationary amplitudes (the steady state $A = 0$ and the limit
  cycles), their stability and validity, and the Hopf type;
- [`jaxfric.hopf_border`][] solves $g'(0) = 0$ for a parameter;
- [`jaxfric.cubic_coefficients`][], [`jaxfric.K_from_k`][], [`jaxfric.k_from_K`][] and
  [`jaxfric.friction_planes`][] are the generalised (cubic) analysis of section 4 (eqs. 33, 47-49);
- [`jaxfric.sensitivities`][] and [`jaxfric.cycle_amplitude`][] differentiate it all;
- [`jaxfric.stability_map`][], [`jaxfric.bifurcation_diagram`][], [`jaxfric.quadrant_map`][],
  [`jaxfric.friction_plane_map`][] are the parameter maps of Figs. 9, 10, 12/15, 14, 16-17 as data
  (the figures are in `jaxfric.plot`).

**Accuracy of the quadrature.** On the sliding branch $A \le V_0$ the integrand is as smooth as
$\mu$ and $2\pi$-periodic; the trapezoidal rule with `n_nodes` points is exact for
trigonometric polynomials of degree `< n_nodes` (so exact for the cubic law, to rounding) and
converges geometrically for analytic laws (exponential, rational, Popp-Stelter). For
$A > V_0$ the motion would cross $w = 0$ (where the real system sticks; the cycle is then
invalid, cond. 3) and $F$ jumps at $|A\cos\theta|$ crossing $V_0$; there the integral is split
at the kinks $\theta_k = \pm\arccos(V_0/A)$ and each smooth piece gets Gauss-Legendre with
`n_nodes` points, again geometrically convergent for analytic laws. Laws with limited
smoothness ([`jaxfric.Tabulated`][]: $C^1$ PCHIP; [`jaxfric.Stribeck`][] with `delta < 1`)
converge algebraically; raise `n_nodes` for them. $g$ is continuous at $A = V_0$ but has an
infinite right slope there.
"""

from __future__ import annotations

import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from ._checks import check_positive, is_concrete
from ._friction import _float_array, AbstractFrictionLaw, Cubic, ExponentialDecay, RationalDecay
from ._oscillator import BeltOscillator


_METHODS = ("quadrature", "sliding", "closed", "series")


# ----------------------------------------------------------------------------- helpers
def _check_osc(osc, name="osc"):
    if not isinstance(osc, BeltOscillator):
        raise TypeError(f"{name} must be a jaxfric.BeltOscillator, got {type(osc).__name__}")


def _check_method(method, osc, n_terms):
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    law = osc.law
    if method == "closed" and not isinstance(law, (ExponentialDecay, RationalDecay, Cubic)):
        raise ValueError(
            f"method='closed': a closed form exists for ExponentialDecay, RationalDecay and "
            f"Cubic laws only, not {type(law).__name__}; use method='quadrature'"
        )
    if method == "series":
        if not isinstance(law, ExponentialDecay):
            raise ValueError(
                f"method='series' (eq. 18) is for ExponentialDecay laws only, not "
                f"{type(law).__name__}"
            )
        if n_terms is None or int(n_terms) < 1:
            raise ValueError(f"method='series' needs n_terms >= 1, got {n_terms!r}")


def _check_nodes(n_nodes):
    if int(n_nodes) != n_nodes or n_nodes < 8:
        raise ValueError(f"n_nodes must be an integer >= 8, got {n_nodes!r}")


def _dtype(osc):
    return jnp.result_type(osc.D, osc.V0, *jax.tree.leaves(osc.law))


def _gauss_legendre(n: int, dtype):
    x, w = np.polynomial.legendre.leggauss(n)
    return jnp.asarray(x, dtype), jnp.asarray(w, dtype)


# ----------------------------------------------------------------------------- g(A)
def _friction_average_quadrature(osc: BeltOscillator, A: Array, n: int) -> Array:
    r"""$\frac{1}{2\pi}\int [F(V_0 - A\cos t) - \mu(V_0)]\cos t\,dt$ for scalar `A >= 0`."""
    law, V0 = osc.law, osc.V0
    dtype = jnp.result_type(A, _dtype(osc))
    muV = law(V0)
    sliding = A <= V0
    # Sliding branch (w >= 0 on the whole circle): trapezoid on the circle.
    t = jnp.arange(n, dtype=dtype) * (2 * jnp.pi / n)
    c = jnp.cos(t)
    A_s = jnp.where(sliding, A, jnp.zeros_like(A))
    slide = jnp.mean((law(V0 - A_s * c) - muV) * c)
    # Crossing branch: split [0, pi] at the kink t_k = arccos(V0/A) (integrand even in t).
    x, wq = _gauss_legendre(n, dtype)
    A_c = jnp.where(sliding, 2 * V0, A)
    tk = jnp.arccos(V0 / A_c)
    t1 = tk * (x + 1) / 2
    c1 = jnp.cos(t1)
    p1 = tk / 2 * jnp.sum(wq * (-law(A_c * c1 - V0) - muV) * c1)  # w < 0: F = -mu(|w|)
    t2 = tk + (jnp.pi - tk) * (x + 1) / 2
    c2 = jnp.cos(t2)
    p2 = (jnp.pi - tk) / 2 * jnp.sum(wq * (law(V0 - A_c * c2) - muV) * c2)
    cross = (p1 + p2) / jnp.pi
    return jnp.where(sliding, slide, cross)


def _friction_average_sliding(osc: BeltOscillator, A: Array, n: int) -> Array:
    """As the quadrature, but with the forward-slip law mu(w) for every w (no sign switch)."""
    law, V0 = osc.law, osc.V0
    dtype = jnp.result_type(A, _dtype(osc))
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


def _rate_scalar(osc: BeltOscillator, A: Array, method: str, n_nodes: int, n_terms) -> Array:
    A = jnp.asarray(A)
    sgn = jnp.where(A < 0, -1.0, 1.0).astype(jnp.result_type(A, float))
    a = jnp.abs(A)
    if method == "quadrature":
        fr = _friction_average_quadrature(osc, a, n_nodes)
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

    - `osc`: the [`jaxfric.BeltOscillator`][].
    - `A`: amplitudes (any shape).
    - `method`: `"quadrature"` (any law), `"sliding"` (any law, analytic continuation beyond
      $V_0$), `"closed"` or `"series"`.
    - `n_nodes`: quadrature nodes (trapezoid on the circle; Gauss-Legendre per smooth piece).
    - `n_terms`: number of series terms for `method="series"`.

    **Returns:** $g(A)$, same shape as `A`.
    """
    _check_osc(osc)
    _check_method(method, osc, n_terms)
    _check_nodes(n_nodes)
    return _rate(osc, A, method, n_nodes, n_terms)


@eqx.filter_jit
def _rate(osc, A, method, n_nodes, n_terms):
    A = _float_array(A)
    f = lambda a: _rate_scalar(osc, a, method, n_nodes, n_terms)
    return jnp.vectorize(f)(A)


@eqx.filter_jit
def _rate_slope(osc, A, method, n_nodes, n_terms):
    A = _float_array(A)
    f = jax.grad(lambda a: _rate_scalar(osc, a, method, n_nodes, n_terms))
    return jnp.vectorize(f)(A)


# ----------------------------------------------------------------------------- cubic (section 4)
def _local_K(osc: BeltOscillator) -> Array:
    d = osc.law.derivatives(osc.V0, 3)
    return jnp.stack([2 * osc.D + d[1], -d[2] / 2, d[3] / 6])


class CubicCoefficients(eqx.Module):
    r"""The coefficients of the standard form $z'' + z = -K_1 z' - K_2 z'^2 - K_3 z'^3$ (eq. 33).

    For the cubic law (eq. 29) these are exact: $K_1 = 2D + k_1 + 2k_2V_0 + 3k_3V_0^2$,
    $K_2 = -(k_2 + 3k_3V_0)$, $K_3 = k_3$. For any other law they are the local cubic expansion
    of the friction about the operating point: $K_1 = 2D + \mu'(V_0)$ (the extended damping),
    $K_2 = -\mu''(V_0)/2$, $K_3 = \mu'''(V_0)/6$.

    Unpacks as a tuple: `K1, K2, K3 = jf.cubic_coefficients(osc)`.
    """

    K1: Array
    K2: Array
    K3: Array

    def __iter__(self):
        return iter((self.K1, self.K2, self.K3))


def cubic_coefficients(osc: BeltOscillator) -> CubicCoefficients:
    r"""$K_1, K_2, K_3$ of eq. (33) for any law (local cubic expansion about $w = V_0$).

    **Arguments:** `osc`, a [`jaxfric.BeltOscillator`][].

    **Returns:** a [`jaxfric.CubicCoefficients`][] (fields `K1`, `K2`, `K3`).
    """
    _check_osc(osc)
    K = _local_K(osc)
    return CubicCoefficients(K1=K[0], K2=K[1], K3=K[2])


def _M(V0):
    V0 = _float_array(V0)
    one, zero = jnp.ones_like(V0), jnp.zeros_like(V0)
    return jnp.stack(
        [
            jnp.stack([one, 2 * V0, 3 * V0**2], -1),
            jnp.stack([zero, -one, -3 * V0], -1),
            jnp.stack([zero, zero, one], -1),
        ],
        -2,
    )


def K_from_k(k: ArrayLike, *, D: ArrayLike, V0: ArrayLike) -> Array:
    r"""The linear map $\kappa = M k + d$ of eq. (47) from friction parameters to averaging
    coefficients.

    $$\begin{pmatrix}K_1\\K_2\\K_3\end{pmatrix} =
      \begin{pmatrix}1 & 2V_0 & 3V_0^2\\ 0 & -1 & -3V_0\\ 0 & 0 & 1\end{pmatrix}
      \begin{pmatrix}k_1\\k_2\\k_3\end{pmatrix} + \begin{pmatrix}2D\\0\\0\end{pmatrix},
      \qquad \det M = -1.$$

    **Arguments:**

    - `k`: dimensionless $(k_1, k_2, k_3)$, shape `(..., 3)`.
    - `D`, `V0`: damping ratio and belt speed (broadcast against `k[..., 0]`).

    **Returns:** $(K_1, K_2, K_3)$, shape `(..., 3)`.
    """
    k = _float_array(k)
    if k.shape[-1:] != (3,):
        raise ValueError(f"k must have shape (..., 3) = (k1, k2, k3), got {k.shape}")
    D, V0 = _float_array(D), _float_array(V0)
    K = jnp.einsum("...ij,...j->...i", _M(V0), k)
    return K.at[..., 0].add(2 * D)


def k_from_K(K: ArrayLike, *, D: ArrayLike, V0: ArrayLike) -> Array:
    r"""Inverse of [`jaxfric.K_from_k`][] (eq. 47): $k = M^{-1}(\kappa - d)$, in closed form

    $k_3 = K_3$, $k_2 = -K_2 - 3 V_0 K_3$, $k_1 = K_1 - 2D - 2V_0 k_2 - 3V_0^2 k_3$.

    **Arguments:** `K` of shape `(..., 3)`, `D`, `V0`. **Returns:** `k`, shape `(..., 3)`.
    """
    K = _float_array(K)
    if K.shape[-1:] != (3,):
        raise ValueError(f"K must have shape (..., 3) = (K1, K2, K3), got {K.shape}")
    D, V0 = _float_array(D), _float_array(V0)
    k3 = K[..., 2]
    k2 = -K[..., 1] - 3 * V0 * k3
    k1 = K[..., 0] - 2 * D - 2 * V0 * k2 - 3 * V0**2 * k3
    return jnp.stack(jnp.broadcast_arrays(k1, k2, k3), -1)


class FrictionPlanes(eqx.Module):
    r"""The planes $S_1 = 0$ ($K_1 = 0$, the Hopf border) and $S_2 = 0$ ($K_3 = 0$) in the space
    of dimensionless friction parameters $k = (k_1, k_2, k_3)$, eqs. (48)-(49), in Hessian normal
    form, so that $S_i(k)$ is the signed distance of $k$ from the plane.

    $S_1(k) = (2D + k_1 + 2V_0 k_2 + 3V_0^2 k_3) / \sqrt{1 + 4V_0^2 + 9V_0^4} = K_1/|n_1|$:
    positive on the side of the origin (for $D > 0$), i.e. where steady sliding is stable.
    $S_2(k) = k_3 = K_3$. Limit cycles exist only in the wedge $S_1 S_2 < 0$ (eq. 38).

    **Fields:** `normal1`, `offset1`, `normal2`, `offset2` with $S_i(k) = n_i\cdot k + c_i$
    ($|n_i| = 1$).
    """

    normal1: Array
    offset1: Array
    normal2: Array
    offset2: Array

    def S1(self, k: ArrayLike) -> Array:
        """Signed distance from the Hopf plane $K_1 = 0$ (eq. 48); `k` of shape `(..., 3)`."""
        return jnp.asarray(k) @ self.normal1 + self.offset1

    def S2(self, k: ArrayLike) -> Array:
        """Signed distance from the plane $K_3 = 0$ (eq. 49); `k` of shape `(..., 3)`."""
        return jnp.asarray(k) @ self.normal2 + self.offset2


def friction_planes(*, D: ArrayLike, V0: ArrayLike) -> FrictionPlanes:
    r"""The planes $S_1$, $S_2$ of eqs. (48)-(49) for scalar `D`, `V0`; see
    [`jaxfric.FrictionPlanes`][]."""
    D, V0 = _float_array(D), _float_array(V0)
    n1 = jnp.stack([jnp.ones_like(V0), 2 * V0, 3 * V0**2])
    norm = jnp.linalg.norm(n1)
    n2 = jnp.stack([jnp.zeros_like(V0), jnp.zeros_like(V0), jnp.ones_like(V0)])
    return FrictionPlanes(
        normal1=n1 / norm, offset1=2 * D / norm, normal2=n2, offset2=jnp.zeros_like(V0)
    )


# ----------------------------------------------------------------------------- stationary amplitudes
def _stick_slip_radius(osc: BeltOscillator) -> Array:
    ze = osc.mu_static - 2 * osc.D * osc.V0 - osc.steady_state()
    return jnp.sqrt(ze**2 + osc.V0**2)


def stick_slip_radius(osc: BeltOscillator) -> Array:
    r"""Harmonic estimate of the size of the stick-slip cycle about the steady state,
    $R = \sqrt{z_e^2 + V_0^2}$ with $z_e = \mu(0) - 2DV_0 - \mu(V_0)$ the stick-exit point
    (THEORY.md section 7) in shifted coordinates.

    This is the border B2 of Fig. 15 as jaxfric reads it (the paper gives no formula): a circle
    $A_2 \ge R$ lies outside the stick-slip cycle. It is a first-order (harmonic) estimate; the
    true stick-slip orbit comes from `jaxfric.stick_slip_cycle`.
    """
    _check_osc(osc)
    return _stick_slip_radius(osc)


VALID = 0
"""Cycle validity code: $A < V_0$ (cond. 3 / eq. 44 holds, the cycle stays in sliding)."""
TOUCHES_STICK = 1
"""Cycle validity code: $V_0 \\le A < R$: between B1 and B2 (Fig. 15); $A$ is no cycle but
still separates regions of different growth in sliding."""
OUTSIDE_STICK_SLIP = 2
"""Cycle validity code: $A \\ge R$, beyond B2 (outside the stick-slip cycle, case x of Fig. 15)."""

_VALIDITY_NAMES = {VALID: "valid", TOUCHES_STICK: "touches stick", OUTSIDE_STICK_SLIP: "outside"}


def _validity_code(A, V0, R):
    return jnp.where(A < V0, VALID, jnp.where(A < R, TOUCHES_STICK, OUTSIDE_STICK_SLIP))


def _solve_amplitudes(osc, lo, hi, method, n_nodes, n_terms, n_scan, n_max):
    """Positive roots of g(A)/A in [lo, hi]: sign-change scan, bisection, Newton polish."""
    dtype = _dtype(osc)
    lo = jnp.asarray(lo, dtype)
    hi = jnp.asarray(hi, dtype)
    h = lambda a: _rate_scalar(osc, a, method, n_nodes, n_terms) / a
    grid = lo + (hi - lo) * jnp.linspace(0.0, 1.0, n_scan, dtype=dtype)
    hv = jax.vmap(h)(grid)
    s = jnp.sign(hv)
    change = (s[:-1] * s[1:] < 0) | ((s[1:] == 0) & (s[:-1] != 0))
    count = jnp.sum(change)
    (idx,) = jnp.nonzero(change, size=n_max, fill_value=0)
    found = jnp.arange(n_max) < count
    a0, b0 = grid[idx], grid[idx + 1]
    fa = hv[idx]

    def bisect(_, carry):
        a, b, fa = carry
        m = (a + b) / 2
        fm = jax.vmap(h)(m)
        left = jnp.sign(fm) == jnp.sign(fa)
        return jnp.where(left, m, a), jnp.where(left, b, m), jnp.where(left, fm, fa)

    a, b, _ = jax.lax.fori_loop(0, 12, bisect, (a0, b0, fa))

    def polish(a, b):
        sol = optx.root_find(
            lambda y, _: h(y),
            optx.Newton(rtol=1e-13, atol=1e-15),
            (a + b) / 2,
            options=dict(lower=a, upper=b),
            max_steps=64,
            throw=False,
        )
        ok = sol.result == optx.RESULTS.successful
        return jnp.where(ok, sol.value, (a + b) / 2)

    roots = jax.vmap(polish)(a, b)
    roots = jnp.where(found, roots, jnp.nan)
    slopes = jax.vmap(jax.grad(lambda a: _rate_scalar(osc, a, method, n_nodes, n_terms)))(
        jnp.where(found, roots, hi)
    )
    slopes = jnp.where(found, slopes, jnp.nan)
    return roots, slopes, found, count


class AveragedCycle(eqx.Module):
    r"""A limit cycle of the averaged system: a positive root $A_2$ of $g$ (eqs. 21, 36).

    **Fields:**

    - `amplitude`: $A_2$ (the cycle $z \approx A_2\sin\tau$, so $A_2$ is both the displacement and
      the velocity amplitude in first order).
    - `slope`: $g'(A_2)$ (eqs. 24-26, 41).
    - `stable`: `slope < 0`.
    - `valid`: $A_2 < V_0$ (cond. 3, eqs. 23, 44): the cycle never reaches the stick line.
    - `validity_code`: [`jaxfric.VALID`][] (0), [`jaxfric.TOUCHES_STICK`][] (1, between the
      borders B1 and B2 of Fig. 15) or [`jaxfric.OUTSIDE_STICK_SLIP`][] (2, beyond B2).
    """

    amplitude: Array
    slope: Array
    stable: Array
    valid: Array
    validity_code: Array

    @property
    def validity(self) -> str:
        """`"valid"`, `"touches stick"` or `"outside"` (see `validity_code`)."""
        return _VALIDITY_NAMES[int(np.asarray(self.validity_code))]


class Averaging(eqx.Module):
    r"""The result of [`jaxfric.averaging`][]: the averaged amplitude equation and what follows.

    **Fields:**

    - `oscillator`: the [`jaxfric.BeltOscillator`][] analysed.
    - `method`, `n_nodes`, `n_terms`: how $g$ is evaluated (see [`jaxfric.amplitude_rate`][]).
    - `amplitude_range`: `(lo, hi)` searched for cycles.
    - `slope_at_zero`: $g'(0) = -(2D + \mu'(V_0))/2 = -K_1/2$ (eqs. 27, 41); negative: the steady
      state is stable.
    - `cubic_coefficient`: $g_3$ in $g = g_1 A + g_3 A^3 + g_5 A^5 + \dots$:
      $g_3 = -\mu'''(V_0)/16 = -3K_3/8$.
    - `fifth_coefficient`: $g_5 = -\mu^{(5)}(V_0)/384$ (decides a degenerate Hopf point).
    - `hopf_type`: `"subcritical"` ($g_3 > 0$: an unstable cycle around the stable steady state
      on the stable side, as for the exponential law), `"supercritical"` ($g_3 < 0$: a stable
      cycle born on the unstable side), or `"degenerate"` ($g_3 = 0$).
    - `cycles`: tuple of [`jaxfric.AveragedCycle`][], by increasing amplitude.
    - `amplitudes`, `slopes`, `found`: the same as fixed-size arrays (NaN-padded; length
      `max_cycles`), usable under `jit`/`vmap`.
    - `n_found`: number of sign changes of $g(A)/A$ in the range (may exceed `max_cycles`).
    - `stick_slip_radius`: the border B2 estimate, [`jaxfric.stick_slip_radius`][].
    """

    oscillator: BeltOscillator
    method: str = eqx.field(static=True)
    n_nodes: int = eqx.field(static=True)
    n_terms: int | None = eqx.field(static=True)
    amplitude_range: Array
    slope_at_zero: Array
    cubic_coefficient: Array
    fifth_coefficient: Array
    hopf_type: str = eqx.field(static=True)
    cycles: tuple
    amplitudes: Array
    slopes: Array
    found: Array
    n_found: Array
    stick_slip_radius: Array

    def rate(self, A: ArrayLike) -> Array:
        """$A' = g(A)$, elementwise (see [`jaxfric.amplitude_rate`][])."""
        return _rate(self.oscillator, A, self.method, self.n_nodes, self.n_terms)

    def rate_slope(self, A: ArrayLike) -> Array:
        """$dg/dA$, elementwise (by autodiff of the quadrature or closed form)."""
        return _rate_slope(self.oscillator, A, self.method, self.n_nodes, self.n_terms)

    @property
    def steady_state_stable(self) -> Array:
        """`g'(0) < 0` (the fixed point A = 0 of the amplitude equation is stable)."""
        return self.slope_at_zero < 0

    def summary(self) -> dict:
        """A JSON-friendly dict of the results (Python floats, bools and strings)."""
        return {
            "method": self.method,
            "slope_at_zero": float(self.slope_at_zero),
            "cubic_coefficient": float(self.cubic_coefficient),
            "hopf_type": self.hopf_type,
            "steady_state_stable": bool(self.steady_state_stable),
            "amplitude_range": [float(x) for x in np.asarray(self.amplitude_range)],
            "stick_slip_radius": float(self.stick_slip_radius),
            "cycles": [
                {
                    "amplitude": float(c.amplitude),
                    "slope": float(c.slope),
                    "stable": bool(c.stable),
                    "valid": bool(c.valid),
                    "validity": c.validity,
                }
                for c in self.cycles
            ],
        }


def _hopf_type(g3, scale):
    g3 = float(np.asarray(g3))
    if abs(g3) <= 1e-13 * max(scale, 1e-300):
        return "degenerate"
    return "subcritical" if g3 > 0 else "supercritical"


def averaging(
    osc: BeltOscillator,
    *,
    amplitude_range: tuple[float, float] | None = None,
    method: str = "quadrature",
    n_nodes: int = 64,
    n_terms: int | None = None,
    n_scan: int = 400,
    max_cycles: int = 8,
    find_cycles: bool = True,
) -> Averaging:
    r"""First-order averaging analysis of steady sliding (sections 3-4 of the paper, any law).

    Stationary amplitudes of $A' = g(A)$: $A_1 = 0$ always (eq. 20); the cycles $A_2 > 0$ are
    the roots of $g(A)/A$ in `amplitude_range`, found by a vectorised sign-change scan on
    `n_scan` points, bisection and a Newton polish (optimistix). A double root that touches
    zero without a sign change (a fold of cycles exactly at this parameter) is not reported.
    Stability from $g'(A_2)$; validity from $A_2 < V_0$ (cond. 3); Hopf type from $g_3$.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][].
    - `amplitude_range`: `(lo, hi)`, default `(1e-6 V0, 2 V0)`; `0 < lo < hi`.
    - `method`, `n_nodes`, `n_terms`: see [`jaxfric.amplitude_rate`][].
    - `n_scan`: grid points of the scan; `max_cycles`: size of the fixed-size arrays.
    - `find_cycles`: `False` skips the cycle search (only $g'(0)$, $g_3$, Hopf type; cheap).

    **Returns:** an [`jaxfric.Averaging`][].

    !!! example

        ```python
        av = jf.averaging(jf.BeltOscillator.paper_example(D=0.04))
        av.hopf_type                 # "subcritical"
        av.cycles[0].amplitude       # unstable cycle, valid (< V0)
        ```
    """
    _check_osc(osc)
    _check_method(method, osc, n_terms)
    _check_nodes(n_nodes)
    if not is_concrete(osc.D) or np.ndim(osc.D) != 0 or np.ndim(osc.V0) != 0:
        raise ValueError(
            "averaging needs a concrete oscillator with scalar D and V0 (use "
            "jaxfric.bifurcation_diagram / stability_map for batches)"
        )
    V0 = float(np.asarray(osc.V0))
    if amplitude_range is None:
        amplitude_range = (1e-6 * V0, 2.0 * V0)
    lo, hi = (float(x) for x in amplitude_range)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ValueError(
            f"amplitude_range must satisfy 0 < lo < hi < inf, got {tuple(amplitude_range)}"
        )
    if int(n_scan) < 3:
        raise ValueError(f"n_scan must be >= 3, got {n_scan}")
    if int(max_cycles) < 1:
        raise ValueError(f"max_cycles must be >= 1, got {max_cycles}")
    if find_cycles:
        core = _averaging_core(
            osc, lo, hi, method, int(n_nodes), n_terms, int(n_scan), int(max_cycles)
        )
    else:
        core = _hopf_core(osc)
    roots, slopes, found, count, g1, g3, g5, R, d1, d3 = core
    scale = abs(float(d3)) + abs(float(d1)) + float(abs(osc.law(osc.V0)))
    hopf_type = _hopf_type(g3, scale / 16)
    cycles = []
    for i in range(int(found.shape[0])):
        if bool(found[i]):
            A = roots[i]
            code = _validity_code(A, osc.V0, R)
            cycles.append(
                AveragedCycle(
                    amplitude=A,
                    slope=slopes[i],
                    stable=slopes[i] < 0,
                    valid=A < osc.V0,
                    validity_code=code,
                )
            )
    return Averaging(
        oscillator=osc,
        method=method,
        n_nodes=int(n_nodes),
        n_terms=n_terms,
        amplitude_range=jnp.asarray([lo, hi], dtype=_dtype(osc)),
        slope_at_zero=g1,
        cubic_coefficient=g3,
        fifth_coefficient=g5,
        hopf_type=hopf_type,
        cycles=tuple(cycles),
        amplitudes=roots,
        slopes=slopes,
        found=found,
        n_found=count,
        stick_slip_radius=R,
    )


def _coefficients(osc):
    d = osc.law.derivatives(osc.V0, 5)
    g1 = -(2 * osc.D + d[1]) / 2
    g3 = -d[3] / 16
    g5 = -d[5] / 384
    return g1, g3, g5, _stick_slip_radius(osc), d[1], d[3]


@eqx.filter_jit
def _averaging_core(osc, lo, hi, method, n_nodes, n_terms, n_scan, n_max):
    roots, slopes, found, count = _solve_amplitudes(
        osc, lo, hi, method, n_nodes, n_terms, n_scan, n_max
    )
    return roots, slopes, found, count, *_coefficients(osc)


@eqx.filter_jit
def _hopf_core(osc):
    dtype = _dtype(osc)
    empty = jnp.zeros((0,), dtype)
    return empty, empty, jnp.zeros((0,), bool), jnp.zeros((), int), *_coefficients(osc)


# ----------------------------------------------------------------------------- Hopf border
def _replace(osc: BeltOscillator, name: str, value) -> BeltOscillator:
    """`osc` with one parameter replaced (scales dropped); works under tracing."""
    if name in ("D", "V0"):
        return BeltOscillator(
            D=value if name == "D" else osc.D,
            V0=value if name == "V0" else osc.V0,
            law=osc.law,
        )
    return BeltOscillator(D=osc.D, V0=osc.V0, law=osc.law.replace(**{name: value}))


def _parameter_names(osc: BeltOscillator) -> tuple[str, ...]:
    return ("D", "V0", *osc.law.parameter_names)


def _check_name(osc, name, *, scalar=True):
    names = _parameter_names(osc)
    if name not in names:
        raise ValueError(f"unknown parameter {name!r}; allowed are {list(names)}")
    if scalar and np.ndim(osc.parameter(name)) != 0:
        raise ValueError(f"parameter {name!r} is not a scalar; a Hopf border needs a scalar one")


def _K1(osc):
    return 2 * osc.D + osc.law.slope(osc.V0)


def hopf_border(
    osc: BeltOscillator,
    name: str = "D",
    *,
    guess: ArrayLike | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-14,
    max_steps: int = 64,
) -> Array:
    r"""The value of parameter `name` at which $g'(0) = 0$, i.e. $K_1 = 2D + \mu'(V_0) = 0$
    (eqs. 22, 27, 39): the Hopf border, identical to the linear-stability border.

    For `name="D"` it is $D^* = -\mu'(V_0)/2$ in closed form (for the exponential law
    $D^* = \gamma\alpha/2$, the paper's 0.03654). For `"V0"` or a friction-law field it is solved
    by Newton's method (optimistix) from `guess` (default: the current value), so the root
    nearest the current value is returned. Differentiable with respect to every other
    parameter of `osc` (implicit function theorem through `optimistix.root_find`).

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][].
    - `name`: `"D"`, `"V0"` or a scalar field of `osc.law`.
    - `guess`: starting value for the Newton iteration.
    - `rtol`, `atol`, `max_steps`: Newton tolerances.

    **Returns:** the border value (scalar array); NaN if Newton did not converge. A border
    $D^* < 0$ means steady sliding is stable for every $D \ge 0$.
    """
    _check_osc(osc)
    _check_name(osc, name)
    if guess is not None:
        guess = jnp.asarray(guess, _dtype(osc))
    return _hopf_border(osc, name, guess, rtol, atol, max_steps)


@eqx.filter_jit
def _hopf_border(osc, name, guess, rtol, atol, max_steps):
    if name == "D":
        return -osc.law.slope(osc.V0) / 2
    y0 = osc.parameter(name) if guess is None else jnp.asarray(guess, _dtype(osc))
    fn = lambda p, o: _K1(_replace(o, name, p))
    sol = optx.root_find(
        fn, optx.Newton(rtol=rtol, atol=atol), y0, args=osc, max_steps=max_steps, throw=False
    )
    ok = sol.result == optx.RESULTS.successful
    return jnp.where(ok, sol.value, jnp.nan)


# ----------------------------------------------------------------------------- cycle amplitude
def cycle_amplitude(
    osc: BeltOscillator,
    guess: ArrayLike,
    *,
    method: str = "quadrature",
    n_nodes: int = 64,
    n_terms: int | None = None,
) -> Array:
    r"""The cycle amplitude $A_2 > 0$ with $g(A_2) = 0$ nearest `guess`, by Newton's method on
    $g(A)/A$ (optimistix).

    Differentiable in every parameter of `osc`: `optimistix.root_find` differentiates by the
    implicit function theorem, $dA_2/dp = -(\partial g/\partial p)/(\partial g/\partial A)$, so
    `jax.grad` of this function is exact (not a derivative of the iterations).

    **Returns:** $A_2$ (NaN if Newton did not converge).
    """
    _check_osc(osc)
    _check_method(method, osc, n_terms)
    check_positive(guess, "guess (amplitude)")
    return _cycle_amplitude(osc, jnp.asarray(guess, _dtype(osc)), method, n_nodes, n_terms)


@eqx.filter_jit
def _cycle_amplitude(osc, guess, method, n_nodes, n_terms):
    fn = lambda A, o: _rate_scalar(o, A, method, n_nodes, n_terms) / A
    sol = optx.root_find(
        fn,
        optx.Newton(rtol=1e-13, atol=1e-15),
        jnp.asarray(guess, _dtype(osc)),
        args=osc,
        max_steps=64,
        throw=False,
    )
    ok = sol.result == optx.RESULTS.successful
    return jnp.where(ok, sol.value, jnp.nan)


# ----------------------------------------------------------------------------- sensitivities
class _SlopePerturbed(AbstractFrictionLaw):
    r"""$\mu(w) + \varepsilon (w - V_{ref})$: a law whose slope at the operating point is changed
    by $\varepsilon$ while $\mu(V_{ref})$ stays fixed (private; for "friction slope" sensitivities)."""

    base: AbstractFrictionLaw
    eps: Array
    w_ref: Array
    parameter_names: ClassVar[tuple[str, ...]] = ()

    def __call__(self, w):
        return self.base(w) + self.eps * (jnp.asarray(w) - self.w_ref)

    def rescale(self, v_scale):
        return _SlopePerturbed(self.base.rescale(v_scale), self.eps * v_scale, self.w_ref / v_scale)


def _with_slope_perturbation(osc: BeltOscillator, eps) -> BeltOscillator:
    return BeltOscillator(
        D=osc.D, V0=osc.V0, law=_SlopePerturbed(osc.law, jnp.asarray(eps, _dtype(osc)), osc.V0)
    )


class Sensitivities(eqx.Module):
    r"""Derivatives of the averaging results with respect to every parameter (result of
    [`jaxfric.sensitivities`][]).

    Keys of the dicts: `"D"`, `"V0"`, every field of the law, and `"friction_slope"`: the slope
    $\mu'(V_0)$ at the operating point, varied by adding $\varepsilon (w - V_0)$ to $\mu$ (so
    $\mu(V_0)$ and all higher derivatives stay fixed).

    **Fields:**

    - `slope_at_zero`, `d_slope_at_zero`: $g'(0) = -K_1/2$ and its derivatives
      ($\partial/\partial D = -1$, $\partial/\partial(\text{friction slope}) = -1/2$, ...).
    - `border_parameter`, `hopf_border`, `d_hopf_border`: the border $p^*$ of
      [`jaxfric.hopf_border`][] and $dp^*/dq = -(\partial K_1/\partial q)/(\partial K_1/\partial p)$
      for every other parameter $q$ (evaluated at the border).
    - `cycle_amplitude`, `d_cycle_amplitude`: a cycle amplitude $A_2$ (NaN and empty dict if there
      is none) and $dA_2/dq = -(\partial g/\partial q)/(\partial g/\partial A)$ (implicit function
      theorem; exact).
    """

    parameter_names: tuple[str, ...] = eqx.field(static=True)
    slope_at_zero: Array
    d_slope_at_zero: dict
    border_parameter: str = eqx.field(static=True)
    hopf_border: Array
    d_hopf_border: dict
    cycle_amplitude: Array
    d_cycle_amplitude: dict


def _derivative(fun, osc: BeltOscillator, q: str):
    """d fun(osc) / d q for a parameter name or "friction_slope"."""
    if q == "friction_slope":
        return jax.grad(lambda e: fun(_with_slope_perturbation(osc, e)))(jnp.zeros((), _dtype(osc)))
    return jax.grad(lambda p: fun(_replace(osc, q, p)))(osc.parameter(q))


@eqx.filter_jit
def _sensitivities_core(osc, names, border, p_star, A, with_border, with_cycle, method, n_nodes):
    g1 = lambda o: -_K1(o) / 2
    d_g1 = {q: _derivative(g1, osc, q) for q in names}
    # Hopf border: IFT on K1(p*, q) = 0 at the border point
    d_border = {}
    if with_border:
        osc_b = _replace(osc, border, p_star)
        dK_dp = _derivative(_K1, osc_b, border)
        for q in names:
            if q != border:
                d_border[q] = -_derivative(_K1, osc_b, q) / dK_dp
    # cycle amplitude: IFT on g(A*, q) = 0
    d_amp = {}
    if with_cycle:
        g = lambda o: _rate_scalar(o, A, method, n_nodes, None)
        dg_dA = jax.grad(lambda a: _rate_scalar(osc, a, method, n_nodes, None))(A)
        for q in names:
            d_amp[q] = -_derivative(g, osc, q) / dg_dA
    return g1(osc), d_g1, d_border, d_amp


def sensitivities(
    osc: BeltOscillator,
    *,
    border: str = "D",
    amplitude: ArrayLike | None = None,
    method: str = "quadrature",
    n_nodes: int = 64,
) -> Sensitivities:
    r"""Sensitivities of $g'(0)$, of the Hopf border and of a cycle amplitude with respect to
    $D$, $V_0$, every friction parameter and the friction slope at the operating point, by
    `jax.grad` (exact derivatives; implicit function theorem for the roots).

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][].
    - `border`: the parameter whose Hopf border is differentiated (see [`jaxfric.hopf_border`][]).
    - `amplitude`: the cycle amplitude to differentiate (a root of $g$, e.g.
      `av.cycles[0].amplitude`); default: the smallest cycle found by [`jaxfric.averaging`][];
      NaN skips the cycle part.
    - `method`, `n_nodes`: how $g$ is evaluated.

    **Returns:** a [`jaxfric.Sensitivities`][].
    """
    _check_osc(osc)
    _check_name(osc, border)
    _check_method(method, osc, None)
    names = (*_parameter_names(osc), "friction_slope")
    p_star = hopf_border(osc, border)
    if amplitude is None:
        av = averaging(osc, method=method, n_nodes=n_nodes)
        amplitude = av.cycles[0].amplitude if av.cycles else jnp.nan
    A = jnp.asarray(amplitude, _dtype(osc))
    with_border = bool(jnp.isfinite(p_star))
    with_cycle = bool(jnp.isfinite(A))
    g1, d_g1, d_border, d_amp = _sensitivities_core(
        osc, names, border, p_star, A, with_border, with_cycle, method, n_nodes
    )
    return Sensitivities(
        parameter_names=names,
        slope_at_zero=g1,
        d_slope_at_zero=d_g1,
        border_parameter=border,
        hopf_border=p_star,
        d_hopf_border=d_border,
        cycle_amplitude=A,
        d_cycle_amplitude=d_amp,
    )


# ----------------------------------------------------------------------------- parameter maps
UNSTABLE_NODE = -2
UNSTABLE_FOCUS = -1
CENTER = 0
STABLE_FOCUS = 1
STABLE_NODE = 2
_KIND_NAMES = {
    UNSTABLE_NODE: "unstable node",
    UNSTABLE_FOCUS: "unstable focus",
    CENTER: "center",
    STABLE_FOCUS: "stable focus",
    STABLE_NODE: "stable node",
}


def _kind_code(K1):
    return jnp.where(
        K1 > 0,
        jnp.where(K1 >= 2, STABLE_NODE, STABLE_FOCUS),
        jnp.where(K1 < 0, jnp.where(K1 <= -2, UNSTABLE_NODE, UNSTABLE_FOCUS), CENTER),
    )


def _batched_core(osc, names, values, lo_rel, hi_rel, method, n_nodes, n_terms, n_scan, n_max):
    """vmap the root search over parameter values (one row per value tuple)."""

    def one(*vals):
        o = osc
        for nm, v in zip(names, vals):
            o = _replace(o, nm, v)
        roots, slopes, found, _ = _solve_amplitudes(
            o, lo_rel * o.V0, hi_rel * o.V0, method, n_nodes, n_terms, n_scan, n_max
        )
        K1 = _K1(o)
        return roots, slopes, found, K1, o.V0, _stick_slip_radius(o)

    return jax.vmap(one)(*values)


_batched_core_jit = eqx.filter_jit(_batched_core)


class BifurcationDiagram(eqx.Module):
    r"""Averaged bifurcation diagram: stationary amplitudes against one parameter (Fig. 14),
    with the phase-portrait types along the way (Fig. 10).

    **Fields:**

    - `parameter`: the parameter's name; `values`: its values, shape `(n,)`.
    - `amplitudes`: cycle amplitudes, shape `(n, max_cycles)`, NaN-padded, increasing per row.
    - `stable`, `valid`, `validity_code`: per cycle, same shape (see [`jaxfric.AveragedCycle`][]).
    - `extended_damping`: $K_1 = 2D + \mu'(V_0) = -2 g'(0)$, shape `(n,)`; the steady state
      ($A = 0$) is stable where it is positive.
    - `portrait_code`: linearisation type, shape `(n,)`: [`jaxfric.STABLE_NODE`][] (2,
      $K_1 \ge 2$, cond. 1), `STABLE_FOCUS` (1), `CENTER` (0), `UNSTABLE_FOCUS` (-1),
      `UNSTABLE_NODE` (-2, $K_1 \le -2$, cond. 4).
    - `V0`, `stick_slip_radius`: per value, shape `(n,)` (the validity limits B1, B2).
    """

    parameter: str = eqx.field(static=True)
    values: Array
    amplitudes: Array
    stable: Array
    valid: Array
    validity_code: Array
    extended_damping: Array
    portrait_code: Array
    V0: Array
    stick_slip_radius: Array

    @property
    def steady_state_stable(self) -> Array:
        """`K1 > 0` per value."""
        return self.extended_damping > 0

    def portrait_labels(self) -> list[str]:
        """A phase-portrait description per value (Fig. 10), e.g.
        `"stable focus + unstable cycle"`; invalid cycles (A >= V0) are marked `(invalid)`."""
        out = []
        codes = np.asarray(self.portrait_code)
        amps, st, va = (np.asarray(x) for x in (self.amplitudes, self.stable, self.valid))
        for i in range(codes.shape[0]):
            s = _KIND_NAMES[int(codes[i])]
            for j in range(amps.shape[1]):
                if np.isfinite(amps[i, j]):
                    s += f" + {'stable' if st[i, j] else 'unstable'} cycle"
                    if not va[i, j]:
                        s += " (invalid)"
            out.append(s)
        return out


def _check_values(values, name):
    v = jnp.asarray(values)
    if v.ndim != 1 or v.shape[0] < 1:
        raise ValueError(f"{name} must be a non-empty 1-D array of values, got shape {v.shape}")
    return _float_array(v)


def bifurcation_diagram(
    osc: BeltOscillator,
    name: str,
    values: ArrayLike,
    *,
    amplitude_range: tuple[float, float] = (1e-6, 2.0),
    method: str = "quadrature",
    n_nodes: int = 64,
    n_terms: int | None = None,
    n_scan: int = 400,
    max_cycles: int = 4,
) -> BifurcationDiagram:
    r"""Averaged bifurcation diagram (Fig. 14) and phase-portrait section (Fig. 10): for each
    value of parameter `name`, the cycles of the amplitude equation with stability and
    validity, and the type of the steady state.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][] (all other parameters stay fixed).
    - `name`: `"D"`, `"V0"` or a scalar law field; `values`: 1-D array.
    - `amplitude_range`: `(lo, hi)` **relative to V0** (default `(1e-6, 2)`).
    - `method`, `n_nodes`, `n_terms`, `n_scan`, `max_cycles`: see [`jaxfric.averaging`][].

    **Returns:** a [`jaxfric.BifurcationDiagram`][].
    """
    _check_osc(osc)
    _check_name(osc, name)
    _check_method(method, osc, n_terms)
    values = _check_values(values, "values")
    lo, hi = (float(x) for x in amplitude_range)
    if not 0 < lo < hi:
        raise ValueError(f"amplitude_range must satisfy 0 < lo < hi, got {amplitude_range}")
    roots, slopes, found, K1, V0, R = _batched_core_jit(
        osc, (name,), (values,), lo, hi, method, n_nodes, n_terms, n_scan, max_cycles
    )
    return BifurcationDiagram(
        parameter=name,
        values=values,
        amplitudes=roots,
        stable=found & (slopes < 0),
        valid=found & (roots < V0[:, None]),
        validity_code=jnp.where(found, _validity_code(roots, V0[:, None], R[:, None]), -1),
        extended_damping=K1,
        portrait_code=_kind_code(K1),
        V0=V0,
        stick_slip_radius=R,
    )


class StabilityMap(eqx.Module):
    r"""A two-parameter map of the averaging results (Fig. 9 for `("D", "alpha")`).

    Arrays have shape `(len(y), len(x))` (rows: `y`, as for `matplotlib.contour(x, y, Z)`).

    **Fields:**

    - `x_name`, `y_name`, `x`, `y`: the parameters and their values.
    - `extended_damping`: $f = K_1 = 2D + \mu'(V_0)$; for the exponential law
      $f(D, \alpha) = 2D - \gamma\alpha$ (Fig. 9). Cond. 2 is $f = 0$ (Hopf border), cond. 1 and
      cond. 4 are $f = 2$ and $f = -2$ (node/focus changes).
    - `cycle_amplitude`: smallest cycle amplitude $A_2$ (NaN where there is none).
    - `cycle_stable`: its stability.
    - `V0`: the belt speed per point; cond. 3 is $A_2 = V_0$ (`cycle_margin = 0`).
    - `cycle_margin`: $V_0 - A_2$ (positive: the cycle is valid; NaN where there is none).
    """

    x_name: str = eqx.field(static=True)
    y_name: str = eqx.field(static=True)
    x: Array
    y: Array
    extended_damping: Array
    cycle_amplitude: Array
    cycle_stable: Array
    V0: Array

    @property
    def cycle_margin(self) -> Array:
        """$V_0 - A_2$ (cond. 3 where it vanishes)."""
        return self.V0 - self.cycle_amplitude


def stability_map(
    osc: BeltOscillator,
    x: tuple[str, ArrayLike],
    y: tuple[str, ArrayLike],
    *,
    amplitude_range: tuple[float, float] = (1e-6, 2.0),
    method: str = "quadrature",
    n_nodes: int = 64,
    n_scan: int = 200,
) -> StabilityMap:
    r"""Two-parameter map of $f = K_1$ and the cycle amplitude (Fig. 9), on the grid `x` by `y`.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][] (other parameters fixed).
    - `x`, `y`: `(name, values)` pairs, e.g. `("D", jnp.linspace(0, 0.1, 101))` and
      `("alpha", jnp.linspace(0.5, 8, 101))`.
    - `amplitude_range`: cycle search range relative to `V0`; `method`, `n_nodes`, `n_scan` as
      in [`jaxfric.averaging`][] (`method="closed"` is much faster for the exponential law).

    **Returns:** a [`jaxfric.StabilityMap`][].
    """
    _check_osc(osc)
    (xn, xv), (yn, yv) = x, y
    _check_name(osc, xn)
    _check_name(osc, yn)
    if xn == yn:
        raise ValueError(f"x and y must be different parameters, got {xn!r} twice")
    _check_method(method, osc, None)
    xv = _check_values(xv, "x values")
    yv = _check_values(yv, "y values")
    lo, hi = (float(v) for v in amplitude_range)
    X, Y = jnp.meshgrid(xv, yv)
    roots, slopes, found, K1, V0, _ = _batched_core_jit(
        osc, (xn, yn), (X.ravel(), Y.ravel()), lo, hi, method, n_nodes, None, n_scan, 1
    )
    shape = X.shape
    return StabilityMap(
        x_name=xn,
        y_name=yn,
        x=xv,
        y=yv,
        extended_damping=K1.reshape(shape),
        cycle_amplitude=roots[:, 0].reshape(shape),
        cycle_stable=(found[:, 0] & (slopes[:, 0] < 0)).reshape(shape),
        V0=V0.reshape(shape),
    )


# quadrant codes (steady-state stability / cycle), Fig. 12
S_X = 0
S_U = 1
U_S = 2
U_X = 3
QUADRANT_LABELS = {S_X: "S/x", S_U: "S/U", U_S: "U/S", U_X: "U/x"}
"""Labels of the quadrant codes of Fig. 12: steady state (S stable, U unstable) / cycle
(U unstable, S stable, x none)."""


class QuadrantMap(eqx.Module):
    r"""The $K_1$-$K_3$ plane of the cubic analysis (Figs. 12, 15).

    Arrays have shape `(len(K3), len(K1))`.

    **Fields:**

    - `K1`, `K3`: the axes.
    - `code`: [`jaxfric.S_X`][] (0, "S/x": $K_1 > 0, K_3 \ge 0$), `S_U` (1, "S/U": stable steady
      state inside an unstable cycle, $K_1 > 0 > K_3$), `U_S` (2, "U/S": unstable steady state
      inside a stable cycle, $K_1 < 0 < K_3$), `U_X` (3, "U/x"); see `QUADRANT_LABELS`.
    - `amplitude`: $A_2 = \sqrt{-4K_1/(3K_3)}$ (eq. 36), NaN where $K_1K_3 \ge 0$.
    - `validity_code`: per point, [`jaxfric.VALID`][] ($A_2 < V_0$, inside B1, eqs. 44-46),
      `TOUCHES_STICK` (between B1 and B2), `OUTSIDE_STICK_SLIP` (beyond B2), -1 (no cycle).
    - `V0`, `stick_slip_radius`: the limits used: B1 is $K_3 = -4K_1/(3V_0^2)$, B2 is
      $K_3 = -4K_1/(3R^2)$.
    """

    K1: Array
    K3: Array
    code: Array
    amplitude: Array
    validity_code: Array
    V0: Array
    stick_slip_radius: Array

    def border_B1(self, K1: ArrayLike) -> Array:
        """$K_3$ on the border B1 (eqs. 45-46): $-4K_1/(3V_0^2)$."""
        return -4 * jnp.asarray(K1) / (3 * self.V0**2)

    def border_B2(self, K1: ArrayLike) -> Array:
        """$K_3$ on the border B2: $-4K_1/(3R^2)$ (see [`jaxfric.stick_slip_radius`][])."""
        return -4 * jnp.asarray(K1) / (3 * self.stick_slip_radius**2)


def quadrant_map(
    K1: ArrayLike,
    K3: ArrayLike,
    *,
    V0: ArrayLike,
    stick_slip_radius: ArrayLike | None = None,
) -> QuadrantMap:
    r"""Classify the $(K_1, K_3)$ plane (Figs. 12, 15) by eqs. (36)-(46).

    **Arguments:**

    - `K1`, `K3`: 1-D axes.
    - `V0`: belt speed (border B1, $A_2 = V_0$).
    - `stick_slip_radius`: border B2 radius $R$ (default: $R = \infty$, i.e. no B2); use
      [`jaxfric.stick_slip_radius`][] of an oscillator.

    **Returns:** a [`jaxfric.QuadrantMap`][].
    """
    K1 = _check_values(K1, "K1")
    K3 = _check_values(K3, "K3")
    check_positive(V0, "V0")
    V0 = _float_array(V0)
    R = jnp.asarray(jnp.inf if stick_slip_radius is None else stick_slip_radius, V0.dtype)
    k1, k3 = jnp.meshgrid(K1, K3)
    stable = k1 > 0
    cycle = k1 * k3 < 0
    code = jnp.where(stable, jnp.where(cycle, S_U, S_X), jnp.where(cycle, U_S, U_X))
    ratio = jnp.where(cycle, -4 * k1 / (3 * jnp.where(cycle, k3, 1.0)), 1.0)
    A2 = jnp.where(cycle, jnp.sqrt(ratio), jnp.nan)
    vcode = jnp.where(cycle, _validity_code(A2, V0, R), -1)
    return QuadrantMap(
        K1=K1, K3=K3, code=code, amplitude=A2, validity_code=vcode, V0=V0, stick_slip_radius=R
    )


class FrictionPlaneMap(eqx.Module):
    r"""A section of friction-parameter space at fixed $k_2$ (Fig. 17): signed distances from the
    planes $S_1$ and $S_2$ (eqs. 48-49) and the quadrant codes.

    Arrays have shape `(len(k3), len(k1))`.

    **Fields:** `k1`, `k3` (axes), `k2` (fixed value), `D`, `V0`, `planes`
    ([`jaxfric.FrictionPlanes`][]), `S1`, `S2` (signed distances), `code` (as
    [`jaxfric.QuadrantMap`][]), `amplitude` ($A_2$ of eq. 36 or NaN), `validity_code`.
    """

    k1: Array
    k3: Array
    k2: Array
    D: Array
    V0: Array
    planes: FrictionPlanes
    S1: Array
    S2: Array
    code: Array
    amplitude: Array
    validity_code: Array


def friction_plane_map(
    k1: ArrayLike,
    k3: ArrayLike,
    *,
    D: ArrayLike,
    V0: ArrayLike,
    k2: ArrayLike = 0.0,
    stick_slip_radius: ArrayLike | None = None,
) -> FrictionPlaneMap:
    r"""The section $k_2 = $ const of the friction-parameter space (Fig. 17; the paper uses
    $k_2 = 0$): signed distances $S_1(k)$, $S_2(k)$ and the behaviour codes.

    **Arguments:** 1-D axes `k1`, `k3` (dimensionless), `D`, `V0`, the fixed `k2`, and an
    optional B2 radius (see [`jaxfric.quadrant_map`][]).

    **Returns:** a [`jaxfric.FrictionPlaneMap`][].
    """
    k1 = _check_values(k1, "k1")
    k3 = _check_values(k3, "k3")
    check_positive(V0, "V0")
    check_positive(D, "D", allow_zero=True)
    D, V0, k2 = _float_array(D), _float_array(V0), _float_array(k2)
    a, c = jnp.meshgrid(k1, k3)
    k = jnp.stack([a, jnp.broadcast_to(k2, a.shape), c], -1)
    K = K_from_k(k, D=D, V0=V0)
    planes = friction_planes(D=D, V0=V0)
    R = jnp.asarray(jnp.inf if stick_slip_radius is None else stick_slip_radius, V0.dtype)
    K1, K3 = K[..., 0], K[..., 2]
    stable = K1 > 0
    cycle = K1 * K3 < 0
    code = jnp.where(stable, jnp.where(cycle, S_U, S_X), jnp.where(cycle, U_S, U_X))
    ratio = jnp.where(cycle, -4 * K1 / (3 * jnp.where(cycle, K3, 1.0)), 1.0)
    A2 = jnp.where(cycle, jnp.sqrt(ratio), jnp.nan)
    return FrictionPlaneMap(
        k1=k1,
        k3=k3,
        k2=k2,
        D=D,
        V0=V0,
        planes=planes,
        S1=planes.S1(k),
        S2=planes.S2(k),
        code=code,
        amplitude=A2,
        validity_code=jnp.where(cycle, _validity_code(A2, V0, R), -1),
    )
