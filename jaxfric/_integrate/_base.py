"""The switch interface (in the manner of diffrax's `_solver/base.py`): what one iteration of
a lane loop does, split into an RK proposal and its acceptance.

Why the split: XLA:CPU recomputes cheap elementwise producers inside every consumer fusion
(one per `LaneState` field), so a loop that carries the proposal and the lane's case code
(computed once, at the end of the previous iteration) keeps the RK combination out of the
event logic. `step = accept(propose(...))`.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import equinox as eqx
from jaxtyping import Array

from ._lanes import LaneState


# what one iteration does with a lane (the case code carried with the proposal)
_C_FROZEN = 0  # inactive (at its target, stopped at an event, or failed): unchanged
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
_C_SEC_EVENT = 11  # slip step crosses the section xi' = 0: rejected, start locating it
_C_GRAZE = 12  # the step's Hermite cubic of w dips through 0: rejected, check on the RK step
_C_SECTION = 13  # section crossing located: the lane stops there


class Proposal(NamedTuple):
    """The RK step of every lane (length `h`; `xi1`, `v1`, `a1` at its end) and what the
    iteration will do with it (`case`, a `_C_*` code). The exact switch also carries the
    Newton correction `delta` of the step length onto the event it is locating and the
    relative length `theta` of the first trial step of a new event (None for the smooth one)."""

    xi1: Array
    v1: Array
    a1: Array
    case: Array
    h: Array
    delta: Array | None = None
    theta: Array | None = None


_Proposal = Proposal


class AbstractSwitch(eqx.Module):
    """One iteration of a lane loop: every active lane (result `success`, `stop == STOP_NONE`
    and `t < t_target`) takes one step of length `min(dt, t_target - t)`, or spends the
    iteration on locating an event inside its step.

    - `propose(osc, st, t_target, dt) -> Proposal`: the RK step and the case code per lane;
    - `accept(osc, st, pr, t_target) -> (LaneState, moved)`: apply it (`moved`: the lanes whose
      clock advanced);
    - `step(osc, st, t_target, dt)`: both;
    - `advance(osc, st, t_target, dt, n)`: up to `n` ordinary steps per lane, the same values
      as `step` at less cost (a loop runs a `step` and then `advance`).

    `osc` must already have the lanes' floating dtype (`_lanes._cast_osc`); `t_target` is a
    per-lane array.
    """

    @abc.abstractmethod
    def propose(self, osc, st: LaneState, t_target, dt) -> Proposal:
        raise NotImplementedError

    @abc.abstractmethod
    def accept(self, osc, st: LaneState, pr: Proposal, t_target) -> tuple[LaneState, Array]:
        raise NotImplementedError

    def step(self, osc, st: LaneState, t_target, dt) -> tuple[LaneState, Array]:
        return self.accept(osc, st, self.propose(osc, st, t_target, dt), t_target)

    def advance(self, osc, st: LaneState, t_target, dt, n: int) -> LaneState:
        """Up to `n` ordinary steps of each lane (steps that `step` would take as they are: no
        event, no truncation), up to its first other step, which is left to the next `step`.
        The values are those `step` gives, so a loop may interleave the two freely; this is
        the cheaper of the two. The default takes no step."""
        return st
