r"""Temporary compatibility shim: the old basin lane-kernel interface (`make_lanes`, `step`,
`StepEvents`) on top of the integrator core, for `_attractors.py` until it steps with the core
directly. It has no stepping or event location of its own: one `step` is one iteration of the
core's exact switch (RK4, located section crossings and sticks, grazing detection).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .._integrate import (
    _C_EVENT,
    _C_REFINE_PAST,
    _C_REVERSE,
    _cast_osc,
    EV_GRAZE,
    ExactSwitch,
    init_lanes,
    LaneState,
    resume,
    RK4,
    SLIP_FORWARD,
    STOP_NONE,
    STOP_SECTION,
    STOP_STICK,
    where_lanes,
)


Lanes = LaneState

_SWITCH = ExactSwitch(tab=RK4, stop_at_section=True, stop_at_stick=True)


class StepEvents(NamedTuple):
    stuck: jnp.ndarray  # stuck in this iteration
    section: jnp.ndarray  # reached the section xi' = 0 (forward slip, xi > xi_S)
    touched: jnp.ndarray  # a crossing of w = 0 was detected in this iteration
    reversed: jnp.ndarray  # a crossing of w = 0 reversed the slip direction
    amplitude: jnp.ndarray  # xi - xi_S (meaningful where section)
    stick_xi: jnp.ndarray  # xi where it stuck (meaningful where stuck)


def make_lanes(osc, xi, v, dt, d=None) -> LaneState:
    """Fresh lanes at `(xi, v)` at time 0 (`dt` and `d` are accepted for the old signature;
    the core takes the direction from `sign(w)` and the stick test)."""
    xi = jnp.asarray(xi)
    return init_lanes(_cast_osc(osc, xi.dtype), xi, jnp.asarray(v, xi.dtype), 0.0)


def step(osc, ln: LaneState, dt, *, resolve_stick: bool = False):
    """One iteration of the core's exact switch. With `resolve_stick` a lane that sticks
    jumps over the analytic stick phase to the exit state (time included) at once."""
    osc = _cast_osc(osc, ln.xi.dtype)
    dt = jnp.asarray(dt, ln.xi.dtype)
    # a target well beyond the step: every lane takes its nominal step dt
    target = ln.t + 4 * dt
    pr = _SWITCH.propose(osc, ln, target, dt)
    new, _ = _SWITCH.accept(osc, ln, pr, target)
    section = new.stop == STOP_SECTION
    stuck = new.stop == STOP_STICK
    ev = StepEvents(
        stuck=stuck,
        section=section,
        touched=(pr.case == _C_EVENT) | ((pr.case == _C_REFINE_PAST) & (ln.ev == EV_GRAZE)),
        reversed=pr.case == _C_REVERSE,
        amplitude=new.xi - osc.steady_state(),
        stick_xi=new.xi,
    )
    if resolve_stick:
        V0 = osc.V0
        x_exit = osc.mu_static - 2.0 * osc.D * V0
        jumped = eqx.tree_at(
            lambda s: (s.t, s.xi, s.v, s.a, s.mode),
            new,
            (
                new.t + (x_exit - new.xi) / V0,
                jnp.full_like(new.xi, x_exit),
                jnp.full_like(new.v, V0),
                jnp.zeros_like(new.a),
                jnp.full_like(new.mode, SLIP_FORWARD),
            ),
        )
        new = where_lanes(stuck, jumped, new)
    new = resume(new, new.stop != STOP_NONE)
    return new, ev
