"""Numerical bifurcation diagram data of one parameter."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._averaging import averaged_bifurcation_diagram
from .._deprecated import renamed_kwargs
from .._oscillator import BeltOscillator, require_single
from ._continuation import _join, continue_cycles
from ._cycles import find_limit_cycles
from ._results import NumericalBifurcationDiagram
from ._section import default_dt as _default_dt, plain
from ._stick_slip import _osc_at, stick_slip_branch


@eqx.filter_jit
def _extended_damping(osc):
    # one compiled kernel (evaluated eagerly, every operation would compile on its own)
    return osc.linear_stability().extended_damping


def _averaged(osc, name, grid):
    """The first-order averaging prediction on `grid`, or None where averaging does not
    apply to the oscillator (its `ValueError`)."""
    try:
        return averaged_bifurcation_diagram(osc, name, jnp.asarray(grid))
    except ValueError:
        return None


def _sliding_branches(osc, name, lo, hi, amplitude_range, n_starts, dt_, solver, ds, max_points):
    """The sliding-cycle branches: cycles searched at `n_starts` values, each new one
    continued both ways inside `(lo, hi)`."""
    branches = []
    starts = np.linspace(lo, hi, int(n_starts) + 2)[1:-1] if n_starts > 0 else []
    for p in starts:
        o = _osc_at(osc, name, float(p))
        for cyc in find_limit_cycles(o, amplitude_range, dt=dt_, solver=solver):
            A = float(cyc.section_amplitude)
            known = False
            for b in branches:
                P, AA = np.asarray(b.parameter), np.asarray(b.section_amplitude)
                if P.size >= 2 and np.min(P) <= p <= np.max(P):
                    if np.min(np.hypot((P - p) / (hi - lo), AA - A)) < 0.05:
                        known = True
            if known:
                continue
            two = []
            for direction in (1, -1):
                try:
                    two.append(
                        continue_cycles(
                            o,
                            name,
                            amplitude=A,
                            parameter_range=(lo, hi),
                            direction=direction,
                            ds=ds,
                            max_points=max_points,
                            dt=dt_,
                            solver=solver,
                        )
                    )
                except ValueError:
                    pass
            if len(two) == 2:
                branches.append(_join(two[1], two[0]))
            branches.extend(two if len(two) == 1 else [])
    return branches


@renamed_kwargs(amplitudes="amplitude_range")
def numerical_bifurcation_diagram(
    osc: BeltOscillator,
    name: str,
    parameter_range: tuple[float, float],
    *,
    n: int = 41,
    amplitude_range: tuple[float, float] | None = None,
    n_starts: int = 3,
    dt: float | None = None,
    solver: str = "dopri8",
    ds: float = 0.01,
    max_points: int = 200,
    stick_slip_max_time: float = 400.0,
) -> NumericalBifurcationDiagram:
    r"""Numerical bifurcation diagram of the sliding cycles and the stick-slip cycle over
    parameter `name` in `parameter_range`.

    Sliding cycles are searched ([`jaxfric.find_limit_cycles`][]) at `n_starts` parameter
    values spread over the range; each new cycle is continued both ways
    ([`jaxfric.continue_cycles`][]) inside the range. The stick-slip branch
    ([`jaxfric.stick_slip_branch`][]) and, when `jaxfric.averaging` is available, the averaged
    amplitudes are evaluated on an `n`-point grid. These two parts run on threads of their own
    while the sliding branches are continued (the same values as one after the other).

    **Arguments:**

    - `osc`: the oscillator (other parameters fixed).
    - `name`: the parameter; `parameter_range`: `(lo, hi)`.
    - `n`: grid size of the stick-slip/averaged data.
    - `amplitude_range`: section-amplitude search range (default `(0.005, V0)`;
      `amplitudes=` is its deprecated name).
    - `n_starts`: parameter values at which cycles are searched.
    - `dt`, `solver`, `ds`, `max_points`: numerical options; `stick_slip_max_time`: horizon.

    **Returns:** a [`jaxfric.NumericalBifurcationDiagram`][].
    """
    require_single(
        osc,
        "numerical_bifurcation_diagram",
        hint="vary one parameter with name= and parameter_range=, and loop over the others",
    )
    lo, hi = (float(parameter_range[0]), float(parameter_range[1]))
    if not hi > lo:
        raise ValueError(f"parameter_range must be (lo, hi) with lo < hi, got {parameter_range}")
    dt_ = _default_dt(dt, solver)
    grid = np.linspace(lo, hi, int(n))
    if amplitude_range is None:
        amplitude_range = (0.005, float(np.asarray(osc.V0)))
    # The stick-slip branch and the averaged prediction do not depend on the sliding
    # branches: they run on threads of their own while this thread continues the branches
    # (XLA compiles and runs without the GIL, so their kernels compile meanwhile).
    with ThreadPoolExecutor(2, thread_name_prefix="jaxfric-diagram") as pool:
        f_ssb = pool.submit(
            stick_slip_branch,
            osc,
            name,
            jnp.asarray(grid),
            dt=dt_,
            solver=solver,
            max_time=stick_slip_max_time,
        )
        f_av = pool.submit(_averaged, osc, name, np.linspace(lo, hi, max(4 * int(n), 201)))
        try:
            branches = _sliding_branches(
                osc, name, lo, hi, amplitude_range, n_starts, dt_, solver, ds, max_points
            )
        finally:
            # after an error here, the other parts are not waited for longer than they run
            f_ssb.cancel()
            f_av.cancel()
        ssb = f_ssb.result()
        averaged = f_av.result()
    K1 = np.array([float(_extended_damping(plain(_osc_at(osc, name, float(p))))) for p in grid])
    border = np.nan
    for i in range(len(grid) - 1):
        if K1[i] == 0 or np.sign(K1[i]) != np.sign(K1[i + 1]):
            border = grid[i] - K1[i] * (grid[i + 1] - grid[i]) / (K1[i + 1] - K1[i])
            break
    V0 = np.array([float(np.asarray(_osc_at(osc, name, float(p)).V0)) for p in grid])
    return NumericalBifurcationDiagram(
        parameter_name=name,
        branches=tuple(branches),
        stick_slip=ssb,
        parameter_grid=jnp.asarray(grid),
        averaged=averaged,
        linear_border=jnp.asarray(border),
        extended_damping=jnp.asarray(K1),
        V0=jnp.asarray(V0),
    )
