r"""Event location inside one RK step: crossings of `w = 0` and of the section `xi' = 0`,
touches of `w = 0` (grazing), and the cubic Hermite dense output of a step.

A crossing is located by Newton's method on the length of the RK step itself (the switch
loops redo the step from its start with the trial length), so the located point is a point of
the discrete flow. Its derivative comes from the implicit function theorem: the converged
length is a `stop_gradient` and the last trial is corrected by one Newton step
`delta = (target - v1) / a1` whose divisor is also stopped; the value of `delta` is round-off
and its derivative is `-(dv1/dtheta) / a1 = dh*/dtheta` exactly at the root.
"""

from __future__ import annotations

import jax.lax as lax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike


def _crossing_guess(v0, v1, a0, h, target):
    """First guess theta in (0, 1] for the crossing of `v = target` inside a step: the secant
    of v(theta h) - target over the step; for a step that starts on the target (after a
    reversal) the secant of (v(theta h) - target) / theta, whose value at theta = 0 is h a0.
    It only seeds the safeguarded Newton iteration on the RK step length."""
    c0 = v0 - target
    e0 = jnp.where(c0 == 0, h * a0, c0)
    den = e0 - (v1 - target)
    th = jnp.clip(e0 / jnp.where(den == 0, 1.0, den), 0.0, 1.0)
    return jnp.where(th > 0, th, 0.5)


def _event_delta(target, v1, a1):
    """Newton correction of the step length from the end point onto `v = target` (and whether
    the acceleration allows one); the divisor is stopped (implicit function theorem)."""
    a1_sg = lax.stop_gradient(a1)
    a1_ok = a1_sg != 0
    a1_safe = jnp.where(a1_ok, a1_sg, 1.0)
    return jnp.where(a1_ok, (target - v1) / a1_safe, 0.0), a1_ok, a1_safe


def hermite(y0: ArrayLike, y1: ArrayLike, dy0: ArrayLike, dy1: ArrayLike, h, theta) -> Array:
    r"""Cubic Hermite interpolant on a step of length `h` at `theta` in [0, 1]: values `y0`,
    `y1` and derivatives `dy0`, `dy1` (per unit time) at the step ends. For the lanes,
    `hermite(xi0, xi1, v0, v1, h, th)` and `hermite(v0, v1, a0, a1, h, th)` are the dense
    output of the step (error O(h^4), the order of RK4's own)."""
    th = jnp.asarray(theta)
    th2 = th * th
    th3 = th2 * th
    return (
        (2 * th3 - 3 * th2 + 1) * y0
        + (th3 - 2 * th2 + th) * (h * dy0)
        + (-2 * th3 + 3 * th2) * y1
        + (th3 - th2) * (h * dy1)
    )


def _graze_bound(g0, g1, dg0, dg1):
    r"""A cheap necessary condition for `_graze_candidate`: on [0, 1] the Hermite basis of the
    values is non-negative with sum 1 and those of the derivatives are bounded by 4/27 in
    magnitude, so the cubic stays above `min(g0, g1) - 4/27 (|dg0| + |dg1|)`. With the margin
    `1/2` instead of `4/27` it stays above `0.7 (h00 g0 + h01 g1)` wherever the bound fails,
    far above the round-off of its evaluation, so the full test cannot dip below 0 there."""
    interior = (dg0 < 0) & (dg1 > 0) & (g0 > 0) & (g1 > 0)
    return interior & (jnp.minimum(g0, g1) <= 0.5 * (dg1 - dg0))


def _graze_candidate(g0, g1, dg0, dg1):
    r"""Whether the Hermite cubic of `g` (values `g0`, `g1` > 0 at the step ends, derivatives
    `dg0 < 0 < dg1` scaled by the step length) dips below zero inside the step, and the theta
    of its interior minimum. The quadratic `H'(theta) = A theta^2 + B theta + C` changes sign
    on (0, 1) (`H'(0) = dg0 < 0 < dg1 = H'(1)`), so it has exactly one root there, taken from
    the cancellation-free pair of quadratic roots."""
    interior = (dg0 < 0) & (dg1 > 0) & (g0 > 0) & (g1 > 0)
    A = 6 * (g0 - g1) + 3 * (dg0 + dg1)
    B = 6 * (g1 - g0) - 4 * dg0 - 2 * dg1
    C = dg0
    disc = jnp.maximum(B * B - 4 * A * C, 0.0)
    q = -0.5 * (B + jnp.where(B >= 0, 1.0, -1.0) * jnp.sqrt(disc))
    r_small = C / jnp.where(q != 0, q, 1.0)
    r_big = q / jnp.where(A != 0, A, 1.0)
    ok_small = (q != 0) & (r_small >= 0) & (r_small <= 1)
    th = jnp.clip(jnp.where(ok_small, r_small, r_big), 0.0, 1.0)
    th = jnp.where(interior, th, 0.5)
    th2 = th * th
    th3 = th2 * th
    Hm = (2 * th3 - 3 * th2 + 1) * g0 + (th3 - 2 * th2 + th) * dg0
    Hm = Hm + (-2 * th3 + 3 * th2) * g1 + (th3 - th2) * dg1
    return interior & (Hm < 0) & (th > 0) & (th < 1), th
