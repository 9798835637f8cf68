r"""The orbit computations' use of the stick/slip core (`jaxfric._integrate`).

- `ForwardSlidingSwitch`: a switch of the core's interface (`AbstractSwitch`) for the
  smooth *forward-sliding* flow $\xi'' + 2D\xi' + \xi = \mu(V_0 - \xi')$ without the switch
  at $w = 0$ (the sliding return map is its analytic continuation, also where an orbit
  reaches $w = 0$), in the shifted coordinate $z = \xi - \xi_S$ (round-off scales with the
  amplitude, which matters near the Hopf point). It stops a lane at its first downward
  crossing of $\xi' = 0$, located like the core's section stop: Newton on the length of the
  RK step, with the core's implicit-function-theorem correction (`_event_delta`).
- `locate_in_step`: an event inside an accepted RK step (the extrema of $\xi'$ and $\xi$),
  located the same way, by Newton on the step length.
- `rk_stages_looped`: the core's RK step with the stages in a loop (compile time).
- The solver names of the orbit functions and their default steps.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import numpy as np

from .._checks import check_positive
from .._integrate import (
    _C_FROZEN,
    _C_NONFINITE,
    _C_REFINE,
    _C_REFINE_PAST,
    _C_SEC_EVENT,
    _C_SECTION,
    _C_SLIP,
    _C_SLIP_END,
    _clock_tick,
    _crossing_guess,
    _event_delta,
    _plain_osc,
    _Proposal,
    _step_length,
    AbstractSwitch,
    ButcherTableau,
    EV_NONE,
    EV_SECTION,
    get_solver,
    init_lanes,
    LaneState,
    RESULTS,
    SLIP_FORWARD,
    STOP_NONE,
    STOP_SECTION,
)
from .._integrate._tableau import _OLD_SOLVER_NAMES
from .._oscillator import batch_shape


# ----------------------------------------------------------------------------- solvers
# the orbit solvers (accurate enough for shooting to 1e-13) and their default steps
_DEFAULT_DT = {"dopri8": 0.05, "dopri5": 0.01, "tsit5": 0.01}


def tableau(solver: str) -> ButcherTableau:
    """The core's tableau for an orbit solver name (`"dopri8"`, `"dopri5"`, `"tsit5"`; the
    older `"dop853"`, `"dp5"` warn)."""
    if solver not in _DEFAULT_DT and solver not in _OLD_SOLVER_NAMES:
        raise ValueError(
            f"solver must be one of {', '.join(map(repr, _DEFAULT_DT))}, got {solver!r}"
        )
    return get_solver(solver)


def default_dt(dt, solver):
    name = tableau(solver).name  # validates the name
    if dt is not None:
        check_positive(dt, "dt")
        return float(dt)
    return _DEFAULT_DT[name]


def max_steps_for(max_time, dt):
    check_positive(max_time, "max_time")
    return int(math.ceil(float(max_time) / dt))


def osc_dtype(osc, *xs):
    leaves = [osc.D, osc.V0, *jax.tree.leaves(osc.law), *xs]
    return jnp.result_type(*[jnp.asarray(x).dtype for x in leaves])


def lane_shape(osc, *xs):
    """The broadcast shape of the oscillator's batch and the arrays `xs` (a tabulated curve is
    one law shared by every lane, not a batch)."""
    return jnp.broadcast_shapes(batch_shape(osc), *[jnp.shape(x) for x in xs])


def plain(osc):
    """`osc` for a jitted kernel: no physical scales, strongly typed parameters of one dtype
    (so oscillators that differ only in those share one compilation)."""
    return _plain_osc(osc, osc_dtype(osc))


def traced(osc, dt, max_steps):
    """dt and max_steps as arrays: jitted functions are not recompiled when they change."""
    return jnp.asarray(dt, osc_dtype(osc)), jnp.asarray(max_steps, jnp.int32)


# ----------------------------------------------------------------------------- RK step
@functools.cache
def _stage_arrays(tab: ButcherTableau):
    """The tableau as arrays (`a` lower-triangular `(n, n)`, `b`), stages after the last
    nonzero weight dropped unless the tableau is FSAL."""
    n = len(tab.c) if tab.fsal else max(i for i, x in enumerate(tab.b) if x != 0.0) + 1
    A = np.zeros((n, n))
    for i, row in enumerate(tab.a[:n]):
        A[i, : len(row)] = row
    return A, np.asarray(tab.b[:n], float)


def rk_stages_looped(accel, xi, v, a0, h, tab: ButcherTableau):
    """The core's RK step (`_integrate._rk`, same tableau, same values to round-off) with the
    stages in a `lax.fori_loop`: one compiled stage body instead of the 13 unrolled stages of
    DOP853, which compiles several times faster inside the orbit loops and their
    derivatives."""
    A_np, b_np = _stage_arrays(tab)
    n = len(b_np)
    shape = jnp.broadcast_shapes(jnp.shape(xi), jnp.shape(v), jnp.shape(a0), jnp.shape(h))
    dtype = jnp.result_type(xi, v, a0, h)
    A = jnp.asarray(A_np, dtype)
    xb, vb = jnp.broadcast_to(xi, shape), jnp.broadcast_to(v, shape)
    Kx = jnp.zeros((n,) + shape, dtype).at[0].set(vb)
    Kv = jnp.zeros((n,) + shape, dtype).at[0].set(jnp.broadcast_to(a0, shape))

    def stage(i, K):
        Kx, Kv = K
        xs = xb + h * jnp.tensordot(A[i], Kx, 1)
        vs = vb + h * jnp.tensordot(A[i], Kv, 1)
        return Kx.at[i].set(vs), Kv.at[i].set(accel(xs, vs))

    Kx, Kv = lax.fori_loop(1, n, stage, (Kx, Kv))
    b = jnp.asarray(b_np, dtype)
    xi1 = xb + h * jnp.tensordot(b, Kx, 1)
    v1 = vb + h * jnp.tensordot(b, Kv, 1)
    a1 = Kv[-1] if tab.fsal else accel(xi1, v1)
    return xi1, v1, a1


# ----------------------------------------------------------------------------- sliding flow
def shifted_accel(osc, xs, d=1.0):
    r"""$z''(z, z')$ in slip with friction direction `d`, $z = \xi - \xi_S$."""

    def accel(z, v):
        w = osc.V0 - v
        return -2.0 * osc.D * v - z + (d * osc.law(d * w) - xs)

    return accel


def sliding_lanes(osc, xs, z, v) -> LaneState:
    """Core lanes of the forward-sliding flow at `(z, v)` (shifted coordinate), time 0."""
    st = init_lanes(osc, z, v)
    return eqx.tree_at(
        lambda s: (s.a, s.mode, s.n_sticks, s.first_stick_time),
        st,
        (
            shifted_accel(osc, xs)(z, v).astype(z.dtype),
            jnp.full(z.shape, SLIP_FORWARD, jnp.int32),
            jnp.zeros(z.shape, jnp.int32),
            jnp.full(z.shape, jnp.inf, z.dtype),
        ),
    )


class ForwardSlidingSwitch(AbstractSwitch):
    """The forward-sliding flow in the shifted coordinate (lanes' `xi` field holds `z`), with
    the stop at the first downward crossing of `xi' = 0` (the section); see the module
    docstring. `osc` must have the lanes' dtype."""

    tab: ButcherTableau = eqx.field(static=True)
    max_event_iterations: int = eqx.field(static=True, default=16)

    def propose(self, osc, st, t_target, dt):
        sg = lax.stop_gradient
        dtype = st.xi.dtype
        accel = shifted_accel(osc, osc.steady_state())
        trunc, _, h = _step_length(st, t_target, dt)
        z1, v1, a1 = rk_stages_looped(accel, st.xi, st.v, st.a, h, self.tab)
        refining = st.ev == EV_SECTION
        tol = 16 * jnp.finfo(dtype).eps * (jnp.abs(osc.V0) + jnp.abs(sg(st.v)))
        converged = (h > 0) & ((jnp.abs(sg(v1)) <= tol) | (st.n_iter >= self.max_event_iterations))
        refine_case = jnp.where(converged, _C_SECTION, jnp.where(v1 > 0, _C_REFINE, _C_REFINE_PAST))
        fresh = jnp.where(trunc, _C_SLIP_END, _C_SLIP)
        fresh = jnp.where((st.v > 0) & (v1 <= 0) & (h > 0), _C_SEC_EVENT, fresh)
        case = jnp.where(refining, refine_case, fresh)
        delta, _, _ = _event_delta(0.0, v1, a1)
        finite = jnp.isfinite(z1) & jnp.isfinite(v1) & jnp.isfinite(a1) & jnp.isfinite(delta)
        active = (st.result == RESULTS.success) & (st.t < t_target) & (st.stop == STOP_NONE)
        case = jnp.where(active, jnp.where(finite, case, _C_NONFINITE), _C_FROZEN)
        return _Proposal(z1, v1, a1, case.astype(jnp.int32), h)

    def accept(self, osc, st, pr, t_target):
        sg = lax.stop_gradient
        dtype = st.xi.dtype
        z1, v1, a1, case, h = pr.xi1, pr.v1, pr.a1, pr.case, pr.h
        delta, a1_ok, _ = _event_delta(0.0, v1, a1)
        z_ev = z1 + sg(v1) * delta
        slip_ok = (case == _C_SLIP) | (case == _C_SLIP_END)
        sec = case == _C_SECTION
        dt_step = jnp.where(case == _C_SLIP, h, jnp.where(sec, h + delta, jnp.zeros_like(h)))
        t_new, t_c_new = _clock_tick(st.t, st.t_c, dt_step)
        refine = (case == _C_REFINE) | (case == _C_REFINE_PAST)
        new_event = case == _C_SEC_EVENT
        keep = (case == _C_FROZEN) | (case == _C_NONFINITE) | new_event | refine
        at_end = (case == _C_SLIP_END) | (t_new >= t_target)
        t_new = jnp.where(keep, st.t, jnp.where(at_end, t_target, t_new))
        t_c_new = jnp.where(keep, st.t_c, jnp.where(at_end, 0.0, t_c_new))
        z_new = jnp.where(slip_ok, z1, jnp.where(sec, z_ev, st.xi))
        v_new = jnp.where(slip_ok, v1, jnp.where(sec, 0.0, st.v))
        # on the section the acceleration of the shifted flow is -z (mu(V0) = xi_S)
        a_new = jnp.where(slip_ok, a1, jnp.where(sec, -z_ev, st.a))
        # Newton on v(h) = 0 safeguarded by the bracket [lo, hi] of the step length
        lo = jnp.where(case == _C_REFINE, sg(h), st.lo)
        hi = jnp.where(case == _C_REFINE_PAST, sg(h), st.hi)
        h_newton = sg(h + delta)
        bad = ~a1_ok | (h_newton <= lo) | (h_newton >= hi)
        h_next = jnp.where(bad, 0.5 * (lo + hi), h_newton)
        th = _crossing_guess(sg(st.v), sg(v1), sg(st.a), sg(h), 0.0)
        h_ev = jnp.where(new_event, sg(th * h), jnp.where(refine, h_next, st.h_ev))
        ev = jnp.where(new_event | refine, EV_SECTION, jnp.where(keep, st.ev, EV_NONE))
        new = LaneState(
            t=t_new,
            xi=z_new,
            v=v_new,
            a=a_new.astype(dtype),
            mode=st.mode,
            ev=ev.astype(jnp.int32),
            h_ev=h_ev,
            lo=jnp.where(new_event, 0.0, lo),
            hi=jnp.where(new_event, sg(h), hi),
            n_iter=jnp.where(new_event, 0, jnp.where(refine, st.n_iter + 1, st.n_iter)),
            n_sticks=st.n_sticks,
            first_stick_time=st.first_stick_time,
            n_steps=st.n_steps + (slip_ok | sec).astype(jnp.int32),
            result=jnp.where(case == _C_NONFINITE, RESULTS.nonfinite, st.result),
            t_c=t_c_new.astype(dtype),
            stop=jnp.where(sec, STOP_SECTION, st.stop).astype(jnp.int32),
        )
        return new, slip_ok | sec


# ----------------------------------------------------------------------------- events in a step
def locate_in_step(accel, x0, v0, a0, h, event, tab, mask, n_iter=6):
    r"""Length $s \in [0, h]$ of the RK step from `(x0, v0)` (first stage `a0`) at which
    `event(x, v, a)` vanishes, by Newton on the step length (derivative by `jax.jvp` of the
    RK step w.r.t. its length), started from the secant between the step's ends. The
    converged $s$ is differentiated by the implicit function theorem (`stop_gradient` of $s$
    plus one Newton correction whose divisor is stopped). Lanes with `mask == False` are not
    used.

    **Returns:** `(x(s), v(s))`, the located point of the discrete flow.
    """
    sg = lax.stop_gradient

    def g_full(x_, v_, a_, s):
        x1, v1, a1 = rk_stages_looped(accel, x_, v_, a_, s, tab)
        return event(x1, v1, a1), (x1, v1)

    g0 = event(sg(x0), sg(v0), sg(a0))
    hh = jnp.broadcast_to(sg(h), jnp.shape(g0))
    one = jnp.ones_like(hh)

    # one compiled RK step: the Newton iterations see the stopped start state; the last pass
    # (i == n_iter, at the converged stopped length) sees the real one, for the derivative
    def body(i, c):
        s, _ = c
        last = i == n_iter
        xin, vin, ain = (jnp.where(last, x, sg(x)) for x in (x0, v0, a0))
        (val, pt), (dval, dpt) = jax.jvp(lambda s_: g_full(xin, vin, ain, s_), (sg(s),), (one,))
        den = jnp.where(mask & (g0 != val), g0 - val, 1.0)
        s_sec = hh * g0 / den
        dv_ = jnp.where(mask & (dval != 0), dval, 1.0)
        s_new = jnp.where(i == 0, s_sec, s - val / dv_)
        s_new = jnp.where(mask & ~last, jnp.clip(s_new, 0.0, hh), s)
        return s_new, (val, dval, pt, dpt)

    dummy = (hh, hh, (hh, hh), (hh, hh))
    _, (val, dval, (x1, v1), (dx, dv)) = lax.fori_loop(0, n_iter + 1, body, (hh, dummy))
    dval = sg(jnp.where(mask & (dval != 0), dval, 1.0))
    ds = jnp.where(mask, -val / dval, 0.0)
    return x1 + sg(dx) * ds, v1 + sg(dv) * ds
