"""The return map of the forward-sliding flow on the section."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from .._checks import is_concrete
from .._oscillator import BeltOscillator
from ._results import ORBIT_RESULTS, ReturnMap
from ._stepping import (
    _accel,
    _default_dt,
    _dtype,
    _lane_shape,
    _locate,
    _max_steps,
    _step,
    _tableau,
    _traced,
)


def _return_map_impl(osc, A, dt, max_steps, solver):
    dtype = _dtype(osc, A)
    shape = _lane_shape(osc, A)
    xs = osc.steady_state()
    z = jnp.broadcast_to(jnp.asarray(A, dtype), shape)
    v = jnp.zeros(shape, dtype)
    h = jnp.asarray(dt, dtype)
    one = jnp.ones(shape, dtype)
    ifalse = jnp.zeros(shape, bool)
    V0 = jnp.broadcast_to(osc.V0, shape)

    carry0 = dict(
        k=jnp.asarray(0),
        z=z,
        v=v,
        n=jnp.zeros(shape, jnp.int32),
        phase=jnp.zeros(shape, jnp.int32),
        done=ifalse,
        bad=ifalse,
        touched=ifalse,
        zmax=z,
        vmax=v,
        hmax=ifalse,
        zmin=z,
        vmin=v,
        hmin=ifalse,
        vhi=v,
        vlo=v,
    )

    def cond(c):
        return (c["k"] < max_steps) & jnp.any(~c["done"])

    def body(c):
        z, v = c["z"], c["v"]
        z1, v1 = _step(osc, xs, z, v, one, h, solver)
        a0 = _accel(osc, xs, z, v, one)
        a1 = _accel(osc, xs, z1, v1, one)
        active = ~c["done"]
        bad = active & ~(jnp.isfinite(z1) & jnp.isfinite(v1))
        active = active & ~bad
        up = active & (c["phase"] == 0) & (v1 > 0)
        down = active & (c["phase"] == 1) & (v1 <= 0)
        ev_max = active & (c["phase"] == 1) & (a0 > 0) & (a1 <= 0) & ~down
        ev_min = active & (c["phase"] == 0) & (a0 < 0) & (a1 >= 0)
        adv = active & ~down
        return dict(
            k=c["k"] + 1,
            z=jnp.where(adv, z1, z),
            v=jnp.where(adv, v1, v),
            n=c["n"] + adv.astype(jnp.int32),
            phase=jnp.where(up, 1, c["phase"]),
            done=c["done"] | down | bad,
            bad=c["bad"] | bad,
            touched=c["touched"] | (active & (v1 >= V0)),
            zmax=jnp.where(ev_max, z, c["zmax"]),
            vmax=jnp.where(ev_max, v, c["vmax"]),
            hmax=c["hmax"] | ev_max,
            zmin=jnp.where(ev_min, z, c["zmin"]),
            vmin=jnp.where(ev_min, v, c["vmin"]),
            hmin=c["hmin"] | ev_min,
            vhi=jnp.where(adv, jnp.maximum(c["vhi"], v1), c["vhi"]),
            vlo=jnp.where(adv, jnp.minimum(c["vlo"], v1), c["vlo"]),
        )

    c = lax.while_loop(cond, body, carry0)
    ok = c["done"] & ~c["bad"]
    # one stacked locate: [return to the section (xi' = 0), max of xi', min of xi' (xi'' = 0)]
    kind = jnp.asarray([0, 1, 1]).reshape((3,) + (1,) * len(shape))

    def event(osc_, xs_, zz, vv):
        return jnp.where(kind == 0, vv, _accel(osc_, xs_, zz, vv, 1.0))

    S, Z, V = _locate(
        osc,
        xs,
        jnp.stack([c["z"], c["zmax"], c["zmin"]]),
        jnp.stack([c["v"], c["vmax"], c["vmin"]]),
        1.0,
        h,
        event,
        solver,
        jnp.stack([ok, c["hmax"], c["hmin"]]),
    )
    s, zc, vmx, vmn = S[0], Z[0], V[1], V[2]
    period = c["n"].astype(dtype) * h + s
    vmax = jnp.where(c["hmax"], jnp.maximum(vmx, c["vhi"]), c["vhi"])
    vmin = jnp.where(c["hmin"], jnp.minimum(vmn, c["vlo"]), c["vlo"])
    result = jnp.where(
        c["bad"],
        ORBIT_RESULTS.nonfinite,
        jnp.where(ok, ORBIT_RESULTS.success, ORBIT_RESULTS.no_return),
    ).astype(jnp.int32)
    nan = jnp.asarray(jnp.nan, dtype)
    image = jnp.where(ok, zc, nan)
    period = jnp.where(ok, period, nan)
    touched = c["touched"] | (vmax >= V0)
    return image, period, vmax, vmin, touched, result


@eqx.filter_jit
def _return_map_jit(osc, A, dt, max_steps, solver, derivative):
    f = lambda a: _return_map_impl(osc, a, dt, max_steps, solver)  # noqa: E731
    if derivative:
        out, tan = jax.jvp(f, (A,), (jnp.ones_like(A),))
        return out, tan[0]
    return f(A), None


def return_map(
    osc: BeltOscillator,
    amplitudes: ArrayLike,
    *,
    dt: float | None = None,
    max_time: float = 8 * math.pi,
    solver: str = "dopri8",
    derivative: bool = False,
) -> ReturnMap:
    r"""The return map $P(A)$ of the forward-sliding flow on the section
    $\Sigma = \{\xi' = 0,\ \xi > \xi_S\}$, vectorised over amplitudes (and parameters).

    Starts at $(\xi_S + A, 0)$, integrates $\xi'' + 2D\xi' + \xi = \mu(V_0 - \xi')$ until the next
    crossing of $\Sigma$ (the second zero of $\xi'$, crossed from above), located to round-off.

    **Arguments:**

    - `osc`: the oscillator; its parameters may be arrays that broadcast with `amplitudes`
      (one lane per parameter set).
    - `amplitudes`: section amplitudes $A = \xi - \xi_S > 0$, any shape.
    - `dt`: fixed RK step (default 0.05 for `"dopri8"`, 0.01 for the order-5 methods).
    - `max_time`: give up (result `no_return`) after this time.
    - `solver`: `"dopri8"` (default), `"dopri5"` or `"tsit5"` (tableaus of diffrax).
    - `derivative`: also compute $P'(A)$ by forward-mode autodiff.

    **Returns:** a [`jaxfric.ReturnMap`][]. Differentiable in forward mode w.r.t. the amplitudes
    and the oscillator's parameters.
    """
    A = jnp.asarray(amplitudes)
    if not jnp.issubdtype(A.dtype, jnp.floating):
        A = A.astype(_dtype(osc))
    if is_concrete(A) and A.size and not np.all(np.asarray(A) > 0):
        raise ValueError("amplitudes must be > 0 (section amplitude A = xi - xi_S)")
    dt = _default_dt(dt, solver)
    _tableau(solver)
    ms = _max_steps(max_time, dt)
    (image, period, vmax, vmin, touched, result), der = _return_map_jit(
        osc, A, *_traced(osc, dt, ms), solver, derivative
    )
    return ReturnMap(
        amplitude=jnp.broadcast_to(A, image.shape),
        image=image,
        period=period,
        velocity_max=vmax,
        velocity_min=vmin,
        touches_stick=touched,
        result=result,
        derivative=der,
    )
