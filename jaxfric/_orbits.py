r"""Periodic orbits of the belt oscillator: return map, shooting, Floquet multipliers,
the stick-slip cycle, continuation and bifurcation data.

**Sliding cycles.** A *sliding* limit cycle stays in forward slip ($w = V_0 - \xi' > 0$), so it
is a periodic orbit of the smooth forward-sliding flow (THEORY.md section 4)

$$\xi'' + 2 D \xi' + \xi = \mu(V_0 - \xi').$$

It is found on the Poincare section $\Sigma = \{\xi' = 0,\ \xi > \xi_S\}$ through the steady
state $\xi_S = \mu(V_0)$ (eq. 5). With the *section amplitude* $A = \xi - \xi_S > 0$, the return
map $P(A)$ follows the orbit from $(\xi_S + A, 0)$ once around the steady state to its next
crossing of $\Sigma$ (the second zero of $\xi'$). Fixed points $P(A) = A$ are the cycles; for a
planar autonomous flow the nontrivial Floquet multiplier of the cycle equals $P'(A)$, so the
cycle is stable iff $|P'(A)| < 1$ (the map is monotone, $P' > 0$).

**Numerics.** The flow is integrated in the shifted coordinate $z = \xi - \xi_S$ (so round-off
scales with the amplitude, which matters near the Hopf point) by a fixed-step explicit
Runge-Kutta method in structure-of-arrays form (default: the order-8 Dormand-Prince tableau,
taken from `diffrax.Dopri8`). Every event (the return to $\Sigma$, the velocity extrema, the
stick line $w = 0$) is located inside the step where it happens by Newton's method on the
*length of that RK step*: the located point is exactly a point of the discrete flow, and its
gradient comes from the implicit function theorem (the converged length is wrapped in
`stop_gradient` and corrected by one Newton step whose derivative is also stopped). Everything
is differentiable in forward mode (`jax.jvp`, `jax.jacfwd`: the loops are `lax.while_loop`s);
the Floquet multiplier is a `jax.jvp` of the return map.

This module keeps its own small RK kernel (rather than the integrator's `rk_step`) because it
works in the shifted coordinate $z$, which keeps the relative accuracy of $P(A) - A$ for small
$A$; it uses the same tableau family.

**The stick-slip cycle.** Every stick phase ends at the same state
$y_e = (\mu(0) - 2 D V_0,\ V_0)$ (THEORY.md section 7). The orbit from $y_e$ slips forward; when
$w$ returns to $0$ the stick test $|\xi + 2 D V_0| \le \mu(0)$ decides stick or reversal. Once it
sticks, the analytic stick phase ($\xi' = V_0$) brings it back to $y_e$ exactly: the stick-slip
cycle exists. If instead its section amplitude decreases from one crossing of $\Sigma$ to the
next without sticking, the orbit is nested inside its previous loop forever (planar flow, monotone
return map) and never sticks again: the cycle does not exist (the exit orbit decays to a sliding
attractor).
"""

from __future__ import annotations

import functools
import math

import diffrax
import equinox as eqx
import jax
import jax.lax as lax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from ._checks import check_positive, check_range, is_concrete
from ._oscillator import BeltOscillator


# ----------------------------------------------------------------------------- result codes
class ORBIT_RESULTS:
    """Integer result codes of the orbit computations (per lane, inside jit).

    - `success = 0`: the event that ends the computation was reached (return to the section;
      for the stick-slip cycle: the motion stuck again).
    - `no_return = 1`: no return within `max_time` (e.g. a node-type steady state, or a
      diverging orbit).
    - `nonfinite = 2`: the state became NaN/inf.
    - `decayed = 3`: (stick-slip cycle) the exit orbit's section amplitude decreased without
      sticking again: it decays to a sliding attractor, the stick-slip cycle does not exist.
    """

    success = 0
    no_return = 1
    nonfinite = 2
    decayed = 3
    names = {0: "success", 1: "no_return", 2: "nonfinite", 3: "decayed"}


# ----------------------------------------------------------------------------- RK kernel
_SOLVERS = {"dopri8": diffrax.Dopri8, "dopri5": diffrax.Dopri5, "tsit5": diffrax.Tsit5}


@functools.cache
def _tableau(solver: str):
    """(a_lower rows, b) as Python floats, stages after the last nonzero weight dropped."""
    if solver not in _SOLVERS:
        raise ValueError(f"solver must be one of {sorted(_SOLVERS)}, got {solver!r}")
    tab = _SOLVERS[solver].tableau
    b = [float(x) for x in np.asarray(tab.b_sol)]
    n_stages = max(i for i, x in enumerate(b) if x != 0.0) + 1
    a = [[float(x) for x in np.asarray(row)] for row in tab.a_lower[: n_stages - 1]]
    return tuple(tuple(r) for r in a), tuple(b[:n_stages])


def _accel(osc, xs, z, v, d):
    r"""$z''$ in slip with friction direction `d` (= sign w), shifted coordinate $z = \xi - \xi_S$."""
    w = osc.V0 - v
    return -2.0 * osc.D * v - z + (d * osc.law(d * w) - xs)


def _step(osc, xs, z, v, d, h, solver):
    """One explicit RK step of length `h` (SoA: all arguments broadcast).

    The stages run in a `lax.fori_loop` (one compiled stage body: much faster compilation than
    unrolling the 13 stages of Dopri8)."""
    a_rows, b = _tableau(solver)
    n = len(b)
    shape = jnp.broadcast_shapes(jnp.shape(z), jnp.shape(v), jnp.shape(h), jnp.shape(d))
    dtype = jnp.result_type(z, v, h)
    Amat = np.zeros((n, n))
    for i, row in enumerate(a_rows):
        Amat[i + 1, : len(row)] = row
    Amat = jnp.asarray(Amat, dtype)
    bvec = jnp.asarray(np.asarray(b), dtype)
    zb = jnp.broadcast_to(z, shape)
    vb = jnp.broadcast_to(v, shape)

    def stage(i, K):
        Kz, Kv = K
        ai = Amat[i]
        zi = zb + h * jnp.tensordot(ai, Kz, 1)
        vi = vb + h * jnp.tensordot(ai, Kv, 1)
        return Kz.at[i].set(vi), Kv.at[i].set(_accel(osc, xs, zi, vi, d))

    K0 = (jnp.zeros((n,) + shape, dtype), jnp.zeros((n,) + shape, dtype))
    Kz, Kv = lax.fori_loop(0, n, stage, K0)
    return zb + h * jnp.tensordot(bvec, Kz, 1), vb + h * jnp.tensordot(bvec, Kv, 1)


def _locate(osc, xs, z, v, d, h, event, solver, mask, n_iter=6):
    r"""Length $s \in [0, h]$ of the RK step from `(z, v)` at which `event(z, v)` vanishes.

    Newton on the step length (derivative by `jax.jvp` of the step w.r.t. its length), started
    from the linear interpolation of the event between the step's ends. The converged $s$ is
    differentiated by the implicit function theorem: it is wrapped in `stop_gradient` and
    corrected by one Newton step whose derivative is also stopped (value unchanged at
    convergence, first derivative $-g_\theta / g_s$). Lanes with `mask == False` are not used.

    **Returns:** `(s, z(s), v(s))`, the located point of the discrete flow.
    """
    sg = lax.stop_gradient

    def g_full(osc_, xs_, z_, v_, s):
        z1, v1 = _step(osc_, xs_, z_, v_, d, s, solver)
        return event(osc_, xs_, z1, v1), (z1, v1)

    osc0, xs0, z0, v0 = sg(osc), sg(xs), sg(z), sg(v)
    g0 = event(osc0, xs0, z0, v0)
    shape = jnp.shape(g0)
    hh = jnp.broadcast_to(h, shape)

    def body(i, carry):
        s, lo_val = carry
        val, dval = jax.jvp(lambda s_: g_full(osc0, xs0, z0, v0, s_)[0], (s,), (jnp.ones_like(s),))
        # first pass: s = h gives g(h); use the secant from g0 for the first guess
        first = i == 0
        den = jnp.where(mask & (g0 != val), g0 - val, 1.0)
        s_sec = hh * g0 / den
        dval = jnp.where(mask & (dval != 0), dval, 1.0)
        s_new = jnp.where(first, s_sec, s - val / dval)
        s_new = jnp.where(mask, jnp.clip(s_new, 0.0, hh), s)
        return s_new, lo_val

    s, _ = lax.fori_loop(0, n_iter, body, (hh, g0))
    s = sg(s)
    (val, (z1, v1)), (dval, (dz, dv)) = jax.jvp(
        lambda s_: g_full(osc, xs, z, v, s_), (s,), (jnp.ones_like(s),)
    )
    dval = sg(jnp.where(mask & (dval != 0), dval, 1.0))
    ds_ = jnp.where(mask, -val / dval, 0.0)
    # first-order update of the point along the step: value unchanged (ds_ = 0 to round-off),
    # derivative = the implicit-function-theorem one
    return s + ds_, z1 + sg(dz) * ds_, v1 + sg(dv) * ds_


def _ev_velocity(osc, xs, z, v):
    return v


def _ev_accel_plus(osc, xs, z, v):
    return _accel(osc, xs, z, v, 1.0)


def _lane_shape(osc, *xs):
    arrays = [jnp.asarray(osc.D), jnp.asarray(osc.V0)] + [jnp.asarray(x) for x in xs]
    arrays += [jnp.asarray(x) for x in jax.tree.leaves(osc.law)]
    return jnp.broadcast_shapes(*[a.shape for a in arrays])


def _dtype(osc, *xs):
    leaves = [osc.D, osc.V0, *jax.tree.leaves(osc.law), *xs]
    return jnp.result_type(*[jnp.asarray(x).dtype for x in leaves])


# ----------------------------------------------------------------------------- return map
class ReturnMap(eqx.Module):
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
    - `result`: [`jaxfric.ORBIT_RESULTS`][] code (0 = returned).
    - `derivative`: $P'(A)$ (forward-mode autodiff) if requested, else `None`.
    """

    amplitude: Array
    image: Array
    period: Array
    velocity_max: Array
    velocity_min: Array
    touches_stick: Array
    result: Array
    derivative: Array | None = None

    @property
    def valid(self) -> Array:
        """Returned to the section without touching $w = 0$."""
        return (self.result == ORBIT_RESULTS.success) & ~self.touches_stick

    @property
    def velocity_amplitude(self) -> Array:
        r"""$\max |\xi'|$ along the orbit."""
        return jnp.maximum(self.velocity_max, -self.velocity_min)


def _return_map_impl(osc, A, dt, max_steps, solver):
    dtype = _dtype(osc, A)
    shape = _lane_shape(osc, A)
    xs = osc.steady_state()
    z = jnp.broadcast_to(jnp.asarray(A, dtype), shape)
    v = jnp.zeros(shape, dtype)
    h = jnp.asarray(dt, dtype)
    one = jnp.ones(shape, dtype)
    ifalse = jnp.zeros(shape, bool)
    V0 = jnp.broadcast_to(osc.V0, shape)

    carry0 = dict(
        k=jnp.asarray(0),
        z=z,
        v=v,
        n=jnp.zeros(shape, jnp.int32),
        phase=jnp.zeros(shape, jnp.int32),
        done=ifalse,
        bad=ifalse,
        touched=ifalse,
        zmax=z,
        vmax=v,
        hmax=ifalse,
        zmin=z,
        vmin=v,
        hmin=ifalse,
        vhi=v,
        vlo=v,
    )

    def cond(c):
        return (c["k"] < max_steps) & jnp.any(~c["done"])

    def body(c):
        z, v = c["z"], c["v"]
        z1, v1 = _step(osc, xs, z, v, one, h, solver)
        a0 = _accel(osc, xs, z, v, one)
        a1 = _accel(osc, xs, z1, v1, one)
        active = ~c["done"]
        bad = active & ~(jnp.isfinite(z1) & jnp.isfinite(v1))
        active = active & ~bad
        up = active & (c["phase"] == 0) & (v1 > 0)
        down = active & (c["phase"] == 1) & (v1 <= 0)
        ev_max = active & (c["phase"] == 1) & (a0 > 0) & (a1 <= 0) & ~down
        ev_min = active & (c["phase"] == 0) & (a0 < 0) & (a1 >= 0)
        adv = active & ~down
        return dict(
            k=c["k"] + 1,
            z=jnp.where(adv, z1, z),
            v=jnp.where(adv, v1, v),
            n=c["n"] + adv.astype(jnp.int32),
            phase=jnp.where(up, 1, c["phase"]),
            done=c["done"] | down | bad,
            bad=c["bad"] | bad,
            touched=c["touched"] | (active & (v1 >= V0)),
            zmax=jnp.where(ev_max, z, c["zmax"]),
            vmax=jnp.where(ev_max, v, c["vmax"]),
            hmax=c["hmax"] | ev_max,
            zmin=jnp.where(ev_min, z, c["zmin"]),
            vmin=jnp.where(ev_min, v, c["vmin"]),
            hmin=c["hmin"] | ev_min,
            vhi=jnp.where(adv, jnp.maximum(c["vhi"], v1), c["vhi"]),
            vlo=jnp.where(adv, jnp.minimum(c["vlo"], v1), c["vlo"]),
        )

    c = lax.while_loop(cond, body, carry0)
    ok = c["done"] & ~c["bad"]
    # one stacked locate: [return to the section (xi' = 0), max of xi', min of xi' (xi'' = 0)]
    kind = jnp.asarray([0, 1, 1]).reshape((3,) + (1,) * len(shape))

    def event(osc_, xs_, zz, vv):
        return jnp.where(kind == 0, vv, _accel(osc_, xs_, zz, vv, 1.0))

    S, Z, V = _locate(
        osc,
        xs,
        jnp.stack([c["z"], c["zmax"], c["zmin"]]),
        jnp.stack([c["v"], c["vmax"], c["vmin"]]),
        1.0,
        h,
        event,
        solver,
        jnp.stack([ok, c["hmax"], c["hmin"]]),
    )
    s, zc, vmx, vmn = S[0], Z[0], V[1], V[2]
    period = c["n"].astype(dtype) * h + s
    vmax = jnp.where(c["hmax"], jnp.maximum(vmx, c["vhi"]), c["vhi"])
    vmin = jnp.where(c["hmin"], jnp.minimum(vmn, c["vlo"]), c["vlo"])
    result = jnp.where(
        c["bad"],
        ORBIT_RESULTS.nonfinite,
        jnp.where(ok, ORBIT_RESULTS.success, ORBIT_RESULTS.no_return),
    ).astype(jnp.int32)
    nan = jnp.asarray(jnp.nan, dtype)
    image = jnp.where(ok, zc, nan)
    period = jnp.where(ok, period, nan)
    touched = c["touched"] | (vmax >= V0)
    return image, period, vmax, vmin, touched, result


def _default_dt(dt, solver):
    _tableau(solver)  # validates the name
    if dt is not None:
        check_positive(dt, "dt")
        return float(dt)
    return {"dopri8": 0.05, "dopri5": 0.01, "tsit5": 0.01}[solver]


def _traced(osc, dt, max_steps):
    """dt and max_steps as arrays: jitted functions are not recompiled when they change."""
    return jnp.asarray(dt, _dtype(osc)), jnp.asarray(max_steps, jnp.int32)


def _max_steps(max_time, dt):
    check_positive(max_time, "max_time")
    return int(math.ceil(float(max_time) / dt))


@eqx.filter_jit
def _return_map_jit(osc, A, dt, max_steps, solver, derivative):
    f = lambda a: _return_map_impl(osc, a, dt, max_steps, solver)  # noqa: E731
    if derivative:
        out, tan = jax.jvp(f, (A,), (jnp.ones_like(A),))
        return out, tan[0]
    return f(A), None


def return_map(
    osc: BeltOscillator,
    amplitudes: ArrayLike,
    *,
    dt: float | None = None,
    max_time: float = 8 * math.pi,
    solver: str = "dopri8",
    derivative: bool = False,
) -> ReturnMap:
    r"""The return map $P(A)$ of the forward-sliding flow on the section
    $\Sigma = \{\xi' = 0,\ \xi > \xi_S\}$, vectorised over amplitudes (and parameters).

    Starts at $(\xi_S + A, 0)$, integrates $\xi'' + 2D\xi' + \xi = \mu(V_0 - \xi')$ until the next
    crossing of $\Sigma$ (the second zero of $\xi'$, crossed from above), located to round-off.

    **Arguments:**

    - `osc`: the oscillator; its parameters may be arrays that broadcast with `amplitudes`
      (one lane per parameter set).
    - `amplitudes`: section amplitudes $A = \xi - \xi_S > 0$, any shape.
    - `dt`: fixed RK step (default 0.05 for `"dopri8"`, 0.01 for the order-5 methods).
    - `max_time`: give up (result `no_return`) after this time.
    - `solver`: `"dopri8"` (default), `"dopri5"` or `"tsit5"` (tableaus of diffrax).
    - `derivative`: also compute $P'(A)$ by forward-mode autodiff.

    **Returns:** a [`jaxfric.ReturnMap`][]. Differentiable in forward mode w.r.t. the amplitudes
    and the oscillator's parameters.
    """
    A = jnp.asarray(amplitudes)
    if not jnp.issubdtype(A.dtype, jnp.floating):
        A = A.astype(_dtype(osc))
    if is_concrete(A) and A.size and not np.all(np.asarray(A) > 0):
        raise ValueError("amplitudes must be > 0 (section amplitude A = xi - xi_S)")
    dt = _default_dt(dt, solver)
    _tableau(solver)
    ms = _max_steps(max_time, dt)
    (image, period, vmax, vmin, touched, result), der = _return_map_jit(
        osc, A, *_traced(osc, dt, ms), solver, derivative
    )
    return ReturnMap(
        amplitude=jnp.broadcast_to(A, image.shape),
        image=image,
        period=period,
        velocity_max=vmax,
        velocity_min=vmin,
        touches_stick=touched,
        result=result,
        derivative=der,
    )


# ----------------------------------------------------------------------------- sliding cycles
class LimitCycle(eqx.Module):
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
    - `result`: `ORBIT_RESULTS` code of the final return-map evaluation (0 = ok).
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
    result: Array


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
    """Vectorised safeguarded Newton on $P(A) - A$ inside brackets `[a, b]` (numpy arrays):
    a Newton step leaving the bracket is replaced by bisection, and the bracket shrinks with the
    sign of the residual. Uses only the derivative return map (one compiled function)."""
    x = 0.5 * (a + b)
    sa = np.sign(fa)
    for _ in range(max_iter):
        rm = return_map(
            osc, jnp.asarray(x), dt=dt, max_time=max_time, solver=solver, derivative=True
        )
        F = np.asarray(rm.image) - x
        dF = np.asarray(rm.derivative) - 1.0
        F = np.where(np.isfinite(F), F, np.nan)
        left = np.sign(F) == sa
        a = np.where(left, x, a)
        b = np.where(left, b, x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - F / dF
        inside = np.isfinite(xn) & (xn > np.minimum(a, b)) & (xn < np.maximum(a, b))
        xn = np.where(inside, xn, 0.5 * (a + b))
        xn = np.where(F == 0, x, xn)
        step = np.abs(xn - x)
        x = xn
        if np.all(step <= rtol * np.abs(x) + atol):
            break
    rm = return_map(osc, jnp.asarray(x), dt=dt, max_time=max_time, solver=solver, derivative=True)
    return _cycle_from_map(osc, rm)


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
) -> LimitCycle:
    r"""Refine a sliding limit cycle from a guess of its section amplitude, by Newton's method
    on $P(A) - A = 0$ (`optimistix.Newton`; the Jacobian by forward-mode autodiff).

    **Arguments:** `osc`; `amplitude` (a guess, scalar or 1-D array: one cycle per entry); the
    return-map options of [`jaxfric.return_map`][]; Newton tolerances `rtol`, `atol` on the
    amplitude step and `max_newton` iterations.

    **Returns:** a [`jaxfric.LimitCycle`][] (fields with the shape of `amplitude`). Check
    `result == 0` and `residual`; a failed Newton iteration gives `result = no_return`.
    """
    A0 = jnp.atleast_1d(jnp.asarray(amplitude, _dtype(osc)))
    dt = _default_dt(dt, solver)
    ms = _max_steps(max_time, dt)
    A, ok = _newton_cycles(osc, A0.ravel(), *_traced(osc, dt, ms), solver, rtol, atol, max_newton)
    A = jnp.where(A > 0, A, A0.ravel())
    rm = return_map(osc, A, dt=dt, max_time=max_time, solver=solver, derivative=True)
    cyc = _cycle_from_map(osc, rm)
    # Newton's termination is over all lanes together: judge each lane by its residual
    bad = (A <= 0) | (~ok & ~(cyc.residual <= 1e3 * (rtol * A + atol)))
    cyc = eqx.tree_at(
        lambda c: c.result,
        cyc,
        jnp.where(bad & (cyc.result == 0), ORBIT_RESULTS.no_return, cyc.result),
    )
    if jnp.ndim(amplitude) == 0:
        cyc = jax.tree.map(lambda x: x[0], cyc)
    return cyc


def find_limit_cycles(
    osc: BeltOscillator,
    amplitudes: tuple[float, float] = (0.01, 0.5),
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

    Evaluates $F(A) = P(A) - A$ on a vectorised grid of `n` amplitudes in `amplitudes = (lo,
    hi)`, brackets its sign changes (between grid points where the map is defined), and solves
    all brackets at once by a safeguarded Newton iteration (Newton steps with the autodiff
    derivative $P'(A) - 1$, bisection when a step leaves its bracket), to `rtol`/`atol`.

    **Arguments:**

    - `osc`: the oscillator (scalar parameters).
    - `amplitudes`: `(lo, hi)`, `0 < lo < hi`, section amplitudes $A = \xi - \xi_S$.
    - `n`: number of grid points (>= 2). Cycles closer together than the grid spacing may be
      missed (two roots in one cell).
    - `include_touching`: keep cycles that reach $w = 0$ (flagged `touches_stick`); with
      `False` they are dropped.
    - `dt`, `max_time`, `solver`, `rtol`, `atol`: as in [`jaxfric.limit_cycle`][].

    **Returns:** a tuple of [`jaxfric.LimitCycle`][] (scalar fields), sorted by amplitude.

    !!! example

        ```python
        osc = jf.BeltOscillator.paper_example(D=0.04)
        (cyc,) = jf.find_limit_cycles(osc, amplitudes=(0.01, 0.5))
        cyc.multiplier > 1   # unstable: the subcritical Hopf bifurcation
        ```
    """
    lo, hi = amplitudes
    check_positive(lo, "amplitudes[0]")
    check_range(hi, "amplitudes[1]", lo=float(lo))
    if float(hi) <= float(lo):
        raise ValueError(f"amplitudes must be (lo, hi) with lo < hi, got {amplitudes}")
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
    okg = np.asarray(rm.result) == ORBIT_RESULTS.success
    idx = [
        i
        for i in range(len(grid) - 1)
        if okg[i] and okg[i + 1] and (F[i] == 0 or np.sign(F[i]) != np.sign(F[i + 1]))
    ]
    idx = [i for i in idx if not (F[i + 1] == 0 and i + 1 in idx)]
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
        c = jax.tree.map(lambda x: x[i], cyc)
        A = float(c.section_amplitude)
        if int(c.result) != 0 or not (a[i] - 1e-9 <= A <= b[i] + 1e-9):
            continue
        if not include_touching and bool(c.touches_stick):
            continue
        out.append(c)
    out.sort(key=lambda c: float(c.section_amplitude))
    return tuple(out)


# ----------------------------------------------------------------------------- stick-slip
class StickSlipCycle(eqx.Module):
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
    - `result`: [`jaxfric.ORBIT_RESULTS`][] code: `success` (sticks again), `decayed`,
      `no_return` (horizon `max_time` reached), `nonfinite`.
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
    result: Array


def _ev_w(osc, xs, z, v):
    return osc.V0 - v


def _stick_slip_impl(osc, dt, max_steps, solver):
    dtype = _dtype(osc)
    shape = _lane_shape(osc)
    xs = jnp.broadcast_to(osc.steady_state(), shape).astype(dtype)
    ye = osc.stick_exit_state()
    xe = jnp.broadcast_to(ye[0], shape).astype(dtype)
    V0 = jnp.broadcast_to(osc.V0, shape).astype(dtype)
    h = jnp.asarray(dt, dtype)
    inf = jnp.full(shape, jnp.inf, dtype)
    ifalse = jnp.zeros(shape, bool)
    z0 = xe - xs
    c0 = dict(
        k=jnp.asarray(0),
        z=z0,
        v=V0,
        d=jnp.ones(shape, dtype),
        t=jnp.zeros(shape, dtype),
        done=ifalse,
        status=jnp.full(shape, ORBIT_RESULTS.no_return, jnp.int32),
        Aprev=inf,
        ncross=jnp.zeros(shape, jnp.int32),
        nrev=jnp.zeros(shape, jnp.int32),
        zc=jnp.full(shape, jnp.nan, dtype),
        tslip=jnp.full(shape, jnp.nan, dtype),
        zlo=z0,
        zhi=z0,
        vlo=V0,
        vhi=V0,
    )

    def cond(c):
        return (c["k"] < max_steps) & jnp.any(~c["done"])

    def events(c, z1, v1):
        z, v, d = c["z"], c["v"], c["d"]
        active = ~c["done"]
        a0 = _accel(osc, xs, z, v, d)
        a1 = _accel(osc, xs, z1, v1, d)
        ev_w = active & (c["k"] > 0) & (d * (V0 - v1) <= 0)
        ev_sec = active & ~ev_w & (v > 0) & (v1 <= 0)
        ev_up = active & ~ev_w & (v < 0) & (v1 >= 0)
        ev_ext = active & ~ev_w & (jnp.sign(a0) != jnp.sign(a1)) & (a0 != 0)
        return ev_w, ev_sec, ev_up, ev_ext

    def body(c):
        z, v, d = c["z"], c["v"], c["d"]
        z1, v1 = _step(osc, xs, z, v, d, h, solver)
        active = ~c["done"]
        bad = active & ~(jnp.isfinite(z1) & jnp.isfinite(v1))
        ev_w, ev_sec, ev_up, ev_ext = events(c, z1, v1)
        any_ev = jnp.any(ev_w | ev_sec | ev_up | ev_ext)

        def located(_):
            # one stacked locate: [w = 0, section (xi' = 0 from above), xi' = 0 from below,
            # extremum of xi' (xi'' = 0)]
            kind = jnp.asarray([0, 1, 1, 2]).reshape((4,) + (1,) * len(shape))

            def event(osc_, xs_, zz, vv):
                return jnp.where(
                    kind == 0,
                    d * (osc_.V0 - vv),
                    jnp.where(kind == 1, vv, _accel(osc_, xs_, zz, vv, d)),
                )

            S, Z, V = _locate(
                osc,
                xs,
                jnp.stack([z] * 4),
                jnp.stack([v] * 4),
                d,
                h,
                event,
                solver,
                jnp.stack([ev_w, ev_sec, ev_up, ev_ext]),
            )
            return S[0], Z[0], V[0], Z[1], Z[2], V[3]

        def not_located(_):
            return h * jnp.ones(shape, dtype), z1, v1, z1, z1, v1

        sw, zw, vw, zs, zu, ve = lax.cond(any_ev, located, not_located, None)
        # w = 0: stick or reverse
        stick_ok = jnp.abs(zw + xs + 2.0 * osc.D * V0) <= osc.mu_static
        sticks = ev_w & stick_ok & ~bad
        reverse = ev_w & ~stick_ok & ~bad
        # section crossing: decay test
        decays = ev_sec & (c["ncross"] >= 1) & (zs < c["Aprev"]) & ~bad
        adv = active & ~bad
        t_new = c["t"] + jnp.where(ev_w, sw, h)
        z_new = jnp.where(ev_w, zw, z1)
        v_new = jnp.where(ev_w, vw, v1)
        done = c["done"] | bad | sticks | decays
        status = jnp.where(
            bad,
            ORBIT_RESULTS.nonfinite,
            jnp.where(
                sticks,
                ORBIT_RESULTS.success,
                jnp.where(decays, ORBIT_RESULTS.decayed, c["status"]),
            ),
        )
        zhi = jnp.where(adv & ev_sec, jnp.maximum(c["zhi"], zs), c["zhi"])
        zlo = jnp.where(adv & ev_up, jnp.minimum(c["zlo"], zu), c["zlo"])
        vhi = jnp.where(adv & ev_ext, jnp.maximum(c["vhi"], ve), c["vhi"])
        vlo = jnp.where(adv & ev_ext, jnp.minimum(c["vlo"], ve), c["vlo"])
        vhi = jnp.where(adv, jnp.maximum(vhi, v_new), vhi)
        vlo = jnp.where(adv, jnp.minimum(vlo, v_new), vlo)
        zhi = jnp.where(adv, jnp.maximum(zhi, z_new), zhi)
        zlo = jnp.where(adv, jnp.minimum(zlo, z_new), zlo)
        return dict(
            k=c["k"] + 1,
            z=jnp.where(adv, z_new, z),
            v=jnp.where(adv, v_new, v),
            d=jnp.where(reverse, -d, d),
            t=jnp.where(adv, t_new, c["t"]),
            done=done,
            status=status,
            Aprev=jnp.where(adv & ev_sec, zs, jnp.where(reverse, inf, c["Aprev"])),
            ncross=jnp.where(reverse, 0, c["ncross"] + (adv & ev_sec & ~decays).astype(jnp.int32)),
            nrev=c["nrev"] + reverse.astype(jnp.int32),
            zc=jnp.where(sticks, zw, c["zc"]),
            tslip=jnp.where(sticks, t_new, c["tslip"]),
            zlo=zlo,
            zhi=zhi,
            vlo=vlo,
            vhi=vhi,
        )

    c = lax.while_loop(cond, body, c0)
    exists = c["status"] == ORBIT_RESULTS.success
    nan = jnp.full(shape, jnp.nan, dtype)
    xi_c = c["zc"] + xs
    t_stick = jnp.where(exists, (xe - xi_c) / V0, nan)
    t_slip = jnp.where(exists, c["tslip"], nan)
    return dict(
        exists=exists,
        period=t_slip + t_stick,
        slip_time=t_slip,
        stick_time=t_stick,
        stick_position=jnp.where(exists, xi_c, nan),
        exit_state=jnp.stack([xe, V0], axis=-1),
        xi_min=c["zlo"] + xs,
        xi_max=c["zhi"] + xs,
        velocity_min=c["vlo"],
        velocity_max=c["vhi"],
        n_reversals=c["nrev"],
        result=c["status"],
    )


_stick_slip_jit = eqx.filter_jit(_stick_slip_impl)


def stick_slip_cycle(
    osc: BeltOscillator,
    *,
    dt: float | None = None,
    max_time: float = 400.0,
    solver: str = "dopri8",
) -> StickSlipCycle:
    r"""The stick-slip cycle: the orbit from the common stick-exit state until it sticks again.

    From $y_e = (\mu(0) - 2 D V_0, V_0)$ the mass slips forward ($w > 0$). The exact Filippov
    switch is used: each crossing of $w = 0$ is located inside its RK step (Newton on the step
    length); there the stick test $|\xi + 2 D V_0| \le \mu(0)$ decides between stick (the cycle
    closes: the stick phase $\xi' = V_0$ ends at $y_e$ after $(\xi_e - \xi_c)/V_0$) and a slip
    reversal (integration continues in the other direction). If the section amplitude on
    $\Sigma$ decreases between two successive crossings without sticking, the exit orbit decays
    (to steady sliding or a stable sliding cycle) and `exists` is False.

    **Arguments:**

    - `osc`: the oscillator; array parameters give one lane per parameter set (SoA).
    - `dt`, `solver`: RK step and tableau as in [`jaxfric.return_map`][].
    - `max_time`: horizon; if the orbit neither sticks nor decays by then, `exists` is False and
      `result` is `no_return` (e.g. extremely slow growth near a Hopf point).

    **Returns:** a [`jaxfric.StickSlipCycle`][].
    """
    dt = _default_dt(dt, solver)
    ms = _max_steps(max_time, dt)
    _tableau(solver)
    r = _stick_slip_jit(osc, *_traced(osc, dt, ms), solver)
    amp = jnp.maximum(jnp.abs(r["velocity_max"]), jnp.abs(r["velocity_min"]))
    return StickSlipCycle(amplitude=amp, position_amplitude=0.5 * (r["xi_max"] - r["xi_min"]), **r)


# ----------------------------------------------------------------------------- continuation
def _osc_at(osc, name, p):
    return osc.replace(**{name: p})


@functools.partial(jax.jit, static_argnames=("name", "solver"))
def _G_and_jac(osc, name, p, A, dt, max_steps, solver):
    r"""$G(p, A) = (P(A; p) - A) / A$, its gradient $(G_p, G_A)$, and the cycle data."""

    def G(x):
        o = _osc_at(osc, name, x[0])
        image, period, vmax, vmin, touched, result = _return_map_impl(
            o, x[1], dt, max_steps, solver
        )
        return jnp.stack([(image - x[1]) / x[1], vmax - o.V0]), (
            image,
            period,
            vmax,
            vmin,
            touched,
            result,
        )

    x = jnp.stack([p, A])
    (val, aux), jac = (G(x), jax.jacfwd(lambda y: G(y)[0])(x))
    # multiplier P'(A) = 1 + G + A G_A
    mult = 1.0 + val[0] + A * jac[0, 1]
    return val, jac, mult, aux


class CycleBranch(eqx.Module):
    r"""A branch of sliding limit cycles continued in one parameter (pseudo-arclength in
    $(p, A)$).

    **Fields** (1-D arrays along the branch, in continuation order):

    - `parameter_name`: the continued parameter (`"D"`, `"V0"` or a law field).
    - `parameter`: its values $p$.
    - `section_amplitude`, `velocity_amplitude`, `velocity_max`, `period`, `multiplier`,
      `stable`, `touches_stick`: as in [`jaxfric.LimitCycle`][].
    - `hopf`: parameter value where the branch ends at $A \to 0$ (the Hopf point; NaN if the
      branch did not reach it).
    - `folds`: parameter values of folds (sign changes of $dp/ds$), a tuple.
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


def _newton2(fun, x0, tol, max_iter):
    """Newton on a 2-vector function `fun(x) -> (F, J)` (numpy). Returns x, converged, iters."""
    x = np.array(x0, float)
    for it in range(1, max_iter + 1):
        F, J = fun(x)
        if not np.all(np.isfinite(F)) or not np.all(np.isfinite(J)):
            return x, False, it
        try:
            dx = np.linalg.solve(J, -F)
        except np.linalg.LinAlgError:
            return x, False, it
        x = x + dx
        if np.max(np.abs(dx) / np.maximum(np.abs(x), 1.0)) < tol:
            F, _ = fun(x)
            return x, bool(np.all(np.isfinite(F))), it
    return x, False, max_iter


def continue_cycles(
    osc: BeltOscillator,
    name: str,
    *,
    amplitude: float | None = None,
    parameter_range: tuple[float, float] | None = None,
    direction: int = 1,
    ds: float = 0.01,
    ds_min: float = 1e-5,
    ds_max: float = 0.03,
    max_points: int = 200,
    amplitude_min: float = 2e-3,
    stop_at_grazing: bool = True,
    dt: float | None = None,
    max_time: float = 8 * math.pi,
    solver: str = "dopri8",
    tol: float = 1e-11,
) -> CycleBranch:
    r"""Continue a sliding limit cycle in the parameter `name` by pseudo-arclength continuation
    of $G(p, A) = (P(A; p) - A)/A = 0$ with step-size control.

    Dividing by $A$ removes the trivial branch $A = 0$, so the nontrivial branch is regular up
    to the Hopf point, where it reaches $A = 0$. Special points:

    - **Hopf point**: when the branch comes below `amplitude_min`, $p$ is solved from
      $G(p, A_h) = 0$ at a tiny $A_h$ (error $O(A_h^2)$) and continuation stops.
    - **Folds**: sign changes of $dp/ds$ (located by a parabola through three points).
    - **Grazing**: the cycle's maximum velocity reaches $V_0$; located by Newton on
      $(G, \max\xi' - V_0) = 0$. With `stop_at_grazing` the branch ends there (beyond it the
      cycle would cross $w = 0$ and is caught by stick-slip).

    **Arguments:**

    - `osc`: the oscillator at the start parameter value.
    - `name`: `"D"`, `"V0"` or a field of the friction law.
    - `amplitude`: section amplitude of the start cycle (a guess); default: the smallest cycle
      found by [`jaxfric.find_limit_cycles`][] in (0.005, V0).
    - `parameter_range`: `(lo, hi)`: stop when $p$ leaves it (default: no bound).
    - `direction`: +1 or -1, initial direction of $p$.
    - `ds`, `ds_min`, `ds_max`: arclength step (in the scaled variables $(p/|p_0|, A)$) and its
      bounds. A step is halved when the corrector fails and grown by 1.5 after easy steps.
    - `max_points`, `amplitude_min`, `stop_at_grazing`: stopping rules.
    - `dt`, `max_time`, `solver`: return-map options; `tol`: corrector tolerance.

    **Returns:** a [`jaxfric.CycleBranch`][].
    """
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction}")
    check_positive(ds, "ds")
    dt = _default_dt(dt, solver)
    ms = _max_steps(max_time, dt)
    p0 = float(np.asarray(osc.parameter(name)))
    scale = abs(p0) if p0 != 0 else 1.0
    if amplitude is None:
        cycles = find_limit_cycles(
            osc, (0.005, float(osc.V0)), dt=dt, max_time=max_time, solver=solver
        )
        if not cycles:
            raise ValueError(
                f"continue_cycles: no sliding cycle found at {name} = {p0:g} with section "
                f"amplitude in (0.005, V0); pass `amplitude`"
            )
        amplitude = float(cycles[0].section_amplitude)
    dtype = _dtype(osc)
    dt_a, ms_a = _traced(osc, dt, ms)

    def evaluate(x):
        val, jac, mult, aux = _G_and_jac(
            osc,
            name,
            jnp.asarray(x[0] * scale, dtype),
            jnp.asarray(x[1], dtype),
            dt_a,
            ms_a,
            solver,
        )
        val, jac = np.asarray(val), np.asarray(jac) * np.array([[scale, 1.0], [scale, 1.0]])
        return val, jac, float(mult), [np.asarray(a) for a in aux]

    # correct the start point in A at fixed p
    def fix_p(x):
        val, jac, _, _ = evaluate(x)
        return np.array([val[0], x[0] - p0 / scale]), np.array([jac[0], [1.0, 0.0]])

    x, ok, _ = _newton2(fix_p, [p0 / scale, float(amplitude)], tol, 30)
    if not ok or x[1] <= 0:
        raise ValueError(f"continue_cycles: Newton failed for the start cycle at {name} = {p0:g}")

    pts = []

    def record(x, val, mult, aux):
        image, period, vmax, vmin, touched, result = aux
        pts.append(
            dict(
                p=x[0] * scale,
                A=x[1],
                vmax=float(vmax),
                vamp=float(max(vmax, -vmin)),
                period=float(period),
                mult=mult,
                touched=bool(touched),
                g=float(val[1]),
            )
        )

    val, jac, mult, aux = evaluate(x)
    record(x, val, mult, aux)
    t = np.array([jac[0, 1], -jac[0, 0]])
    t = t / np.linalg.norm(t)
    if np.sign(t[0]) != direction and t[0] != 0:
        t = -t
    tangents = [t]
    hopf = np.nan
    grazing = np.nan
    grazing_A = np.nan
    folds = []
    reason = "max_points"
    h = float(ds)
    lo, hi = parameter_range if parameter_range is not None else (-np.inf, np.inf)
    while len(pts) < max_points:
        xp = x + h * t

        def corr(y, xp=xp, t=t):
            val, jac, _, _ = evaluate(y)
            return np.array([val[0], t @ (y - xp)]), np.array([jac[0], t])

        y, ok, its = _newton2(corr, xp, tol, 8)
        if ok and y[1] <= 0:
            ok = False
        if not ok:
            if x[1] < 4 * amplitude_min and t[1] < 0:
                reason = "hopf"
                break
            h *= 0.5
            if h < ds_min:
                reason = "failed"
                break
            continue
        out_of_range = not (lo <= y[0] * scale <= hi)
        if out_of_range:
            # end exactly on the range boundary: solve for A at the boundary value
            pb = (lo if y[0] * scale < lo else hi) / scale

            def fix_b(z, pb=pb):
                val, jac, _, _ = evaluate(z)
                return np.array([val[0], z[0] - pb]), np.array([jac[0], [1.0, 0.0]])

            yb, okb, _ = _newton2(fix_b, [pb, y[1]], tol, 20)
            if okb and yb[1] > 0:
                y = yb
        val, jac, mult, aux = evaluate(y)
        tn = np.array([jac[0, 1], -jac[0, 0]])
        tn = tn / np.linalg.norm(tn)
        if tn @ t < 0:
            tn = -tn
        record(y, val, mult, aux)
        if np.sign(tn[0]) != np.sign(t[0]) and len(pts) >= 3:
            p3 = np.array([q["p"] for q in pts[-3:]])
            a3 = np.array([q["A"] for q in pts[-3:]])
            c = np.polyfit(a3 - a3[1], p3, 2)
            af = -c[1] / (2 * c[0]) if c[0] != 0 else 0.0
            folds.append(float(np.polyval(c, af)))
        # grazing
        if pts[-2]["g"] < 0 <= pts[-1]["g"] or pts[-2]["g"] > 0 >= pts[-1]["g"]:
            f0, f1 = pts[-2]["g"], pts[-1]["g"]
            lam = f0 / (f0 - f1)
            xg0 = (1 - lam) * x + lam * y

            def graze(z):
                val, jac, _, _ = evaluate(z)
                return val, jac

            xg, okg, _ = _newton2(graze, xg0, tol, 20)
            if okg:
                grazing, grazing_A = float(xg[0] * scale), float(xg[1])
            else:
                grazing, grazing_A = float(xg0[0] * scale), float(xg0[1])
            if stop_at_grazing:
                reason = "grazing"
                if okg:  # end the branch exactly at the grazing point
                    pts.pop()
                    val_g, _, mult_g, aux_g = evaluate(xg)
                    record(xg, val_g, mult_g, aux_g)
                x, t = y, tn
                break
        x, t = y, tn
        tangents.append(t)
        if out_of_range:
            reason = "range"
            break
        if x[1] < amplitude_min and t[1] < 0:
            reason = "hopf"
            break
        h = min(h * 1.5, ds_max) if its <= 3 else (h * 0.7 if its >= 6 else h)
        h = max(h, ds_min)
    if reason == "hopf":
        A_h = 1e-5 * max(float(osc.V0), 1.0)

        def fix_A(z):
            val, jac, _, _ = evaluate(z)
            return np.array([val[0], z[1] - A_h]), np.array([jac[0], [0.0, 1.0]])

        zh, okh, _ = _newton2(fix_A, [x[0], A_h], tol, 30)
        if okh:
            hopf = float(zh[0] * scale)
            val, jac, mult, aux = evaluate(zh)
            record(zh, val, mult, aux)
    arr = lambda key, dt_=None: jnp.asarray(np.array([q[key] for q in pts]), dt_)  # noqa: E731
    mult = arr("mult", dtype)
    return CycleBranch(
        parameter_name=name,
        parameter=arr("p", dtype),
        section_amplitude=arr("A", dtype),
        velocity_amplitude=arr("vamp", dtype),
        velocity_max=arr("vmax", dtype),
        period=arr("period", dtype),
        multiplier=mult,
        stable=jnp.abs(mult) < 1,
        touches_stick=arr("touched"),
        hopf=jnp.asarray(hopf, dtype),
        folds=tuple(folds),
        grazing=jnp.asarray(grazing, dtype),
        grazing_amplitude=jnp.asarray(grazing_A, dtype),
        stop_reason=reason,
    )


class StickSlipBranch(eqx.Module):
    r"""The stick-slip cycle over a grid of one parameter.

    **Fields:** `parameter_name` (static), `parameter` `(n,)`, and the fields of
    [`jaxfric.StickSlipCycle`][] as `(n,)` arrays in `cycles`.
    """

    parameter_name: str = eqx.field(static=True)
    parameter: Array
    cycles: StickSlipCycle


def stick_slip_branch(
    osc: BeltOscillator,
    name: str,
    values: ArrayLike,
    *,
    dt: float | None = None,
    max_time: float = 400.0,
    solver: str = "dopri8",
) -> StickSlipBranch:
    r"""The stick-slip cycle ([`jaxfric.stick_slip_cycle`][]) for each value of parameter
    `name`, all values at once (one SoA lane each).

    **Returns:** a [`jaxfric.StickSlipBranch`][].
    """
    values = jnp.asarray(values, _dtype(osc))
    if values.ndim != 1:
        raise ValueError(f"values must be a 1-D array, got shape {values.shape}")
    lanes = _osc_at(osc, name, values)
    ss = stick_slip_cycle(lanes, dt=dt, max_time=max_time, solver=solver)
    return StickSlipBranch(parameter_name=name, parameter=values, cycles=ss)


# ----------------------------------------------------------------------------- diagram data
class NumericalBifurcationDiagram(eqx.Module):
    r"""Data of a numerical bifurcation diagram in one parameter.

    **Fields:**

    - `parameter_name`: the parameter (static).
    - `branches`: tuple of [`jaxfric.CycleBranch`][] (sliding cycles).
    - `stick_slip`: a [`jaxfric.StickSlipBranch`][] over `parameter_grid`.
    - `parameter_grid`: the grid of the stick-slip branch and the averaged prediction.
    - `averaged`: the first-order averaging prediction (on a finer grid of the range), a
      [`jaxfric.BifurcationDiagram`][] of `jaxfric.bifurcation_diagram` (`None` if unavailable).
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


def _averaged(osc, name, grid):
    try:
        from ._averaging import bifurcation_diagram as averaged_diagram
    except ImportError:  # the averaging module is optional here
        return None
    try:
        return averaged_diagram(osc, name, jnp.asarray(grid))
    except ValueError:
        return None


def numerical_bifurcation_diagram(
    osc: BeltOscillator,
    name: str,
    parameter_range: tuple[float, float],
    *,
    n: int = 41,
    amplitudes: tuple[float, float] | None = None,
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
    amplitudes are evaluated on an `n`-point grid.

    **Arguments:**

    - `osc`: the oscillator (other parameters fixed).
    - `name`: the parameter; `parameter_range`: `(lo, hi)`.
    - `n`: grid size of the stick-slip/averaged data.
    - `amplitudes`: section-amplitude search range (default `(0.005, V0)`).
    - `n_starts`: parameter values at which cycles are searched.
    - `dt`, `solver`, `ds`, `max_points`: numerical options; `stick_slip_max_time`: horizon.

    **Returns:** a [`jaxfric.NumericalBifurcationDiagram`][].
    """
    lo, hi = (float(parameter_range[0]), float(parameter_range[1]))
    if not hi > lo:
        raise ValueError(f"parameter_range must be (lo, hi) with lo < hi, got {parameter_range}")
    dt_ = _default_dt(dt, solver)
    grid = np.linspace(lo, hi, int(n))
    if amplitudes is None:
        amplitudes = (0.005, float(np.asarray(osc.V0)))
    branches = []
    starts = np.linspace(lo, hi, int(n_starts) + 2)[1:-1] if n_starts > 0 else []
    for p in starts:
        o = _osc_at(osc, name, float(p))
        for cyc in find_limit_cycles(o, amplitudes, dt=dt_, solver=solver):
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
    ssb = stick_slip_branch(
        osc, name, jnp.asarray(grid), dt=dt_, solver=solver, max_time=stick_slip_max_time
    )
    averaged = _averaged(osc, name, np.linspace(lo, hi, max(4 * int(n), 201)))
    K1 = np.array(
        [float(_osc_at(osc, name, float(p)).linear_stability().extended_damping) for p in grid]
    )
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


def _join(backward: CycleBranch, forward: CycleBranch) -> CycleBranch:
    """One branch from two continuations started at the same point in opposite directions."""

    def cat(a, b):
        return jnp.concatenate([jnp.flip(a)[:-1], b])

    def first(a, b):
        return a if np.isfinite(float(a)) else b

    return CycleBranch(
        parameter_name=forward.parameter_name,
        parameter=cat(backward.parameter, forward.parameter),
        section_amplitude=cat(backward.section_amplitude, forward.section_amplitude),
        velocity_amplitude=cat(backward.velocity_amplitude, forward.velocity_amplitude),
        velocity_max=cat(backward.velocity_max, forward.velocity_max),
        period=cat(backward.period, forward.period),
        multiplier=cat(backward.multiplier, forward.multiplier),
        stable=cat(backward.stable, forward.stable),
        touches_stick=cat(backward.touches_stick, forward.touches_stick),
        hopf=first(forward.hopf, backward.hopf),
        folds=backward.folds + forward.folds,
        grazing=first(forward.grazing, backward.grazing),
        grazing_amplitude=first(forward.grazing_amplitude, backward.grazing_amplitude),
        stop_reason=f"{backward.stop_reason}/{forward.stop_reason}",
    )
