r"""The Hopf point of steady sliding: the border $g'(0) = 0$ ($K_1 = 2D + \mu'(V_0) = 0$,
eqs. 22, 27, 39) in any parameter, and the Taylor coefficients of $g$ at $A = 0$ that decide
the type of the bifurcation (sub- or supercritical, eqs. 24-26, 41).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from .._oscillator import BeltOscillator
from ._common import (
    batch_shape,
    check_name,
    check_osc,
    dtype_of,
    flatten,
    map_points,
    replace,
    unflatten,
)


def extended_damping(osc: BeltOscillator) -> Array:
    r"""$K_1 = 2D + \mu'(V_0)$ of one oscillator (traceable)."""
    return 2 * osc.D + osc.law.slope(osc.V0)


def taylor_coefficients(osc: BeltOscillator):
    r"""$g_1 = g'(0)$, $g_3$, $g_5$ of $g = g_1 A + g_3 A^3 + g_5 A^5 + \dots$, and
    $\mu'(V_0)$, $\mu'''(V_0)$, $\mu(V_0)$, for one oscillator (traceable)."""
    d = osc.law.derivatives(osc.V0, 5)
    g1 = -(2 * osc.D + d[1]) / 2
    g3 = -d[3] / 16
    g5 = -d[5] / 384
    return g1, g3, g5, d[1], d[3], d[0]


def hopf_type(g3, scale) -> str:
    """`"subcritical"` for g3 > 0, `"supercritical"` for g3 < 0, `"degenerate"` when |g3| is at
    rounding level of `scale` (a concrete scalar)."""
    g3 = float(np.asarray(g3))
    if abs(g3) <= 1e-13 * max(float(scale), 1e-300):
        return "degenerate"
    return "subcritical" if g3 > 0 else "supercritical"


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

    - `osc`: the [`jaxfric.BeltOscillator`][]; with batched fields (arrays for `D`, `V0` or law
      fields) one border per oscillator of the batch, the values of `jax.vmap`.
    - `name`: `"D"`, `"V0"` or a scalar field of `osc.law`.
    - `guess`: starting value for the Newton iteration (broadcast against the batch).
    - `rtol`, `atol`, `max_steps`: Newton tolerances.

    **Returns:** the border value (an array of the batch shape, scalar for one oscillator);
    NaN if Newton did not converge. A border $D^* < 0$ means steady sliding is stable for
    every $D \ge 0$.
    """
    check_osc(osc)
    check_name(osc, name)
    if guess is not None:
        guess = jnp.asarray(guess, dtype_of(osc))
    shape = batch_shape(osc)
    if guess is not None:
        shape = tuple(np.broadcast_shapes(shape, guess.shape))
    if shape == ():
        return _hopf_border(osc, name, guess, rtol, atol, max_steps)
    g = None if guess is None else jnp.broadcast_to(guess, shape).reshape(-1)
    out = map_points(
        _hopf_point, (flatten(osc, shape), g), None, (name, rtol, atol, max_steps), cost=8
    )
    return unflatten(out, shape)


def _hopf_point(batch, _, name, rtol, atol, max_steps):
    osc, guess = batch
    return _hopf_border(osc, name, guess, rtol, atol, max_steps)


@eqx.filter_jit
def _hopf_border(osc, name, guess, rtol, atol, max_steps):
    if name == "D":
        return -osc.law.slope(osc.V0) / 2
    y0 = osc.parameter(name) if guess is None else jnp.asarray(guess, dtype_of(osc))
    fn = lambda p, o: extended_damping(replace(o, name, p))
    sol = optx.root_find(
        fn, optx.Newton(rtol=rtol, atol=atol), y0, args=osc, max_steps=max_steps, throw=False
    )
    ok = sol.result == optx.RESULTS.successful
    return jnp.where(ok, sol.value, jnp.nan)
