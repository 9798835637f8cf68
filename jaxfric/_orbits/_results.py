"""Result types and codes of the orbit computations."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._deprecated import warn_deprecated
from .._enum import EnumerationItem, RESULTS
from .._report import ResultModule


# ----------------------------------------------------------------------------- result codes
class _Codes:
    """Integer codes of the orbit outcomes inside jit (per lane); the result Modules wrap them
    as [`jaxfric.RESULTS`][] items: `successful` (the event that ends the computation was
    reached: return to the section; for the stick-slip cycle, the motion stuck again),
    `no_return`, `nonfinite`, `decayed`."""

    success = RESULTS.code(RESULTS.successful)
    no_return = RESULTS.code(RESULTS.no_return)
    nonfinite = RESULTS.code(RESULTS.nonfinite)
    decayed = RESULTS.code(RESULTS.decayed)


ORBIT_CODES = _Codes()


# ----------------------------------------------------------------------------- return map
class ReturnMap(ResultModule):
    r"""The return map of the forward-sliding flow on $\Sigma = \{\xi' = 0, \xi > \xi_S\}$.

    All fields have the broadcast shape of the amplitudes and the oscillator's parameters.

    **Fields:**

    - `amplitude`: the start amplitudes $A$ (start state $(\xi_S + A, 0)$).
    - `image`: $P(A)$, the section amplitude at the next crossing of $\Sigma$.
    - `period`: the return time (dimensionless $\tau$).
    - `velocity_max`, `velocity_min`: the extreme values of $\xi'$ on the way (located to
      round-off at $\xi'' = 0$).
    - `touches_stick`: the orbit reaches $w = 0$ ($\xi' \ge V_0$) before returning; the sliding
      map is then only the analytic continuation of the smooth forward-sliding flow, not the
      motion of the oscillator.
    - `result`: a [`jaxfric.RESULTS`][] item (`successful` = returned, `no_return`,
      `nonfinite`).
    - `derivative`: $P'(A)$ (forward-mode autodiff) if requested, else `None`.
    """

    amplitude: Array
    image: Array
    period: Array
    velocity_max: Array
    velocity_min: Array
    touches_stick: Array
    result: EnumerationItem
    derivative: Array | None = None

    @property
    def valid(self) -> Array:
        """Returned to the section without touching $w = 0$."""
        return (self.result == RESULTS.successful) & ~self.touches_stick

    @property
    def velocity_amplitude(self) -> Array:
        r"""$\max |\xi'|$ along the orbit."""
        return jnp.maximum(self.velocity_max, -self.velocity_min)


# ----------------------------------------------------------------------------- sliding cycles
class LimitCycle(ResultModule):
    r"""A sliding limit cycle (fixed point of the return map $P$).

    **Fields:**

    - `section_amplitude`: $A^*$ with $P(A^*) = A^*$ ($\xi - \xi_S$ on $\Sigma$).
    - `velocity_amplitude`: $\max |\xi'|$ over the cycle.
    - `velocity_max`, `velocity_min`: the extremes of $\xi'$ over the cycle.
    - `period`: the period (dimensionless time).
    - `multiplier`: the nontrivial Floquet multiplier $P'(A^*)$ (autodiff).
    - `stable`: `|multiplier| < 1`.
    - `touches_stick`: the cycle reaches $w = 0$ (then it is not a motion of the oscillator:
      it is caught by stick-slip, the paper's cond. 3).
    - `residual`: $|P(A^*) - A^*|$.
    - `section_state`: the state $(\xi_S + A^*, 0)$ on the cycle.
    - `result`: [`jaxfric.RESULTS`][] item of the final return-map evaluation and the Newton
      iteration (`successful`, `no_return`, `nonfinite`).
    - `label`: the basin label of the cycle when it comes from [`jaxfric.find_attractors`][]
      (`SLIDING_CYCLE + k` for the k-th stable cycle, -2 for an unstable one); else `None`.
    - `orbit`: `(n, 2)` states $(\xi, \xi')$ over one period (for plots and the basin
      boundary) when it comes from [`jaxfric.find_attractors`][]; else `None`.

    The same type describes the cycles of [`jaxfric.find_limit_cycles`][] (array fields) and
    the cycles of [`jaxfric.Attractors`][] (Python scalars, computed on the basin labeller's
    own numerical map); `jaxfric.SlidingCycle` is a deprecated alias of this class.
    """

    section_amplitude: Array
    velocity_amplitude: Array
    velocity_max: Array
    velocity_min: Array
    period: Array
    multiplier: Array
    stable: Array
    touches_stick: Array
    residual: Array
    section_state: Array
    result: EnumerationItem
    label: int | None = None
    orbit: Array | None = None


# ----------------------------------------------------------------------------- stick-slip
class StickSlipCycle(ResultModule):
    r"""The stick-slip cycle through the common stick-exit state
    $y_e = (\mu(0) - 2 D V_0, V_0)$.

    Fields have the lane shape of the oscillator's parameters (scalars for a scalar oscillator).

    **Fields:**

    - `exists`: the orbit from $y_e$ sticks again (so it is periodic, through $y_e$).
    - `period`: `slip_time + stick_time` (NaN if it does not exist).
    - `slip_time`, `stick_time`: time slipping (from $y_e$ to the stick onset) and sticking
      (analytic: $(\xi_e - \xi_c) / V_0$).
    - `stick_position`: $\xi_c$ at the stick onset.
    - `exit_state`: $y_e$, shape `(..., 2)`.
    - `xi_min`, `xi_max`, `velocity_min`, `velocity_max`: extremes over the cycle (events located
      to round-off).
    - `amplitude`: $\max |\xi'|$ over the cycle (velocity amplitude, comparable to
      `LimitCycle.velocity_amplitude`); `position_amplitude`: $(\xi_{max} - \xi_{min}) / 2$.
    - `n_reversals`: number of slip reversals ($w = 0$ without sticking) on the way.
    - `result`: a [`jaxfric.RESULTS`][] item: `successful` (sticks again), `decayed`,
      `no_return` (horizon `max_time` reached), `nonfinite`.
    - `section_amplitude`: $\xi - \xi_S$ at the exit orbit's first crossing of $\Sigma$ (from
      [`jaxfric.find_attractors`][]; `None` otherwise).
    - `fate`: (basins) the label of every trajectory that sticks: `STICK_SLIP` if the cycle
      exists, else the attractor the exit orbit goes to; `None` outside the basins.
    - `orbit`: (basins) `(n, 2)` states of the exit orbit for plots, including the stick
      segment; `None` outside the basins.

    `jaxfric.StickSlipOrbit` is a deprecated alias of this class (`return_xi` is
    `stick_position`).
    """

    exists: Array
    period: Array
    slip_time: Array
    stick_time: Array
    stick_position: Array
    exit_state: Array
    xi_min: Array
    xi_max: Array
    velocity_min: Array
    velocity_max: Array
    amplitude: Array
    position_amplitude: Array
    n_reversals: Array
    result: EnumerationItem
    fate: int | None = None
    orbit: Array | None = None
    section_amplitude: Array | None = None

    @property
    def return_xi(self) -> Array:
        """Deprecated name of `stick_position` (of the old `StickSlipOrbit`)."""
        warn_deprecated("StickSlipCycle.return_xi is deprecated; use StickSlipCycle.stick_position")
        return self.stick_position


class CycleBranch(ResultModule):
    r"""A branch of sliding limit cycles continued in one parameter (pseudo-arclength in
    $(p, A)$).

    **Fields** (1-D arrays along the branch, in continuation order):

    - `parameter_name`: the continued parameter (`"D"`, `"V0"` or a law field).
    - `parameter`: its values $p$.
    - `section_amplitude`, `velocity_amplitude`, `velocity_max`, `period`, `multiplier`,
      `stable`, `touches_stick`: as in [`jaxfric.LimitCycle`][].
    - `hopf`: parameter value where the branch ends at $A \to 0$ (the Hopf point; NaN if the
      branch did not reach it).
    - `folds`: parameter values of folds (sign changes of $dp/ds$, each located where
      $dp/dA = 0$ to the corrector tolerance), a tuple.
    - `fold_amplitudes`: the section amplitudes at the folds, a tuple like `folds`.
    - `grazing`: parameter value where the cycle's maximum velocity reaches $V_0$ ($w = 0$:
      the cycle touches the stick line, the paper's cond. 3 / B2); NaN if not reached.
    - `grazing_amplitude`: the section amplitude there.
    - `stop_reason`: why continuation stopped (`"hopf"`, `"grazing"`, `"range"`,
      `"max_points"`, `"failed"`).
    """

    parameter_name: str = eqx.field(static=True)
    parameter: Array
    section_amplitude: Array
    velocity_amplitude: Array
    velocity_max: Array
    period: Array
    multiplier: Array
    stable: Array
    touches_stick: Array
    hopf: Array
    folds: tuple
    grazing: Array
    grazing_amplitude: Array
    stop_reason: str = eqx.field(static=True)
    fold_amplitudes: tuple = ()


class StickSlipBranch(ResultModule):
    r"""The stick-slip cycle over a grid of one parameter.

    **Fields:** `parameter_name` (static), `parameter` `(n,)`, and the fields of
    [`jaxfric.StickSlipCycle`][] as `(n,)` arrays in `cycles`.
    """

    parameter_name: str = eqx.field(static=True)
    parameter: Array
    cycles: StickSlipCycle


# ----------------------------------------------------------------------------- diagram data
class NumericalBifurcationDiagram(ResultModule):
    r"""Data of a numerical bifurcation diagram in one parameter.

    **Fields:**

    - `parameter_name`: the parameter (static).
    - `branches`: tuple of [`jaxfric.CycleBranch`][] (sliding cycles).
    - `stick_slip`: a [`jaxfric.StickSlipBranch`][] over `parameter_grid`.
    - `parameter_grid`: the grid of the stick-slip branch and the averaged prediction.
    - `averaged`: the first-order averaging prediction (on a finer grid of the range), a
      [`jaxfric.AveragedBifurcationDiagram`][] of `jaxfric.averaged_bifurcation_diagram` (`None` if unavailable).
    - `linear_border`: the parameter value where the extended damping $K_1$ vanishes in the
      range (NaN if none).
    - `extended_damping`: $K_1 = 2D + \mu'(V_0)$ on `parameter_grid` (steady state stable where
      positive).
    - `V0`: the belt speed (the grazing level of the velocity amplitude), `(n,)`.
    """

    parameter_name: str = eqx.field(static=True)
    branches: tuple
    stick_slip: StickSlipBranch
    parameter_grid: Array
    averaged: eqx.Module | None
    linear_border: Array
    extended_damping: Array
    V0: Array

    def to_dict(self) -> dict:
        """Plain-Python (JSON-ready) version of the data."""

        def lst(x):
            return [None if not np.isfinite(v) else float(v) for v in np.asarray(x, float)]

        out = {
            "parameter_name": self.parameter_name,
            "linear_border": None
            if not np.isfinite(float(self.linear_border))
            else float(self.linear_border),
            "parameter_grid": lst(self.parameter_grid),
            "extended_damping": lst(self.extended_damping),
            "V0": lst(self.V0),
            "branches": [],
            "stick_slip": {},
            "averaged": None,
        }
        for b in self.branches:
            out["branches"].append(
                {
                    "parameter": lst(b.parameter),
                    "section_amplitude": lst(b.section_amplitude),
                    "velocity_amplitude": lst(b.velocity_amplitude),
                    "period": lst(b.period),
                    "multiplier": lst(b.multiplier),
                    "stable": [bool(s) for s in np.asarray(b.stable)],
                    "touches_stick": [bool(s) for s in np.asarray(b.touches_stick)],
                    "hopf": lst([b.hopf])[0],
                    "folds": [float(f) for f in b.folds],
                    "fold_amplitudes": [float(a) for a in b.fold_amplitudes],
                    "grazing": lst([b.grazing])[0],
                    "stop_reason": b.stop_reason,
                }
            )
        ss = self.stick_slip.cycles
        out["stick_slip"] = {
            "parameter": lst(self.stick_slip.parameter),
            "exists": [bool(e) for e in np.asarray(ss.exists)],
            "period": lst(ss.period),
            "amplitude": lst(ss.amplitude),
            "position_amplitude": lst(ss.position_amplitude),
            "stick_time": lst(ss.stick_time),
            "slip_time": lst(ss.slip_time),
        }
        if self.averaged is not None:
            av = self.averaged
            out["averaged"] = {
                "parameter": lst(av.values),
                "amplitude": [lst(r) for r in np.asarray(av.amplitudes)],
                "stable": [[bool(s) for s in r] for r in np.asarray(av.stable, bool)],
                "valid": [[bool(s) for s in r] for r in np.asarray(av.valid, bool)],
            }
        return out
