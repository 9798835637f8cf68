"""The smoothed switch: `sign(w)` replaced by the C^1 cubic of width `eps` (one smooth vector
field, no events; the mode is only a label, `STICK` inside the band `|w| < eps`)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array

from ._base import _C_FROZEN, _C_NONFINITE, _C_SLIP, _C_SLIP_END, _Proposal, AbstractSwitch
from ._field import _smooth_accel
from ._lanes import (
    _clock_tick,
    _compensated_clock,
    _nominal_step,
    LaneState,
    RESULTS,
    SLIP_BACKWARD,
    SLIP_FORWARD,
    STICK,
    STOP_NONE,
)
from ._tableau import _rk, ButcherTableau


def _smooth_propose(osc, st: LaneState, t_target, dt, tab: ButcherTableau, eps):
    """The RK step of the smoothed model for every lane and its case code (`_C_FROZEN`,
    `_C_SLIP`, `_C_SLIP_END` or `_C_NONFINITE`; the mode is only a label here)."""
    trunc, h = _nominal_step(st, t_target, dt)
    xi1, v1, a1 = _rk(_smooth_accel(osc, eps), st.xi, st.v, st.a, h, tab)
    finite = jnp.isfinite(xi1) & jnp.isfinite(v1) & jnp.isfinite(a1)
    active = (st.result == RESULTS.success) & (st.t < t_target) & (st.stop == STOP_NONE)
    case = jnp.where(
        active,
        jnp.where(finite, jnp.where(trunc, _C_SLIP_END, _C_SLIP), _C_NONFINITE),
        _C_FROZEN,
    )
    return _Proposal(xi1, v1, a1, case.astype(jnp.int32), h)


def _smooth_accept(osc, st: LaneState, pr: _Proposal, t_target, eps):
    """Apply the smoothed step `pr = _smooth_propose(...)` (carried through the solver loop for
    the same reason as the exact switch's proposal, see `_base`)."""
    dtype = st.xi.dtype
    xi1, v1, a1, case, h = pr[:5]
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
        stop=st.stop,
    )
    return new, upd


class SmoothSwitch(AbstractSwitch):
    """The smoothed switch with tableau `tab` and band width `eps` (an array: changing it
    does not recompile). Stop conditions are not offered (no events are located)."""

    tab: ButcherTableau = eqx.field(static=True)
    eps: Array

    def propose(self, osc, st, t_target, dt):
        return _smooth_propose(osc, st, t_target, dt, self.tab, self.eps)

    def accept(self, osc, st, pr, t_target):
        return _smooth_accept(osc, st, pr, t_target, self.eps)
