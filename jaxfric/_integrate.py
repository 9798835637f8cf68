r"""The batched integrator of the mass-on-a-belt oscillator, with exact and smoothed stick/slip.

The system (THEORY.md eqs. 10-11):

$$\xi'' + 2 D \xi' + \xi = \operatorname{sign}(w)\, \mu(|w|), \qquad w = V_0 - \xi',$$

with stick ($w = 0$, $\xi' = V_0$) while $|\xi + 2 D V_0| \le \mu(0)$.

## How it works

Every trajectory is a *lane* of a structure-of-arrays state (separate arrays `t`, `xi`, `v`,
`mode`, ...). Each lane has its own clock: in every iteration of the loop, every lane takes
exactly one explicit Runge-Kutta step of its own length
`h = min(dt, next save time - t, t1 - t)`, so an event costs only the lanes that have one.

- A lane in slip with direction `s = sign(w)` takes the RK step of the smooth slip vector field
  ([`jaxfric.BeltOscillator.acceleration`][]). If `w` changes sign within the step, the step is
  rejected, the crossing is estimated from the cubic Hermite interpolant of the step, and on the
  next iteration(s) the step is *redone from the same start* with the estimated length, refined
  by Newton's method on the RK step function itself (`v(h) = V0`) until the residual is at
  round-off. The accepted state is `(xi(h*), V0)`; the stick test decides between stick and a
  reversal of the slip direction. Several events within one `dt` work: the lane simply keeps
  taking sub-steps. Located like this the scheme keeps its order across the switches.
- A lane in stick moves analytically, `xi += V0 h`, `xi' = V0`, and leaves stick exactly at
  `xi_exit = mu(0) - 2 D V0` (after `(xi_exit - xi) / V0`), into forward slip.
- Gradients through the exact switch: the located event time gets its derivative from the
  implicit function theorem, `dh*/dtheta = -(dv/dtheta) / (dv/dh)`, which is exact at the
  converged root (the derivative `dv/dh` is approximated by the acceleration at the step end,
  accurate to the order of the scheme). The stick exit time is analytic and differentiable.

## Reusable kernels

[`jaxfric.rk_step`][] is one RK step of the slip vector field (structure of arrays);
[`jaxfric.init_lanes`][] and [`jaxfric.lane_step`][] build and advance a [`jaxfric.LaneState`][]
by one iteration towards a per-lane stop time, so other modules can write loops with their own
stop conditions (return maps, early termination).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.lax as lax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ._checks import is_concrete
from ._oscillator import BeltOscillator, check_state


SLIP_FORWARD = 1
STICK = 0
SLIP_BACKWARD = -1


class _Results:
    """Per-trajectory result codes of [`jaxfric.simulate`][] (plain ints).

    - `success = 0`: reached `t1`.
    - `max_steps_reached = 1`: the loop stopped after `max_steps` iterations before `t1`.
    - `nonfinite = 2`: the state became non-finite (the lane is frozen at its last finite state).
    """

    success = 0
    max_steps_reached = 1
    nonfinite = 2

    names = {0: "success", 1: "max_steps_reached", 2: "nonfinite"}
    messages = {
        0: "success",
        1: "the maximum number of loop iterations (max_steps) was reached before t1",
        2: "the state became non-finite (NaN or inf); the trajectory diverged",
    }

    def name(self, code: int) -> str:
        """The name of a result code."""
        return self.names[int(code)]

    def message(self, code: int) -> str:
        """A human-readable message for a result code."""
        return self.messages[int(code)]

    def __repr__(self):
        return "RESULTS(" + ", ".join(f"{v}={k}" for k, v in self.names.items()) + ")"


RESULTS = _Results()


# ====================================================================== Butcher tableaus
class ButcherTableau(NamedTuple):
    r"""An explicit Runge-Kutta scheme (static structure, hashable).

    **Fields:** `name`, `order`, `c` (nodes), `a` (lower-triangular rows, `a[i]` has `i`
    entries), `b` (weights). If the last stage is evaluated at the step end with weights `b`
    (first same as last, FSAL) the step-end derivative is taken from it.
    """

    name: str
    order: int
    c: tuple
    a: tuple
    b: tuple

    @property
    def fsal(self) -> bool:
        """Whether the last stage is the solution (first same as last): its derivative is
        reused as the first stage of the next step."""
        return self.c[-1] == 1.0 and tuple(self.a[-1]) == tuple(self.b[:-1]) and self.b[-1] == 0.0


RK4 = ButcherTableau(
    name="rk4",
    order=4,
    c=(0.0, 0.5, 0.5, 1.0),
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
)

DP5 = ButcherTableau(
    name="dp5",
    order=5,
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0),
    a=(
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
        (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
    ),
    b=(35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0),
)

SOLVERS = {"rk4": RK4, "dp5": DP5}


def _get_solver(solver) -> ButcherTableau:
    if isinstance(solver, ButcherTableau):
        return solver
    if isinstance(solver, str) and solver.lower() in SOLVERS:
        return SOLVERS[solver.lower()]
    raise ValueError(f"solver must be one of {sorted(SOLVERS)} or a ButcherTableau, got {solver!r}")


def _lincomb(coeffs, ks):
    out = None
    for c, k in zip(coeffs, ks):
        if c == 0.0:
            continue
        term = c * k
        out = term if out is None else out + term
    return out


def _rk(accel, xi, v, a0, h, tab: ButcherTableau):
    """One RK step for (xi' = v, v' = accel(xi, v)); returns xi1, v1, a1 = accel at the end."""
    kx = [v]
    kv = [a0]
    for i in range(1, len(tab.c)):
        dx = _lincomb(tab.a[i], kx)
        dv = _lincomb(tab.a[i], kv)
        xs = xi if dx is None else xi + h * dx
        vs = v if dv is None else v + h * dv
        kx.append(vs)
        kv.append(accel(xs, vs))
    xi1 = xi + h * _lincomb(tab.b, kx)
    v1 = v + h * _lincomb(tab.b, kv)
    a1 = kv[-1] if tab.fsal else accel(xi1, v1)
    return xi1, v1, a1


# ====================================================================== right-hand sides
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
    - `solver`: `"rk4"`, `"dp5"` or a [`jaxfric.ButcherTableau`][].

    **Returns:** `(xi1, v1)` after the step.
    """
    tab = _get_solver(solver)
    xi, v, direction, h = jnp.broadcast_arrays(*map(jnp.asarray, (xi, v, direction, h)))
    s = direction.astype(jnp.result_type(xi, v, float))

    def accel(x, u):
        return osc.acceleration(x, u, s)

    xi1, v1, _ = _rk(accel, xi, v, accel(xi, v), h, tab)
    return xi1, v1


# ====================================================================== lanes
class LaneState(eqx.Module):
    """Structure-of-arrays state of a batch of trajectories (one entry per lane).

    **Fields:** `t`, `xi`, `v` (state), `a` (acceleration at the state in the current mode),
    `mode` (int32: [`jaxfric.SLIP_FORWARD`][], [`jaxfric.STICK`][], [`jaxfric.SLIP_BACKWARD`][]),
    the event-refinement bookkeeping `ev` (refining an event), `h_ev` (trial step), `lo`, `hi`
    (bracket of the event step length), `n_iter`; the statistics `n_sticks`, `first_stick_time`,
    `n_steps` (accepted steps); `result` (a [`jaxfric.RESULTS`][] code); and `t_c`, the
    compensation of the lane clock (Kahan summation: the time is `t - t_c` to working
    precision, so float32 clocks do not drift over many steps).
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


def _cast_osc(osc: BeltOscillator, dtype) -> BeltOscillator:
    def cast(x):
        if eqx.is_array(x) and jnp.issubdtype(x.dtype, jnp.floating):
            return x.astype(dtype)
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
    r"""Initial [`jaxfric.LaneState`][] for 1-D arrays `xi`, `v` at time `t0`.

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
        ev=jnp.zeros(xi.shape, bool),
        h_ev=zeros,
        lo=zeros,
        hi=zeros,
        n_iter=izeros,
        n_sticks=sticking.astype(jnp.int32),
        first_stick_time=jnp.where(sticking, t, jnp.inf).astype(dtype),
        n_steps=izeros,
        result=izeros,
        t_c=zeros,
    )


def _crossing_guess(v0, v1, a0, h, V0):
    """First guess theta in (0, 1] for the crossing of w = 0 inside a step: the secant of
    v(theta h) - V0 over the step; for a step that starts on w = 0 (after a reversal) the
    secant of (v(theta h) - V0) / theta, whose value at theta = 0 is h a0. It only seeds the
    safeguarded Newton iteration on the RK step length (which costs one or two more loop
    iterations per event than a five-iteration root of the Hermite cubic did, but every lane
    evaluates the guess in every iteration)."""
    c0 = v0 - V0
    e0 = jnp.where(c0 == 0, h * a0, c0)
    den = e0 - (v1 - V0)
    th = jnp.clip(e0 / jnp.where(den == 0, 1.0, den), 0.0, 1.0)
    return jnp.where(th > 0, th, 0.5)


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
    rem = t_target - st.t
    remaining = jnp.maximum(rem + st.t_c if _compensated_clock(rem.dtype) else rem, 0.0)
    trunc = remaining <= dt + _clock_slack(t_target)
    return trunc, jnp.where(trunc, remaining, dt)


def _step_length(st: LaneState, t_target, dt):
    """`_nominal_step` and the step of this iteration (the trial step `h_ev` of a lane
    refining an event)."""
    trunc, h_nom = _nominal_step(st, t_target, dt)
    h = jnp.where(st.ev, lax.stop_gradient(st.h_ev), h_nom)
    return trunc, h_nom, h


# what one exact-switch iteration does with a lane (the case code carried with the proposal)
_C_FROZEN = 0  # inactive (at its target or failed): unchanged
_C_SLIP = 1  # slip step accepted
_C_EVENT = 2  # slip step crosses w = 0: rejected, start locating the crossing
_C_REFINE = 3  # next Newton trial for the crossing (this trial ended before it)
_C_REFINE_PAST = 10  # next Newton trial for the crossing (this trial ended past it)
_C_TO_STICK = 4  # crossing located, the mass sticks
_C_REVERSE = 5  # crossing located, the slip direction reverses
_C_STUCK = 6  # stick phase goes on to the end of the step
_C_EXIT = 7  # stick phase ends inside the step
_C_NONFINITE = 8  # the step gave a non-finite state: the lane fails, frozen
_C_SLIP_END = 9  # slip step accepted, it ends at the target time


class _Proposal(NamedTuple):
    """The RK step of every lane (length `h`; `xi1`, `v1`, `a1` at its end) and what the
    iteration will do with it (`case`, a `_C_*` code)."""

    xi1: Array
    v1: Array
    a1: Array
    case: Array
    h: Array


def _event_delta(V0, v1, a1):
    """Newton correction of the step length from the end point onto w = 0 (and whether the
    acceleration allows one)."""
    a1_sg = lax.stop_gradient(a1)
    a1_ok = a1_sg != 0
    a1_safe = jnp.where(a1_ok, a1_sg, 1.0)
    return jnp.where(a1_ok, (V0 - v1) / a1_safe, 0.0), a1_ok, a1_safe


def _exact_propose(osc, st: LaneState, t_target, dt, tab: ButcherTableau, max_iter: int):
    """The RK step of every lane in its slip direction (rejected full step, refinement trial,
    or accepted step) and the case code of each lane for `_exact_accept`."""
    dtype = st.xi.dtype
    sg = lax.stop_gradient
    D, V0 = osc.D, osc.V0
    mu0 = osc.mu_static
    trunc, h_nom, h = _step_length(st, t_target, dt)
    stick = st.mode == STICK
    s = jnp.where(st.mode == SLIP_BACKWARD, -1.0, 1.0).astype(dtype)

    def accel(x, u):
        return osc.acceleration(x, u, s)

    xi1, v1, a1 = _rk(accel, st.xi, st.v, st.a, h, tab)

    g0 = s * (V0 - st.v)
    g1 = s * (V0 - v1)
    crossed = ((g1 < 0) | ((g1 == 0) & (g0 > 0))) & (h > 0)
    tol = 16 * jnp.finfo(dtype).eps * (jnp.abs(V0) + jnp.abs(sg(st.v)))
    resid = sg(V0 - v1)
    # (a lane starting on w = 0 must not accept the trivial root h = 0)
    converged = (h > 0) & ((jnp.abs(resid) <= tol) | (st.n_iter >= max_iter))
    delta, _, _ = _event_delta(V0, v1, a1)
    sticks = jnp.abs(xi1 + sg(v1) * delta + 2.0 * D * V0) <= mu0
    exits = mu0 - 2.0 * D * V0 - st.xi <= V0 * h_nom  # (V0 > 0)
    slip_case = jnp.where(
        st.ev,
        jnp.where(
            converged,
            jnp.where(sticks, _C_TO_STICK, _C_REVERSE),
            jnp.where(g1 > 0, _C_REFINE, _C_REFINE_PAST),
        ),
        jnp.where(crossed, _C_EVENT, jnp.where(trunc, _C_SLIP_END, _C_SLIP)),
    )
    case = jnp.where(stick, jnp.where(exits, _C_EXIT, _C_STUCK), slip_case)
    # finiteness from the RK proposal and the event correction; stick lanes are analytic
    finite = stick | (
        jnp.isfinite(xi1) & jnp.isfinite(v1) & jnp.isfinite(a1) & jnp.isfinite(delta)
    )
    active = (st.result == RESULTS.success) & (st.t < t_target)
    case = jnp.where(active, jnp.where(finite, case, _C_NONFINITE), _C_FROZEN)
    return _Proposal(xi1, v1, a1, case.astype(jnp.int32), h)


def _exact_step(osc, st: LaneState, t_target, dt, tab: ButcherTableau, max_iter: int):
    """One iteration of every lane (exact switch). Returns the new state and the mask of lanes
    whose clock moved."""
    pr = _exact_propose(osc, st, t_target, dt, tab, max_iter)
    return _exact_accept(osc, st, pr, t_target)


def _exact_accept(osc, st: LaneState, pr: _Proposal, t_target):
    """The event logic of one exact-switch iteration given the proposal
    `pr = _exact_propose(osc, st, t_target, dt, tab, max_iter)`.

    Split from the proposal for speed: XLA:CPU recomputes cheap elementwise producers inside
    every consumer fusion (one per `LaneState` field). The solver loop therefore carries the
    proposal and the lane's case code (computed once, at the end of the previous iteration),
    and each field here is a select on the case of a few cheap values.
    `_exact_step` = propose + accept."""
    dtype = st.xi.dtype
    sg = lax.stop_gradient
    D, V0 = osc.D, osc.V0
    mu0 = osc.mu_static
    # (no lane refining an event sticks, so for stick lanes h is the nominal step)
    xi1, v1, a1, case, h = pr
    vV0 = jnp.broadcast_to(V0, st.v.shape).astype(dtype)

    def sel(default, *pairs):
        out = default
        for c, val in pairs:
            out = jnp.where(case == c, val, out)
        return out

    # accepted event: implicit-function-theorem correction (value ~ round-off, exact gradient)
    delta, a1_ok, a1_safe = _event_delta(V0, v1, a1)
    xi_ev = xi1 + sg(v1) * delta
    # reversal: friction mu(0) in the new direction -s
    s_rev = jnp.where(st.mode == SLIP_BACKWARD, 1.0, -1.0).astype(dtype)
    a_rev = -2.0 * D * V0 - xi_ev + s_rev * mu0
    # stick lanes: analytic. Exit time t + max(h_exit, 0) in value (round-off may make h_exit
    # slightly negative) with the derivative of h_exit always (consistent with xi_exit even
    # for a lane starting at the exit state; jnp.maximum would split it at the tie)
    xi_exit = mu0 - 2.0 * D * V0
    h_exit = (xi_exit - st.xi) / V0
    h_exit_pos = h_exit - sg(jnp.minimum(h_exit, 0.0))
    # the clock advances by the step (to the event: h + delta), compensated (Kahan)
    dt_step = sel(
        jnp.zeros_like(h),
        (_C_SLIP, h),
        (_C_TO_STICK, h + delta),
        (_C_REVERSE, h + delta),
        (_C_STUCK, h),
        (_C_EXIT, h_exit_pos),
    )
    t_new, t_c_new = _clock_tick(st.t, st.t_c, dt_step)
    frozen = (case == _C_FROZEN) | (case == _C_NONFINITE)
    refine = (case == _C_REFINE) | (case == _C_REFINE_PAST)
    keep_clock = frozen | (case == _C_EVENT) | refine
    # snap to the target at the end of the span; clamp round-off overshoot of event times
    at_end = (case == _C_SLIP_END) | (t_new >= t_target)
    t_new = jnp.where(keep_clock, st.t, jnp.where(at_end, t_target, t_new))
    if _compensated_clock(dtype):
        t_c_new = jnp.where(keep_clock, st.t_c, jnp.where(at_end, 0.0, t_c_new))
    xi_new = sel(
        st.xi,
        (_C_SLIP, xi1),
        (_C_SLIP_END, xi1),
        (_C_TO_STICK, xi_ev),
        (_C_REVERSE, xi_ev),
        (_C_STUCK, st.xi + V0 * h),
        (_C_EXIT, xi_exit + jnp.zeros_like(st.xi)),
    )
    on_line = (case >= _C_TO_STICK) & (case <= _C_EXIT)
    slip_ok = (case == _C_SLIP) | (case == _C_SLIP_END)
    v_new = jnp.where(on_line, vV0, jnp.where(slip_ok, v1, st.v))
    # (at the stick-exit state the forward-slip acceleration is exactly 0)
    a_new = sel(
        st.a,
        (_C_SLIP, a1),
        (_C_SLIP_END, a1),
        (_C_TO_STICK, 0.0),
        (_C_REVERSE, a_rev),
        (_C_STUCK, 0.0),
        (_C_EXIT, 0.0),
    )
    mode_new = sel(
        st.mode,
        (_C_TO_STICK, STICK),
        (_C_REVERSE, -st.mode),
        (_C_STUCK, STICK),
        (_C_EXIT, SLIP_FORWARD),
    ).astype(jnp.int32)

    # locating a crossing: Newton on v(h) = V0 with dv/dh ~ a1, safeguarded by [lo, hi]
    new_event = case == _C_EVENT
    lo = jnp.where(case == _C_REFINE, sg(h), st.lo)
    hi = jnp.where(case == _C_REFINE_PAST, sg(h), st.hi)
    h_newton = sg(h + delta)
    bad = ~a1_ok | (h_newton <= lo) | (h_newton >= hi)
    h_next = jnp.where(bad, 0.5 * (lo + hi), h_newton)
    theta = _crossing_guess(sg(st.v), sg(v1), sg(st.a), sg(h), sg(V0))
    h_ev_new = jnp.where(new_event, sg(theta * h), jnp.where(refine, h_next, st.h_ev))
    lo_new = jnp.where(new_event, 0.0, lo)
    hi_new = jnp.where(new_event, sg(h), hi)
    n_iter_new = jnp.where(new_event, 0, jnp.where(refine, st.n_iter + 1, st.n_iter))

    entered_stick = case == _C_TO_STICK
    n_sticks = st.n_sticks + entered_stick.astype(jnp.int32)
    first = jnp.where(
        entered_stick & jnp.isinf(st.first_stick_time), t_new, st.first_stick_time
    )
    moved = slip_ok | on_line
    n_steps = st.n_steps + moved.astype(jnp.int32)
    result = jnp.where(case == _C_NONFINITE, RESULTS.nonfinite, st.result)

    new = LaneState(
        t=t_new,
        xi=xi_new,
        v=v_new,
        a=a_new.astype(dtype),
        mode=mode_new,
        ev=jnp.where(frozen, st.ev, new_event | refine),
        h_ev=h_ev_new,
        lo=lo_new,
        hi=hi_new,
        n_iter=n_iter_new,
        n_sticks=n_sticks,
        first_stick_time=first,
        n_steps=n_steps,
        result=result,
        t_c=t_c_new.astype(dtype),
    )
    return new, moved


def _smooth_propose(osc, st: LaneState, t_target, dt, tab: ButcherTableau, eps):
    """The RK step of the smoothed model for every lane and its case code (`_C_FROZEN`,
    `_C_SLIP`, `_C_SLIP_END` or `_C_NONFINITE`; the mode is only a label here)."""
    trunc, h = _nominal_step(st, t_target, dt)
    xi1, v1, a1 = _rk(_smooth_accel(osc, eps), st.xi, st.v, st.a, h, tab)
    finite = jnp.isfinite(xi1) & jnp.isfinite(v1) & jnp.isfinite(a1)
    active = (st.result == RESULTS.success) & (st.t < t_target)
    case = jnp.where(
        active,
        jnp.where(finite, jnp.where(trunc, _C_SLIP_END, _C_SLIP), _C_NONFINITE),
        _C_FROZEN,
    )
    return _Proposal(xi1, v1, a1, case.astype(jnp.int32), h)


def _smooth_accept(osc, st: LaneState, pr: _Proposal, t_target, eps):
    """Apply the smoothed step `pr = _smooth_propose(...)` (carried through the solver loop for
    the same reason as the exact switch's proposal, see `_exact_accept`)."""
    dtype = st.xi.dtype
    xi1, v1, a1, case, h = pr
    upd = (case == _C_SLIP) | (case == _C_SLIP_END)
    end = case == _C_SLIP_END
    t_sum, c_sum = _clock_tick(st.t, st.t_c, h)
    t_new = jnp.where(upd, jnp.where(end, t_target, t_sum), st.t)
    if _compensated_clock(dtype):
        t_c_new = jnp.where(upd, jnp.where(end, 0.0, c_sum), st.t_c).astype(dtype)
    else:
        t_c_new = st.t_c
    w = osc.V0 - v1
    in_band = jnp.abs(w) < eps
    mode_new = jnp.where(in_band, STICK, jnp.where(w > 0, SLIP_FORWARD, SLIP_BACKWARD))
    entered = upd & in_band & (st.mode != STICK)
    new = LaneState(
        t=t_new,
        xi=jnp.where(upd, xi1, st.xi),
        v=jnp.where(upd, v1, st.v),
        a=jnp.where(upd, a1.astype(dtype), st.a),
        mode=jnp.where(upd, mode_new, st.mode).astype(jnp.int32),
        ev=st.ev,
        h_ev=st.h_ev,
        lo=st.lo,
        hi=st.hi,
        n_iter=st.n_iter,
        n_sticks=st.n_sticks + entered.astype(jnp.int32),
        first_stick_time=jnp.where(
            entered & jnp.isinf(st.first_stick_time), t_new, st.first_stick_time
        ),
        n_steps=st.n_steps + upd.astype(jnp.int32),
        result=jnp.where(case == _C_NONFINITE, RESULTS.nonfinite, st.result),
        t_c=t_c_new,
    )
    return new, upd


def _smooth_step(osc, st: LaneState, t_target, dt, tab: ButcherTableau, eps):
    return _smooth_accept(osc, st, _smooth_propose(osc, st, t_target, dt, tab, eps), t_target, eps)


def lane_step(
    osc: BeltOscillator,
    state: LaneState,
    t_stop: ArrayLike,
    *,
    dt: ArrayLike = 0.01,
    switch: str = "exact",
    eps: ArrayLike = 1e-4,
    solver: str | ButcherTableau = "rk4",
    max_event_iterations: int = 16,
) -> tuple[LaneState, Array]:
    r"""Advance every lane of a [`jaxfric.LaneState`][] by one iteration towards `t_stop`.

    Each lane takes one step of length `min(dt, t_stop - t)` (an exact-switch lane may instead
    spend the iteration locating an event, or take a sub-step up to an event). A lane reaches
    `t_stop` exactly (its clock is set to `t_stop` on the truncated step); lanes already at
    `t_stop` (or with a non-success result) do not change. Loop `while jnp.any(state.t < t_stop)` (and your own stop
    conditions), e.g. inside `equinox.internal.while_loop`.

    **Arguments:**

    - `osc`: the oscillator (its floating-point arrays are cast to the lanes' dtype).
    - `state`: from [`jaxfric.init_lanes`][] or a previous `lane_step`.
    - `t_stop`: per-lane (or scalar) time to advance towards.
    - `dt`, `switch`, `eps`, `solver`: as [`jaxfric.simulate`][].
    - `max_event_iterations`: cap on the Newton iterations for one event.

    **Returns:** `(new_state, moved)`, `moved` marking the lanes whose clock advanced.
    """
    tab = _get_solver(solver)
    osc = _cast_osc(osc, state.t.dtype)  # (a float64 oscillator must not promote float32 lanes)
    t_stop = jnp.broadcast_to(jnp.asarray(t_stop, state.t.dtype), state.t.shape)
    dt = jnp.asarray(dt, state.t.dtype)
    if switch == "exact":
        return _exact_step(osc, state, t_stop, dt, tab, max_event_iterations)
    if switch == "smooth":
        return _smooth_step(osc, state, t_stop, dt, tab, jnp.asarray(eps, state.t.dtype))
    raise ValueError(f"switch must be 'exact' or 'smooth', got {switch!r}")


# ====================================================================== saving / solution
class SaveAt(eqx.Module):
    """What [`jaxfric.simulate`][] saves.

    **Arguments:**

    - `t1`: save the final state (always available as `Solution.y1`; with `ts=None` it is also
      `Solution.ys[..., 0, :]`).
    - `ts`: optional 1-D array of save times in `[t0, t1]`, non-decreasing, the same for every
      trajectory; every lane hits them exactly (steps are truncated there).
    """

    t1: bool = eqx.field(static=True, default=True)
    ts: Array | None = None


class Solution(eqx.Module):
    """The result of [`jaxfric.simulate`][] (dimensionless units).

    **Fields** (batch shape `...` is that of `y0[..., 2]`):

    - `ts`: `(n_save,)` save times (`[t1]` when saving only the final state).
    - `ys`: `(..., n_save, 2)` states `(xi, xi')` at `ts`.
    - `modes`: `(..., n_save)` int8 modes at `ts` ([`jaxfric.SLIP_FORWARD`][] = 1,
      [`jaxfric.STICK`][] = 0, [`jaxfric.SLIP_BACKWARD`][] = -1).
    - `y1`: `(..., 2)` final state; `mode1`: `(...,)` final mode.
    - `first_stick_time`: `(...,)` time of the first stick (`inf` if never; `t0` if starting in
      stick). For the smoothed switch: the first step end inside the band `|w| < eps`.
    - `n_sticks`: `(...,)` number of stick phases (band entries for the smoothed switch).
    - `n_steps`: `(...,)` accepted steps (stick phases and event sub-steps included).
    - `result`: `(...,)` int32 [`jaxfric.RESULTS`][] codes.
    - `t0`, `t1`: the time span.
    """

    ts: Array
    ys: Array
    modes: Array
    y1: Array
    mode1: Array
    first_stick_time: Array
    n_sticks: Array
    n_steps: Array
    result: Array
    t0: Array
    t1: Array

    @property
    def success(self) -> Array:
        """Boolean array: `result == RESULTS.success`."""
        return self.result == RESULTS.success

    def physical_ts(self, osc: BeltOscillator) -> Array:
        """Save times in seconds (needs an oscillator built by `from_physical`)."""
        return osc.to_physical_time(self.ts)

    def physical_ys(self, osc: BeltOscillator) -> Array:
        """Saved states as `(x [m], x' [m/s])`."""
        return osc.to_physical_state(self.ys)

    def to_physical(self, osc: BeltOscillator) -> Solution:
        """A copy with times in seconds and states in `(m, m/s)`."""
        return eqx.tree_at(
            lambda s: (s.ts, s.ys, s.y1, s.first_stick_time, s.t0, s.t1),
            self,
            (
                osc.to_physical_time(self.ts),
                osc.to_physical_state(self.ys),
                osc.to_physical_state(self.y1),
                osc.to_physical_time(self.first_stick_time),
                osc.to_physical_time(self.t0),
                osc.to_physical_time(self.t1),
            ),
        )


class _Config(NamedTuple):
    switch: str
    tab: ButcherTableau
    n_save: int
    save_ts: bool
    max_steps: int
    kind: str
    max_event_iterations: int


def _solve_lanes(osc, xi0, v0, t0, t1, dt, ts, eps, config: _Config):
    """Integrate 1-D lane arrays; returns a dict of per-lane outputs."""
    dtype = xi0.dtype
    n = xi0.shape[0]
    st = init_lanes(osc, xi0, v0, t0, switch=config.switch, eps=eps)
    n_save = config.n_save
    if config.save_ts:
        xs = jnp.zeros((n, n_save), dtype)
        vs = jnp.zeros((n, n_save), dtype)
        ms = jnp.zeros((n, n_save), jnp.int8)
    else:
        xs = vs = ms = None
    k = jnp.zeros((n,), jnp.int32)
    lanes = jnp.arange(n)

    def save(carry_saves, st, k, moved_or_start):
        xs, vs, ms = carry_saves
        ts_k = ts[jnp.minimum(k, n_save - 1)]
        hit = moved_or_start & (k < n_save) & (st.t >= ts_k)
        idx = jnp.where(hit, k, n_save)  # out of bounds -> dropped
        xs = xs.at[lanes, idx].set(st.xi, mode="drop")
        vs = vs.at[lanes, idx].set(st.v, mode="drop")
        ms = ms.at[lanes, idx].set(st.mode.astype(jnp.int8), mode="drop")
        return (xs, vs, ms), k + hit.astype(jnp.int32)

    def target(st, k):
        if config.save_ts:
            ts_k = ts[jnp.minimum(k, n_save - 1)]
            return jnp.where(k < n_save, jnp.minimum(ts_k, t1), t1)
        return jnp.broadcast_to(t1, st.t.shape)

    def cond(carry):
        st, k = carry[:2]
        pending = st.t < t1
        if config.save_ts:
            pending = pending | (k < n_save)
        return jnp.any(pending & (st.result == RESULTS.success))

    def body(carry):
        st, k, saves, pr = carry
        tt = target(st, k)
        if config.switch == "exact":
            st2, _ = _exact_accept(osc, st, pr, tt)
        else:
            st2, _ = _smooth_accept(osc, st, pr, tt, eps)
        if config.save_ts:
            saves, k = save(saves, st2, k, st2.result == RESULTS.success)
        # the next iteration's RK proposal, carried (see _exact_accept)
        return st2, k, saves, propose(st2, target(st2, k))

    def propose(st, tt):
        if config.switch == "exact":
            return _exact_propose(osc, st, tt, dt, config.tab, config.max_event_iterations)
        return _smooth_propose(osc, st, tt, dt, config.tab, eps)

    init = (st, k, (xs, vs, ms), propose(st, target(st, k)))
    st, k, saves, _ = eqxi.while_loop(
        cond, body, init, max_steps=config.max_steps, kind=config.kind
    )
    pending = st.t < t1
    if config.save_ts:
        pending = pending | (k < n_save)
    result = jnp.where(
        (st.result == RESULTS.success) & pending, RESULTS.max_steps_reached, st.result
    )
    out = dict(
        xi1=st.xi,
        v1=st.v,
        mode1=st.mode.astype(jnp.int8),
        first_stick_time=st.first_stick_time,
        n_sticks=st.n_sticks,
        n_steps=st.n_steps,
        result=result.astype(jnp.int32),
    )
    if config.save_ts:
        out["xs"], out["vs"], out["ms"] = saves
    return out


@eqx.filter_jit
def _solve_chunk(osc, xi0, v0, t0, t1, dt, ts, eps, config: _Config, n_devices: int):
    if n_devices == 1:
        return _solve_lanes(osc, xi0, v0, t0, t1, dt, ts, eps, config)
    from jax.sharding import Mesh, PartitionSpec as P

    mesh = Mesh(np.array(jax.devices()[:n_devices]), ("lanes",))
    f = jax.shard_map(
        lambda o, x, v, a, b, c, d, e: _solve_lanes(o, x, v, a, b, c, d, e, config),
        mesh=mesh,
        in_specs=(P(), P("lanes"), P("lanes"), P(), P(), P(), P(), P()),
        out_specs=P("lanes"),
        check_vma=False,
    )
    return f(osc, xi0, v0, t0, t1, dt, ts, eps)


def _float_dtype(y0, osc):
    y0 = jnp.asarray(y0)
    if jnp.issubdtype(y0.dtype, jnp.floating):
        return y0.dtype
    leaves = [x for x in jax.tree.leaves(osc) if eqx.is_array(x)]
    return jnp.result_type(*leaves, float) if leaves else jnp.result_type(float)


def _default_max_steps(t0, t1, dt, n_save, switch):
    n = math.ceil((t1 - t0) / dt)
    if switch == "smooth":
        m = n + n_save + 16
    else:
        m = 2 * n + 4 * n_save + 1024
    # round up to a power of two so that nearby spans share a compilation
    return int(2 ** math.ceil(math.log2(max(m, 16))))


def simulate(
    osc: BeltOscillator,
    y0: ArrayLike,
    t1: ArrayLike,
    *,
    dt: ArrayLike = 0.01,
    t0: ArrayLike = 0.0,
    switch: str = "exact",
    eps: ArrayLike = 1e-4,
    solver: str | ButcherTableau = "rk4",
    saveat: SaveAt | None = None,
    chunk_size: int | None = None,
    max_steps: int | None = None,
    kind: str = "checkpointed",
    devices: int | None = None,
    max_event_iterations: int = 16,
    throw: bool = False,
) -> Solution:
    r"""Integrate the mass-on-a-belt oscillator for a batch of initial states.

    Solves eqs. (10)-(11), $\xi'' + 2 D \xi' + \xi = \operatorname{sign}(w)\,\mu(|w|)$,
    $w = V_0 - \xi'$, with fixed-step explicit Runge-Kutta on per-trajectory clocks (see the
    module docstring for the algorithm).

    **Arguments:**

    - `osc`: the dimensionless [`jaxfric.BeltOscillator`][] (a pytree of arrays: changing only
      parameter values does not recompile).
    - `y0`: initial states, shape `(..., 2)` = `(xi, xi')`; any batch shape. The computation runs
      in `y0`'s floating dtype (float32 or float64; the oscillator is cast to it).
    - `t1`: final time (dimensionless, > `t0`).
    - `dt`: step length (> 0). For the smoothed switch `dt` must resolve the band: the smoothed
      system is stiff, with a friction slope of order `mu(0)/eps` inside `|w| < eps`, so explicit
      RK needs roughly `dt < eps / mu(0)` there to be stable.
    - `t0`: initial time.
    - `switch`: `"exact"` (default; Filippov stick/slip with located events, analytic stick) or
      `"smooth"` (`sign(w)` replaced by the C^1 cubic regularisation of width `eps`,
      [`jaxfric.smooth_sign`][]; differentiable everywhere, approximate).
    - `eps`: width of the smoothed switch.
    - `solver`: `"rk4"` (classical, order 4) or `"dp5"` (Dormand-Prince 5 used with a fixed step,
      order 5), or a [`jaxfric.ButcherTableau`][].
    - `saveat`: a [`jaxfric.SaveAt`][]; default: only the final state.
    - `chunk_size`: trajectories per chunk (default `65536`); larger batches are processed chunk
      by chunk (memory bounded by one chunk), each chunk sharded over the devices.
    - `max_steps`: cap on loop iterations per chunk (default: about twice the number of steps,
      plus room for events); lanes that do not reach `t1` get `RESULTS.max_steps_reached`.
    - `kind`: loop kind of `equinox.internal.while_loop`: `"checkpointed"` (default; supports
      reverse-mode `jax.grad`) or `"lax"` (supports forward-mode `jax.jvp`/`jax.jacfwd`).
    - `devices`: number of `jax.devices()` to shard over (default: all).
    - `max_event_iterations`: cap on Newton iterations per event.
    - `throw`: raise a `RuntimeError` (outside jit) if any trajectory failed.

    **Returns:** a [`jaxfric.Solution`][].

    !!! example

        ```python
        osc = jf.BeltOscillator.paper_example(D=0.03)
        sol = jf.simulate(osc, jnp.array([[0.3, 0.0], [0.35, 0.1]]), 300.0)
        sol.y1, sol.first_stick_time, sol.n_sticks
        ```
    """
    if not isinstance(osc, BeltOscillator):
        raise TypeError(f"osc must be a jaxfric.BeltOscillator, got {type(osc).__name__}")
    if switch not in ("exact", "smooth"):
        raise ValueError(f"switch must be 'exact' or 'smooth', got {switch!r}")
    if kind not in ("checkpointed", "lax", "bounded"):
        raise ValueError(f"kind must be 'checkpointed', 'lax' or 'bounded', got {kind!r}")
    tab = _get_solver(solver)
    check_state(y0, "y0")
    saveat = SaveAt() if saveat is None else saveat
    if not isinstance(saveat, SaveAt):
        raise TypeError("saveat must be a jaxfric.SaveAt")
    concrete = all(is_concrete(x) for x in (t0, t1, dt))
    if not concrete:
        raise ValueError("t0, t1 and dt must be concrete (not traced) values")
    t0f, t1f, dtf = (float(np.asarray(x)) for x in (t0, t1, dt))
    for name, val in (("t0", t0f), ("t1", t1f), ("dt", dtf)):
        if not np.isfinite(val):
            raise ValueError(f"{name} must be finite, got {val}")
    if not t1f > t0f:
        raise ValueError(f"t1 must be > t0, got t0 = {t0f:g}, t1 = {t1f:g}")
    if not dtf > 0:
        raise ValueError(f"dt must be > 0, got {dtf:g}")
    if switch == "smooth" and is_concrete(eps) and not float(np.asarray(eps)) > 0:
        raise ValueError(f"eps must be > 0 for the smoothed switch, got {float(np.asarray(eps)):g}")
    if chunk_size is not None and (int(chunk_size) != chunk_size or chunk_size < 1):
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    if max_steps is not None and (int(max_steps) != max_steps or max_steps < 1):
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")

    dtype = _float_dtype(y0, osc)
    osc = _cast_osc(osc, dtype)
    y0 = jnp.asarray(y0, dtype)
    batch_shape = y0.shape[:-1]
    flat = y0.reshape(-1, 2)
    n = flat.shape[0]

    if saveat.ts is not None:
        ts = jnp.asarray(saveat.ts, dtype)
        if ts.ndim != 1 or ts.shape[0] == 0:
            raise ValueError(f"SaveAt.ts must be a non-empty 1-D array, got shape {ts.shape}")
        if is_concrete(ts):
            tsn = np.asarray(ts)
            if not np.all(np.isfinite(tsn)):
                raise ValueError("SaveAt.ts must be finite")
            if np.any(np.diff(tsn) < 0):
                raise ValueError("SaveAt.ts must be non-decreasing")
            if tsn[0] < t0f or tsn[-1] > t1f:
                raise ValueError(
                    f"SaveAt.ts must lie in [t0, t1] = [{t0f:g}, {t1f:g}], got "
                    f"[{tsn[0]:g}, {tsn[-1]:g}]"
                )
        save_ts = True
    else:
        ts = jnp.asarray([t1f], dtype)
        save_ts = False
    n_save = int(ts.shape[0])

    if max_steps is None:
        max_steps = _default_max_steps(t0f, t1f, dtf, n_save if save_ts else 0, switch)
    n_dev_avail = len(jax.devices())
    n_dev = n_dev_avail if devices is None else int(devices)
    if not 1 <= n_dev <= n_dev_avail:
        raise ValueError(f"devices must be in [1, {n_dev_avail}], got {devices!r}")
    config = _Config(
        switch=switch,
        tab=tab,
        n_save=n_save,
        save_ts=save_ts,
        max_steps=int(max_steps),
        kind=kind,
        max_event_iterations=int(max_event_iterations),
    )
    chunk = 65536 if chunk_size is None else int(chunk_size)
    chunk = min(chunk, n)
    chunk = -(-chunk // n_dev) * n_dev  # multiple of the device count
    t0a = jnp.asarray(t0f, dtype)
    t1a = jnp.asarray(t1f, dtype)
    dta = jnp.asarray(dtf, dtype)
    epsa = jnp.asarray(eps, dtype)

    outs = []
    for start in range(0, n, chunk):
        part = flat[start : start + chunk]
        m = part.shape[0]
        if m < chunk:
            pad = jnp.broadcast_to(flat[:1], (chunk - m, 2))
            part = jnp.concatenate([part, pad], axis=0)
        o = _solve_chunk(osc, part[:, 0], part[:, 1], t0a, t1a, dta, ts, epsa, config, n_dev)
        if m < chunk:
            o = jax.tree.map(lambda x: x[:m], o)
        outs.append(o)
    if len(outs) == 1:
        out = outs[0]
    else:
        out = jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=0), *outs)

    y1 = jnp.stack([out["xi1"], out["v1"]], axis=-1)
    if save_ts:
        ys = jnp.stack([out["xs"], out["vs"]], axis=-1)
        modes = out["ms"]
    else:
        ys = y1[:, None, :]
        modes = out["mode1"][:, None]
    sol = Solution(
        ts=ts,
        ys=ys.reshape(*batch_shape, n_save, 2),
        modes=modes.reshape(*batch_shape, n_save),
        y1=y1.reshape(*batch_shape, 2),
        mode1=out["mode1"].reshape(batch_shape),
        first_stick_time=out["first_stick_time"].reshape(batch_shape),
        n_sticks=out["n_sticks"].reshape(batch_shape),
        n_steps=out["n_steps"].reshape(batch_shape),
        result=out["result"].reshape(batch_shape),
        t0=t0a,
        t1=t1a,
    )
    if throw:
        res = sol.result
        if is_concrete(res):
            bad = np.asarray(res).ravel()
            bad = bad[bad != RESULTS.success]
            if bad.size:
                raise RuntimeError(
                    f"simulate: {bad.size} trajectory(ies) failed; first: "
                    f"{RESULTS.message(int(bad[0]))} (code {int(bad[0])})"
                )
        else:
            sol = eqx.error_if(
                sol, jnp.any(res != RESULTS.success), "simulate: a trajectory failed"
            )
    return sol
