r"""The one stick/slip core: batched fixed-step Runge-Kutta for the mass-on-a-belt oscillator
with the exact (Filippov) or the smoothed switch. Every caller (simulate, basin labelling,
return map, shooting, Floquet multipliers, stick-slip cycle, continuation, fits) steps with it.

The system (the paper's eqs. (10)-(11)):

$$\xi'' + 2 D \xi' + \xi = \operatorname{sign}(w)\, \mu(|w|), \qquad w = V_0 - \xi',$$

with stick ($w = 0$, $\xi' = V_0$) while $|\xi + 2 D V_0| \le \mu(0)$.

## Files

- `_tableau`: `ButcherTableau` and the schemes `RK4`, `DP5`, `TSIT5`, `DOP853` (order 8,
  diffrax's `Dopri8` tableau as literals), `SOLVERS`, `get_solver`, the SoA RK step `_rk`.
- `_field`: the slip vector field step `rk_step` and the smoothed sign `smooth_sign`.
- `_lanes`: `LaneState` (structure of arrays, one entry per lane), `init_lanes`,
  `resume`, `where_lanes`, mode / stop / event codes, the per-lane (Kahan) clock.
- `_base`: the switch interface `AbstractSwitch` (`propose` / `accept` / `step`) and
  `Proposal`.
- `_exact`, `_smooth`: `ExactSwitch`, `SmoothSwitch`.
- `_events`: event location inside a step (Newton on the RK step length with the implicit
  function theorem for derivatives, grazing detection) and the Hermite dense output
  `hermite`.
- `_simulate`: `make_switch`, `lane_step`, `run_lanes`, `active_lanes`,
  `simulate`, `SaveAt`, `Solution`.

## How a lane moves

Every lane has its own clock: in every iteration each active lane takes one explicit RK step
of length `h = min(dt, t_target - t)` (per-lane `t_target`), so an event costs only the lanes
that have one. Exact switch:

- slip with direction `s = sign(w)`: the RK step of the smooth slip field. A sign change of
  `w` in the step rejects it; the crossing is seeded by a secant and located by Newton's
  method on the RK step length itself (the step is redone from its start) until
  `v(h) = V0` to round-off. The stick test decides between stick and reversal. Several
  events in one `dt` work (the lane keeps taking sub-steps); the order is kept across
  switches.
- grazing: if `w` has the same sign at both step ends but the step's cubic Hermite of `w`
  dips through 0, the RK step to the cubic's extremum decides (crossed: the crossing is
  located and the stick test applied; not crossed: a near miss, the shorter step stands).
- stick: analytic, `xi += V0 h`, exit exactly at `xi_exit = mu(0) - 2 D V0` into forward slip.
- optional stops (static flags): `stop_at_section` stops a lane at its first downward
  crossing of `xi' = 0` in forward slip (that is the section `xi' = 0, xi > xi_S`), located
  like a crossing of `w = 0` (`v(h) = 0`): the lane's `t`, `xi` are the crossing, `v = 0`,
  `a = xi_S - xi`, `stop = STOP_SECTION`. `stop_at_stick` stops a lane where it sticks
  (`stop = STOP_STICK`, `mode = STICK`, `xi` the stick position). `resume` clears `stop`.
- derivatives: the located event time is `t + h + delta` with the converged `h` stopped and
  `delta = (target - v1) / stop_gradient(a1)` (value round-off), so `d t_event` and
  `d xi_event = d xi1 + v1 d delta` are the implicit-function-theorem derivatives. Use
  `kind="lax"` loops for `jax.jvp`/`jax.jacfwd` (Floquet multipliers, shooting Jacobians).

## The stepping API

```python
import jax, jax.numpy as jnp
import jaxfric as jf
from jaxfric import _integrate as core

osc = jf.BeltOscillator.paper_example(D=0.04)
xs = osc.steady_state()

def section_return(A, osc):
    # from the section point (xi_S + A, 0) to its next crossing of the section
    st = core.init_lanes(osc, xs + A, jnp.zeros_like(A))
    st = core.run_lanes(osc, st, 1e3, dt=0.05, solver="rk4", stop_at_section=True)
    return st.xi - xs, st.t, st.stop        # P(A), return time, STOP_SECTION if returned

P, T, stop = jax.jit(section_return)(jnp.array([0.1, 0.2]), osc)
dP = jax.jacfwd(lambda a: section_return(a, osc)[0])(jnp.array([0.2]))  # P'(A): multiplier
```

- `init_lanes(osc, xi, v, t0=0, *, switch, eps) -> LaneState` (1-D arrays).
- `lane_step(osc, st, t_stop, *, dt, switch, eps, solver, max_event_iterations,
  stop_at_section, stop_at_stick, grazing) -> (LaneState, moved)`: one iteration.
- `run_lanes(osc, st, t_stop, *, ..., max_steps=None, kind="lax") -> LaneState`: iterate until
  every lane is at `t_stop`, stopped or failed.
- For your own loops at full speed (the proposal carried through the loop):
  `sw = make_switch("exact", solver=..., stop_at_section=True)`, `osc = _cast_osc(osc, dtype)`,
  then `pr = sw.propose(osc, st, t_target, dt)` once and in the body
  `st, moved = sw.accept(osc, st, pr, t_target); pr = sw.propose(osc, st, t_target, dt)`
  (`t_target` a per-lane array of the lanes' dtype).
- Dense output on an accepted step from `(xi0, v0, a0)` to `(xi1, v1, a1)` of length `h`:
  `hermite(xi0, xi1, v0, v1, h, theta)`, `hermite(v0, v1, a0, a1, h, theta)`.
- Tableaus (diffrax's names): `"rk4"`, `"dopri5"`, `"tsit5"`, `"dopri8"` (order 8) or a
  `ButcherTableau`; the older `"dp5"`, `"dop853"` warn.
"""

from ._base import (
    _C_EVENT as _C_EVENT,
    _C_EXIT as _C_EXIT,
    _C_FROZEN as _C_FROZEN,
    _C_GRAZE as _C_GRAZE,
    _C_NONFINITE as _C_NONFINITE,
    _C_REFINE as _C_REFINE,
    _C_REFINE_PAST as _C_REFINE_PAST,
    _C_REVERSE as _C_REVERSE,
    _C_SEC_EVENT as _C_SEC_EVENT,
    _C_SECTION as _C_SECTION,
    _C_SLIP as _C_SLIP,
    _C_SLIP_END as _C_SLIP_END,
    _C_STUCK as _C_STUCK,
    _C_TO_STICK as _C_TO_STICK,
    _Proposal as _Proposal,
    AbstractSwitch as AbstractSwitch,
    Proposal as Proposal,
)
from ._events import (
    _crossing_guess as _crossing_guess,
    _event_delta as _event_delta,
    _graze_candidate as _graze_candidate,
    hermite as hermite,
)
from ._exact import (
    _exact_accept as _exact_accept,
    _exact_propose as _exact_propose,
    ExactSwitch as ExactSwitch,
)
from ._field import (
    _safe_abs as _safe_abs,
    _smooth_accel as _smooth_accel,
    rk_step as rk_step,
    smooth_sign as smooth_sign,
)
from ._lanes import (
    _cast_osc as _cast_osc,
    _clock_slack as _clock_slack,
    _clock_tick as _clock_tick,
    _compensated_clock as _compensated_clock,
    _initial_mode as _initial_mode,
    _nominal_step as _nominal_step,
    _plain_osc as _plain_osc,
    _step_length as _step_length,
    EV_GRAZE as EV_GRAZE,
    EV_LINE as EV_LINE,
    EV_NONE as EV_NONE,
    EV_SECTION as EV_SECTION,
    init_lanes as init_lanes,
    LaneState as LaneState,
    RESULTS as RESULTS,
    resume as resume,
    SLIP_BACKWARD as SLIP_BACKWARD,
    SLIP_FORWARD as SLIP_FORWARD,
    STICK as STICK,
    STOP_NONE as STOP_NONE,
    STOP_SECTION as STOP_SECTION,
    STOP_STICK as STOP_STICK,
    where_lanes as where_lanes,
)
from ._simulate import (
    _Config as _Config,
    _default_max_steps as _default_max_steps,
    _float_dtype as _float_dtype,
    _solve_chunk as _solve_chunk,
    _solve_lanes as _solve_lanes,
    active_lanes as active_lanes,
    DEFAULT_CHUNK_SIZE as DEFAULT_CHUNK_SIZE,
    lane_step as lane_step,
    make_switch as make_switch,
    resolve_devices as resolve_devices,
    run_lanes as run_lanes,
    SaveAt as SaveAt,
    simulate as simulate,
    Solution as Solution,
)
from ._smooth import SmoothSwitch as SmoothSwitch
from ._tableau import (
    _lincomb as _lincomb,
    _rk as _rk,
    ButcherTableau as ButcherTableau,
    DOP853 as DOP853,
    DP5 as DP5,
    get_solver as get_solver,
    RK4 as RK4,
    SOLVERS as SOLVERS,
    TSIT5 as TSIT5,
)
