"""Sliding limit cycles: shooting (Newton on the return map) and the bracketed search."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import ArrayLike

from .._checks import check_positive, check_range
from .._deprecated import renamed_kwargs
from .._enum import report_failures, RESULTS
from .._oscillator import (
    batch_shape,
    BeltOscillator,
    lane_axes,
    lane_broadcast,
    lanes_of,
    require_single,
)
from ._results import LimitCycle, ReturnMap
from ._return_map import _return_map_impl, return_map
from ._search import polish_newton, sign_changes
from ._section import (
    default_dt as _default_dt,
    max_steps_for as _max_steps,
    osc_dtype as _dtype,
    plain,
    traced as _traced,
)


@eqx.filter_jit  # one compiled kernel (eagerly, each operation compiles per new shape)
def _cycle_from_map(osc, rm: ReturnMap) -> LimitCycle:
    xs = osc.steady_state()
    A = rm.amplitude
    return LimitCycle(
        section_amplitude=A,
        velocity_amplitude=rm.velocity_amplitude,
        velocity_max=rm.velocity_max,
        velocity_min=rm.velocity_min,
        period=rm.period,
        multiplier=rm.derivative,
        stable=jnp.abs(rm.derivative) < 1,
        touches_stick=rm.touches_stick,
        residual=jnp.abs(rm.image - A),
        section_state=jnp.stack([xs + A, jnp.zeros_like(A)], axis=-1),
        result=rm.result,
    )


@eqx.filter_jit
def _newton_cycles(osc, A0, dt, max_steps, solver, rtol, atol, max_newton):
    """Newton (optimistix) on $P(A) - A$ for a vector of independent cycles: the Jacobian is
    diagonal (tagged), so each iteration costs one forward-mode return-map evaluation."""

    def fn(a, args):
        return _return_map_impl(osc, a, dt, max_steps, solver)[0] - a

    sol = optx.root_find(
        fn,
        optx.Newton(rtol=rtol, atol=atol),
        A0,
        max_steps=max_newton,
        throw=False,
        tags=frozenset({lx.diagonal_tag}),
    )
    return sol.value, sol.result == optx.RESULTS.successful


def _bracketed_newton(osc, a, b, fa, dt, max_time, solver, rtol, atol, max_iter=40):
    """Safeguarded Newton on $P(A) - A$ inside brackets `[a, b]` (the shared search's
    `polish_newton`), on the derivative return map only (one compiled function)."""

    def evaluate(x):
        rm = return_map(
            osc, jnp.asarray(x), dt=dt, max_time=max_time, solver=solver, derivative=True
        )
        return np.asarray(rm.image) - x, np.asarray(rm.derivative) - 1.0

    x = polish_newton(evaluate, a, b, fa, rtol=rtol, atol=atol, max_iter=max_iter)
    rm = return_map(osc, jnp.asarray(x), dt=dt, max_time=max_time, solver=solver, derivative=True)
    return _cycle_from_map(osc, rm)


def _limit_cycles(osc, A0, *, dt, max_time, solver, rtol, atol, max_newton) -> LimitCycle:
    """Newton on $P(A) - A$ for the 1-D amplitudes `A0` of one oscillator (all together)."""
    dt = _default_dt(dt, solver)
    ms = _max_steps(max_time, dt)
    A, ok = _newton_cycles(plain(osc), A0, *_traced(osc, dt, ms), solver, rtol, atol, max_newton)
    A = jnp.where(A > 0, A, A0)
    rm = return_map(osc, A, dt=dt, max_time=max_time, solver=solver, derivative=True)
    cyc = _cycle_from_map(osc, rm)
    # Newton's termination is over all lanes together: judge each lane by its residual
    bad = (A <= 0) | (~ok & ~(cyc.residual <= 1e3 * (rtol * A + atol)))
    return eqx.tree_at(
        lambda c: c.result,
        cyc,
        RESULTS.from_code(
            jnp.where(
                bad & (cyc.result == RESULTS.successful),
                RESULTS.code(RESULTS.no_return),
                RESULTS.code(cyc.result),
            )
        ),
    )


def limit_cycle(
    osc: BeltOscillator,
    amplitude: ArrayLike,
    *,
    dt: float | None = None,
    max_time: float = 8 * math.pi,
    solver: str = "dopri8",
    rtol: float = 1e-13,
    atol: float = 1e-14,
    max_newton: int = 40,
    throw: bool | None = None,
) -> LimitCycle:
    r"""Refine a sliding limit cycle from a guess of its section amplitude, by Newton's method
    on $P(A) - A = 0$ (`optimistix.Newton`; the Jacobian by forward-mode autodiff).

    **Arguments:**

    - `osc`: the oscillator; batched parameter fields give one cycle per parameter set
      (elementwise, the values of `jax.vmap` over them), broadcast with `amplitude`.
    - `amplitude`: a guess of the section amplitude, any shape: one cycle per entry.
    - `dt`, `max_time`, `solver`: the return-map options of [`jaxfric.return_map`][].
    - `rtol`, `atol`, `max_newton`: Newton tolerances on the amplitude step and iterations.
    - `throw`: as in [`jaxfric.simulate`][]: `True` raises a `RuntimeError` (with the outcome's
      message) if some cycle failed, `False` never; default `None`: a `RuntimeWarning` then.

    **Returns:** a [`jaxfric.LimitCycle`][] (fields with the broadcast shape of `amplitude` and
    the oscillator's batch). Check `result == jf.RESULTS.successful` and `residual`; a failed
    Newton iteration gives `result = no_return`.
    """
    A0 = jnp.asarray(amplitude, _dtype(osc))
    kw = dict(dt=dt, max_time=max_time, solver=solver, rtol=rtol, atol=atol, max_newton=max_newton)
    if batch_shape(osc):
        # one parameter set per cycle: the values of jax.vmap over the parameter sets (each
        # Newton iteration stops on its own lane's criterion)
        shape = lane_broadcast(osc, A0.shape, "limit_cycle", "amplitude")
        lanes = lanes_of(osc, shape)

        def one(o, a):
            return jax.tree.map(lambda x: x[0], _limit_cycles(o, a[None], **kw))

        cyc = jax.vmap(one, in_axes=(lane_axes(lanes), 0))(
            lanes, jnp.broadcast_to(A0, shape).ravel()
        )
    else:
        shape = A0.shape
        cyc = _limit_cycles(osc, A0.ravel(), **kw)
    cyc = jax.tree.map(lambda x: x.reshape(shape + x.shape[1:]), cyc)
    return report_failures(
        "limit_cycle", cyc.result, throw, cyc, what="cycle(s)", field="LimitCycle.result"
    )


@renamed_kwargs(amplitudes="amplitude_range")
def find_limit_cycles(
    osc: BeltOscillator,
    amplitude_range: tuple[float, float] = (0.01, 0.5),
    *,
    n: int = 64,
    dt: float | None = None,
    max_time: float = 8 * math.pi,
    solver: str = "dopri8",
    include_touching: bool = True,
    rtol: float = 1e-13,
    atol: float = 1e-14,
) -> tuple[LimitCycle, ...]:
    r"""All sliding limit cycles with section amplitude in a range.

    Evaluates $F(A) = P(A) - A$ on a vectorised grid of `n` amplitudes in `amplitude_range =
    (lo, hi)`, brackets its sign changes (between grid points where the map is defined), and solves
    all brackets at once by a safeguarded Newton iteration (Newton steps with the autodiff
    derivative $P'(A) - 1$, bisection when a step leaves its bracket), to `rtol`/`atol`.

    **Arguments:**

    - `osc`: the oscillator (scalar parameters).
    - `amplitude_range`: `(lo, hi)`, `0 < lo < hi`, section amplitudes $A = \xi - \xi_S$
      (`amplitudes=` is its deprecated name).
    - `n`: number of grid points (>= 2). Cycles closer together than the grid spacing may be
      missed (two roots in one cell).
    - `include_touching`: keep cycles that reach $w = 0$ (flagged `touches_stick`); with
      `False` they are dropped.
    - `dt`, `max_time`, `solver`, `rtol`, `atol`: as in [`jaxfric.limit_cycle`][].

    **Returns:** a tuple of [`jaxfric.LimitCycle`][] (scalar fields), sorted by amplitude.

    !!! example

        ```python
        osc = jf.BeltOscillator.paper_example(D=0.04)
        (cyc,) = jf.find_limit_cycles(osc, amplitude_range=(0.01, 0.5))
        cyc.multiplier > 1   # unstable: the subcritical Hopf bifurcation
        ```
    """
    require_single(
        osc,
        "find_limit_cycles",
        hint="loop over the parameter sets (or use jaxfric.limit_cycle, which is elementwise)",
    )
    lo, hi = amplitude_range
    check_positive(lo, "amplitude_range[0]")
    check_range(hi, "amplitude_range[1]", lo=float(lo))
    if float(hi) <= float(lo):
        raise ValueError(f"amplitude_range must be (lo, hi) with lo < hi, got {amplitude_range}")
    if int(n) < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    dt = _default_dt(dt, solver)
    grid = np.linspace(float(lo), float(hi), int(n))
    rm = return_map(
        osc,
        jnp.asarray(grid, _dtype(osc)),
        dt=dt,
        max_time=max_time,
        solver=solver,
        derivative=True,
    )
    F = np.asarray(rm.image) - grid
    okg = np.asarray(rm.result == RESULTS.successful)
    idx = sign_changes(grid, F, okg)
    if not idx:
        return ()
    # pad the brackets to the grid size, so the compiled return map is reused
    k = len(idx)
    idx_p = np.array(idx + [idx[0]] * (len(grid) - k))
    a, b = grid[idx_p], grid[idx_p + 1]
    fa = F[idx_p]
    cyc = _bracketed_newton(osc, a, b, fa, dt, max_time, solver, rtol, atol)
    out = []
    for i in range(k):
        # (indexed on the host: an eager slice compiles per leaf shape)
        c = jax.tree.map(lambda x: jax.device_put(np.asarray(x)[i]), cyc)
        A = float(c.section_amplitude)
        if not bool(c.result == RESULTS.successful) or not (a[i] - 1e-9 <= A <= b[i] + 1e-9):
            continue
        if not include_touching and bool(c.touches_stick):
            continue
        out.append(c)
    out.sort(key=lambda c: float(c.section_amplitude))
    return tuple(out)
