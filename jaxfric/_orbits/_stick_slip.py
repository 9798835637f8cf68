"""The stick-slip cycle through the common stick-exit state."""

from __future__ import annotations

import equinox as eqx
import jax.lax as lax
import jax.numpy as jnp
from jaxtyping import ArrayLike

from .._oscillator import BeltOscillator
from ._results import ORBIT_RESULTS, StickSlipBranch, StickSlipCycle
from ._stepping import (
    _accel,
    _default_dt,
    _dtype,
    _lane_shape,
    _locate,
    _max_steps,
    _step,
    _tableau,
    _traced,
)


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


def _osc_at(osc, name, p):
    return osc.replace(**{name: p})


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
