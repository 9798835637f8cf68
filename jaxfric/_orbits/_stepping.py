"""Fixed-step RK kernel of the orbit computations in the shifted coordinate."""

from __future__ import annotations

import functools
import math

import diffrax
import jax
import jax.lax as lax
import jax.numpy as jnp
import numpy as np

from .._checks import check_positive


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
