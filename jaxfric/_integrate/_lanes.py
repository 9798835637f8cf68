"""The structure-of-arrays lane state, its initialisation and the per-lane clock."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._enum import RESULTS as _RESULTS
from .._oscillator import BeltOscillator
from ._field import _smooth_accel


SLIP_FORWARD = 1
"""Mode code 1 ([`jaxfric.MODE`][] `slip_forward`): slipping forward, $w > 0$ (the belt is faster than the mass)."""
STICK = 0
"""Mode code 0 ([`jaxfric.MODE`][] `stick`): sticking to the belt, $w = 0$."""
SLIP_BACKWARD = -1
"""Mode code -1 ([`jaxfric.MODE`][] `slip_backward`): slipping backward, $w < 0$ (the mass is faster than the belt)."""


class _Codes:
    """Integer result codes of the lanes (`LaneState.result`, int32 inside the loops): the
    codes of the [`jaxfric.RESULTS`][] items (`Solution.result` wraps them as items)."""

    success = _RESULTS.code(_RESULTS.successful)
    max_steps_reached = _RESULTS.code(_RESULTS.max_steps_reached)
    nonfinite = _RESULTS.code(_RESULTS.nonfinite)


# internal int codes (the public enumeration is jaxfric._enum.RESULTS)
RESULTS = _Codes()


# why a lane stopped before its target time (LaneState.stop; 0 = it did not)
STOP_NONE = 0
STOP_SECTION = 1  # first crossing of the section xi' = 0 (downwards, so xi > xi_S)
STOP_STICK = 2  # first stick

# what a lane is locating (LaneState.ev; 0 = nothing)
EV_NONE = 0
EV_LINE = 1  # a crossing of w = 0
EV_SECTION = 2  # a crossing of the section xi' = 0
EV_GRAZE = 3  # a possible touch of w = 0 inside the step: the RK step to the Hermite extremum
#             decides (crossed: locate the crossing; not crossed: a near miss, the step stands)


class LaneState(eqx.Module):
    """Structure-of-arrays state of a batch of trajectories (one entry per lane).

    **Fields:** `t`, `xi`, `v` (state), `a` (acceleration at the state in the current mode),
    `mode` (int32: [`jaxfric.SLIP_FORWARD`][], [`jaxfric.STICK`][], [`jaxfric.SLIP_BACKWARD`][]),
    the event-refinement bookkeeping `ev` (int32: what the lane is locating, `EV_NONE`,
    `EV_LINE` (w = 0), `EV_SECTION` (xi' = 0) or `EV_GRAZE` (a possible touch of w = 0)),
    `h_ev` (trial step), `lo`, `hi` (bracket of the event step length), `n_iter`; the
    statistics `n_sticks`, `first_stick_time`, `n_steps` (accepted steps); `result` (a
    [`jaxfric.RESULTS`][] code); `t_c`, the compensation of the lane clock (Kahan summation:
    the time is `t - t_c` to working precision, so float32 clocks do not drift over many
    steps); and `stop` (int32: `STOP_NONE`, or why the lane stopped before its target time:
    `STOP_SECTION`, `STOP_STICK`; a stopped lane does not move until `resume` clears it).
    """

    t: Array
    xi: Array
    v: Array
    a: Array
    mode: Array
    ev: Array
    h_ev: Array
    lo: Array
    hi: Array
    n_iter: Array
    n_sticks: Array
    first_stick_time: Array
    n_steps: Array
    result: Array
    t_c: Array
    stop: Array


def _cast_osc(osc: BeltOscillator, dtype) -> BeltOscillator:
    def cast(x):
        if eqx.is_array(x) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
        return x

    return jax.tree.map(cast, osc)


def _plain_osc(osc: BeltOscillator, dtype=None) -> BeltOscillator:
    """`osc` as jitted kernels should receive it: physical scales dropped and every floating
    parameter a strongly typed array of one dtype (default: the parameters' result type).
    Neither the scales nor weak types enter the dynamics, so one compiled kernel then serves
    every oscillator of a law type, with or without scales, built from Python or JAX numbers."""
    if osc.scales is not None:
        osc = eqx.tree_at(lambda o: o.scales, osc, None)
    leaves = [x for x in jax.tree.leaves(osc) if not isinstance(x, bool)]
    if dtype is None:
        dtype = jnp.result_type(*[jnp.asarray(x).dtype for x in leaves]) if leaves else None
        if dtype is None or not jnp.issubdtype(dtype, jnp.floating):
            return osc

    def cast(x):
        if isinstance(x, float) or (eqx.is_array(x) and jnp.issubdtype(x.dtype, jnp.floating)):
            return jnp.asarray(x, dtype)
        return x

    return jax.tree.map(cast, osc)


def _initial_mode(osc: BeltOscillator, xi, v, switch: str, eps):
    w = osc.V0 - v
    if switch == "smooth":
        return jnp.where(
            jnp.abs(w) < eps, STICK, jnp.where(w > 0, SLIP_FORWARD, SLIP_BACKWARD)
        ).astype(jnp.int32)
    mu0 = osc.mu_static
    r = xi + 2.0 * osc.D * osc.V0
    at_zero = jnp.where(jnp.abs(r) <= mu0, STICK, jnp.where(r > mu0, SLIP_FORWARD, SLIP_BACKWARD))
    return jnp.where(w > 0, SLIP_FORWARD, jnp.where(w < 0, SLIP_BACKWARD, at_zero)).astype(
        jnp.int32
    )


def init_lanes(
    osc: BeltOscillator,
    xi: ArrayLike,
    v: ArrayLike,
    t0: ArrayLike = 0.0,
    *,
    switch: str = "exact",
    eps: ArrayLike = 1e-4,
) -> LaneState:
    r"""Initial `LaneState` for 1-D arrays `xi`, `v` at time `t0`.

    The mode follows `sign(w)`; a lane starting exactly at `w = 0` sticks if
    $|\xi + 2 D V_0| \le \mu(0)$, and otherwise slips in the direction of the friction it
    needs (forward if $\xi + 2 D V_0 > \mu(0)$). For `switch="smooth"` the mode is only a label
    (`STICK` inside the band `|w| < eps`).
    """
    xi = jnp.asarray(xi)
    v = jnp.asarray(v, dtype=xi.dtype)
    dtype = xi.dtype
    osc = _cast_osc(osc, dtype)
    t = jnp.broadcast_to(jnp.asarray(t0, dtype=dtype), xi.shape)
    mode = _initial_mode(osc, xi, v, switch, eps)
    if switch == "smooth":
        a = _smooth_accel(osc, eps)(xi, v)
    else:
        s = jnp.where(mode == SLIP_BACKWARD, -1.0, 1.0).astype(dtype)
        a = jnp.where(mode == STICK, 0.0, osc.acceleration(xi, v, s)).astype(dtype)
        v = jnp.where(mode == STICK, jnp.broadcast_to(osc.V0, v.shape).astype(dtype), v)
    zeros = jnp.zeros_like(xi)
    izeros = jnp.zeros(xi.shape, jnp.int32)
    sticking = mode == STICK
    return LaneState(
        t=t,
        xi=xi,
        v=v,
        a=a,
        mode=mode,
        ev=izeros,
        h_ev=zeros,
        lo=zeros,
        hi=zeros,
        n_iter=izeros,
        n_sticks=sticking.astype(jnp.int32),
        first_stick_time=jnp.where(sticking, t, jnp.inf).astype(dtype),
        n_steps=izeros,
        result=izeros,
        t_c=zeros,
        stop=izeros,
    )


def _compensated_clock(dtype) -> bool:
    # float32 (and narrower) clocks drift by ~eps |t| / 2 per step, which dominated the float32
    # error (2e-4 at t = 20 with dt = 0.01); float64 drift is far below the method's error
    return jnp.finfo(dtype).bits <= 32


def _clock_tick(t, c, dt):
    """Clock update `t + dt` and its new compensation `c` (the time is `t - c`): Kahan
    summation for float32 and narrower, plain addition (`c` stays 0) for float64. The
    compensation is pure round-off (derivative zero), so it is not differentiated."""
    if not _compensated_clock(t.dtype):
        return t + dt, c
    y = dt - c
    s = t + y
    return s, lax.stop_gradient((s - t) - y)


def _clock_slack(t_target):
    # a step that would end within clock round-off before the target is stretched onto it
    # (instead of being followed by a step of ~1e-16 to the target)
    return 16 * jnp.finfo(t_target.dtype).eps * jnp.abs(lax.stop_gradient(t_target))


def _nominal_step(st: LaneState, t_target, dt):
    """Whether the step is truncated at the target, and the nominal step `min(dt, t_target - t)`
    (t the compensated clock)."""
    return _nominal_step_at(st.t, st.t_c, t_target, dt)


def _nominal_step_at(t, t_c, t_target, dt):
    """`_nominal_step` of a clock `t` with compensation `t_c`."""
    rem = t_target - t
    remaining = jnp.maximum(rem + t_c if _compensated_clock(rem.dtype) else rem, 0.0)
    trunc = remaining <= dt + _clock_slack(t_target)
    return trunc, jnp.where(trunc, remaining, dt)


def _step_length(st: LaneState, t_target, dt):
    """`_nominal_step` and the step of this iteration (the trial step `h_ev` of a lane
    refining an event)."""
    trunc, h_nom = _nominal_step(st, t_target, dt)
    h = jnp.where(st.ev != EV_NONE, lax.stop_gradient(st.h_ev), h_nom)
    return trunc, h_nom, h


def resume(state: LaneState, where: ArrayLike = True) -> LaneState:
    """Clear the stop flag of the lanes `where` (all by default), so that they go on from the
    located event (a section crossing or a stick) on the next step."""
    return eqx.tree_at(
        lambda s: s.stop, state, jnp.where(where, STOP_NONE, state.stop).astype(jnp.int32)
    )


def where_lanes(mask: ArrayLike, x: LaneState, y: LaneState) -> LaneState:
    """Lane-wise select: the lanes of `x` where `mask`, those of `y` elsewhere."""
    return jax.tree.map(lambda a, b: jnp.where(mask, a, b), x, y)
