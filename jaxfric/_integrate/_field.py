"""The slip vector fields: fixed friction direction (exact switch) and the C^1 smoothed sign."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._oscillator import BeltOscillator
from ._tableau import _rk, ButcherTableau, get_solver


def smooth_sign(w: ArrayLike, eps: ArrayLike) -> Array:
    r"""The C^1 regularisation of `sign(w)` used by the smoothed switch:
    $\tfrac32 u - \tfrac12 u^3$ for $|u| < 1$, $u = w/\varepsilon$, and `sign(w)` beyond."""
    w = jnp.asarray(w)
    u = w / eps
    inside = jnp.abs(u) < 1.0
    u_in = jnp.where(inside, u, 0.0)
    return jnp.where(inside, 1.5 * u_in - 0.5 * u_in**3, jnp.sign(w))


def _safe_abs(w):
    # |w| with gradient 1 (not 0 or NaN) at w = 0
    return jnp.where(w >= 0, w, -w)


def _smooth_accel(osc: BeltOscillator, eps):
    def accel(xi, v):
        w = osc.V0 - v
        return -2.0 * osc.D * v - xi + smooth_sign(w, eps) * osc.law(_safe_abs(w))

    return accel


def rk_step(
    osc: BeltOscillator,
    xi: ArrayLike,
    v: ArrayLike,
    direction: ArrayLike,
    h: ArrayLike,
    solver: str | ButcherTableau = "rk4",
) -> tuple[Array, Array]:
    r"""One explicit RK step of the slip vector field with a fixed friction direction.

    Integrates $\xi' = v$, $v' = -2 D v - \xi + s\,\mu(s (V_0 - v))$ (eqs. 10-11 in slip with
    $s = \operatorname{sign} w$ held fixed) over a step of length `h`. No switching: this is
    the smooth kernel the exact integrator is built from. Structure-of-arrays: all array
    arguments broadcast.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][].
    - `xi`, `v`: position and velocity arrays.
    - `direction`: `+1` (forward slip, `w > 0`) or `-1` (backward slip), broadcasting.
    - `h`: step length(s).
    - `solver`: `"rk4"`, `"dopri5"` or a [`jaxfric.ButcherTableau`][].

    **Returns:** `(xi1, v1)` after the step.
    """
    tab = get_solver(solver)
    xi, v, direction, h = jnp.broadcast_arrays(*map(jnp.asarray, (xi, v, direction, h)))
    s = direction.astype(jnp.result_type(xi, v, float))

    def accel(x, u):
        return osc.acceleration(x, u, s)

    xi1, v1, _ = _rk(accel, xi, v, accel(xi, v), h, tab)
    return xi1, v1
