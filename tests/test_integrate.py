"""Tests of jf.simulate and its kernels against independent references (float64).

The reference below is written here, independently of jaxfric: scipy's DOP853 (rtol 1e-11,
atol 1e-13) on the smooth slip ODE with a terminal event on w = 0, the stick test at the event,
and the stick phases integrated analytically (xi' = V0 until xi + 2 D V0 = mu(0)).
"""

import math
import os
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxfric as jf
from jaxfric import _integrate as core


# ---------------------------------------------------------------------- independent reference
def exp_law(mu_inf, dmu, alpha):
    return lambda w: mu_inf + dmu * math.exp(-alpha * w)


def paper_params(D):
    # the paper's example, section 3.3, computed here from the physical values
    N, m, omega0, v0 = 9000.0, 1.0, 5000.0, 1.0
    L = N / (m * omega0**2)
    vs = omega0 * L
    return dict(D=D, V0=v0 / vs, law=exp_law(0.25, 0.15, 2.0 * vs), mu0=0.4)


def reference(D, V0, law, y0, t1, t_eval=(), rtol=1e-11, atol=1e-13):
    """Event-driven Filippov solution. Returns (y(t1), first stick time, n_sticks, {t: (y, mode)})."""
    mu0 = law(0.0)
    xi, v = float(y0[0]), float(y0[1])
    t = 0.0
    out = {}
    first_stick, n_sticks = math.inf, 0

    def at_zero(xi):
        r = xi + 2 * D * V0
        if abs(r) <= mu0:
            return 0
        return 1 if r > mu0 else -1

    w = V0 - v
    mode = 1 if w > 0 else (-1 if w < 0 else at_zero(xi))
    if mode == 0:
        first_stick, n_sticks = 0.0, 1
    while t < t1:
        if mode == 0:
            v = V0
            t_exit = t + (mu0 - 2 * D * V0 - xi) / V0
            for te in t_eval:
                if t <= te <= min(t_exit, t1) and te not in out:
                    out[te] = (np.array([xi + V0 * (te - t), V0]), 0)
            if t_exit >= t1:
                xi += V0 * (t1 - t)
                t = t1
                break
            xi, t, mode = mu0 - 2 * D * V0, t_exit, 1
            continue
        s = mode

        def f(tt, y, s=s):
            return [y[1], -2 * D * y[1] - y[0] + s * law(s * (V0 - y[1]))]

        def ev(tt, y, s=s):
            return s * (V0 - y[1])

        ev.terminal = True
        ev.direction = -1
        sol = solve_ivp(
            f, (t, t1), [xi, v], method="DOP853", rtol=rtol, atol=atol, events=ev, dense_output=True
        )
        t_end = sol.t[-1]
        for te in t_eval:
            if t <= te <= t_end and te not in out:
                out[te] = (sol.sol(te), s)
        if sol.status == 1:
            t = float(sol.t_events[0][0])
            xi, v = float(sol.y_events[0][0][0]), V0
            m = at_zero(xi)
            if m == 0:
                n_sticks += 1
                first_stick = min(first_stick, t)
                mode = 0
            else:
                mode = -s
        else:
            t = t1
            xi, v = float(sol.y[0, -1]), float(sol.y[1, -1])
    return np.array([xi, V0 if mode == 0 else v]), first_stick, n_sticks, out


# ---------------------------------------------------------------------- helpers
def paper_osc(D):
    return jf.BeltOscillator.paper_example(D=D)


Y0S = np.array([[0.35, 0.1], [-0.2, 0.0], [0.6, -0.5], [-0.5, 1.5], [0.0, 0.5555555555555556]])


def test_reference_parameters_match():
    # the test's own physical -> dimensionless conversion agrees with the library's
    for D in (0.03, 0.04):
        p, osc = paper_params(D), paper_osc(D)
        assert abs(p["V0"] - float(osc.V0)) < 1e-14
        assert abs(p["law"](0.3) - float(osc.law(0.3))) < 1e-14


# ---------------------------------------------------------------------- accuracy vs reference
@pytest.mark.parametrize("D", [0.03, 0.04])
def test_against_event_driven_reference(D):
    p = paper_params(D)
    osc = paper_osc(D)
    y0 = Y0S.copy()
    y0[-1, 1] = p["V0"]  # exactly at w = 0, inside the stick band
    t_save = np.array([0.0, 1.3, 57.25, 150.0, 300.0])
    sol = jf.simulate(osc, jnp.asarray(y0), 300.0, saveat=jf.SaveAt(ts=jnp.asarray(t_save)))
    sol5 = jf.simulate(osc, jnp.asarray(y0), 300.0, solver="dopri5")
    assert np.all(sol.result == jf.RESULTS.successful) and np.all(sol.success)
    total_sticks = 0
    for i in range(len(y0)):
        y_ref, ts_ref, ns_ref, out = reference(p["D"], p["V0"], p["law"], y0[i], 300.0, t_save)
        total_sticks += ns_ref
        np.testing.assert_allclose(np.asarray(sol.y1[i]), y_ref, rtol=0, atol=1e-6)
        np.testing.assert_allclose(np.asarray(sol5.y1[i]), y_ref, rtol=0, atol=1e-8)
        for j, te in enumerate(t_save):
            np.testing.assert_allclose(np.asarray(sol.ys[i, j]), out[te][0], rtol=0, atol=1e-6)
        assert int(sol.n_sticks[i]) == ns_ref
        assert int(sol5.n_sticks[i]) == ns_ref
        if math.isinf(ts_ref):
            assert math.isinf(float(sol.first_stick_time[i]))
        else:
            # RK4 at the default dt = 0.01: first stick time to 1e-7 (see the integrator report:
            # 1e-8 holds for early sticks; after ~140 time units of growth RK4's global error
            # reaches ~3e-8); DP5 at the same dt: 1e-8.
            assert abs(float(sol.first_stick_time[i]) - ts_ref) < 1e-7
            assert abs(float(sol5.first_stick_time[i]) - ts_ref) < 1e-8
            if ts_ref < 50:
                assert abs(float(sol.first_stick_time[i]) - ts_ref) < 1e-8
    assert total_sticks > 100  # many stick phases were really exercised


def test_modes_at_save_times():
    p = paper_params(0.03)
    y0 = np.array([-0.5, 1.5])
    t_save = np.linspace(0.0, 25.0, 101)
    sol = jf.simulate(paper_osc(0.03), jnp.asarray(y0), 25.0, saveat=jf.SaveAt(ts=t_save))
    _, _, _, out = reference(p["D"], p["V0"], p["law"], y0, 25.0, t_save)
    modes_ref = np.array([out[te][1] for te in t_save])
    assert set(modes_ref) == {-1, 0, 1}
    np.testing.assert_array_equal(np.asarray(sol.modes), modes_ref)
    assert sol.modes.dtype == jnp.int8
    np.testing.assert_array_equal(np.asarray(sol.ts), t_save)


@pytest.mark.parametrize(
    "y0, expected_mode",
    [
        ((0.1, None), jf.STICK),  # |xi + 2 D V0| <= mu0: stick
        ((0.5, None), jf.SLIP_FORWARD),  # xi + 2 D V0 > mu0: friction cannot hold, slips forward
        ((-0.5, None), jf.SLIP_BACKWARD),  # xi + 2 D V0 < -mu0
    ],
)
def test_start_exactly_at_w_zero(y0, expected_mode):
    p = paper_params(0.03)
    y0 = np.array([y0[0], p["V0"]])
    sol = jf.simulate(paper_osc(0.03), jnp.asarray(y0), 20.0, saveat=jf.SaveAt(ts=[0.0, 20.0]))
    assert int(sol.modes[0]) == expected_mode
    y_ref, ts_ref, ns_ref, _ = reference(p["D"], p["V0"], p["law"], y0, 20.0)
    np.testing.assert_allclose(np.asarray(sol.y1), y_ref, atol=1e-7)
    assert int(sol.n_sticks) == ns_ref


# ---------------------------------------------------------------------- convergence order
@pytest.mark.parametrize(
    "solver, order, dts",
    [("rk4", 4, [0.2, 0.1, 0.05, 0.025]), ("dopri5", 5, [0.4, 0.2, 0.1, 0.05])],
)
def test_order_across_switches(solver, order, dts):
    p = paper_params(0.03)
    osc = paper_osc(0.03)
    y0 = np.array([[-0.5, 1.5], [1.5, 1.0]])  # reversals, stick entries and exits
    t1 = 20.0
    refs = [reference(p["D"], p["V0"], p["law"], y, t1, rtol=1e-13, atol=1e-15) for y in y0]
    assert all(r[2] >= 3 for r in refs)
    errs = []
    for dt in dts:
        sol = jf.simulate(osc, jnp.asarray(y0), t1, dt=dt, solver=solver)
        e = max(np.abs(np.asarray(sol.y1[i]) - refs[i][0]).max() for i in range(2))
        e_t = max(abs(float(sol.first_stick_time[i]) - refs[i][1]) for i in range(2))
        errs.append(max(e, e_t))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.3, (errs, slope)


# ---------------------------------------------------------------------- smooth switch
def test_smooth_sign():
    w = jnp.linspace(-2e-3, 2e-3, 401)
    s = core.smooth_sign(w, 1e-3)
    assert jnp.all(jnp.abs(s) <= 1)
    np.testing.assert_array_equal(
        np.asarray(s[np.abs(np.asarray(w)) > 1e-3]), np.sign(w[np.abs(np.asarray(w)) > 1e-3])
    )
    # C^1: derivative continuous at |w| = eps, and finite at 0
    g = jax.vmap(jax.grad(lambda x: core.smooth_sign(x, 1e-3)))
    assert abs(float(g(jnp.array([1e-3 - 1e-12]))[0])) < 1e-5
    assert float(g(jnp.array([0.0]))[0]) == pytest.approx(1.5e3)


def test_smooth_converges_to_exact():
    osc = paper_osc(0.03)
    y0 = jnp.array([[-0.5, 1.5], [-0.2, 0.0]])
    t1 = 15.0
    ex = jf.simulate(osc, y0, t1, dt=0.002, solver="dopri5")
    errs = []
    epss = [4e-2, 1e-2, 2.5e-3]
    for eps in epss:
        sm = jf.simulate(osc, y0, t1, dt=eps / 10, switch="smooth", eps=eps, solver="dopri5")
        errs.append(float(jnp.abs(sm.y1 - ex.y1).max()))
    assert errs[0] > errs[1] > errs[2]
    assert errs[-1] < 1e-2
    slope = np.polyfit(np.log(epss), np.log(errs), 1)[0]
    assert slope > 0.7, (errs, slope)


# ---------------------------------------------------------------------- gradients
def _params(osc, y0):
    return dict(
        D=osc.D, V0=osc.V0, mu_inf=osc.law.mu_inf, dmu=osc.law.dmu, alpha=osc.law.alpha, y0=y0
    )


def _build(p):
    law = jf.ExponentialDecay(mu_inf=p["mu_inf"], dmu=p["dmu"], alpha=p["alpha"])
    return jf.BeltOscillator(D=p["D"], V0=p["V0"], law=law)


@pytest.mark.parametrize("switch", ["exact", pytest.param("smooth", marks=pytest.mark.slow)])
def test_gradients_vs_central_differences(switch):
    osc = paper_osc(0.03)
    # lane 0 sticks twice within t1 (entry, exit); lane 1 reverses and sticks
    y0 = jnp.array([[-0.2, 0.0], [-0.5, 1.5]])
    t1 = 12.0
    kw = dict(dt=0.01) if switch == "exact" else dict(dt=0.002, eps=3e-2, switch="smooth")
    weights = jnp.array([[1.0, 0.3], [-0.7, 0.5]])

    def f(p):
        sol = jf.simulate(_build(p), p["y0"], t1, solver="dopri5", **kw)
        return (
            jnp.sum(weights * sol.y1) + 0.1 * jnp.sum(sol.first_stick_time * jnp.array([1.0, 0.5]))
            if switch == "exact"
            else jnp.sum(weights * sol.y1)
        )

    p0 = _params(osc, y0)
    if switch == "exact":
        sol = jf.simulate(osc, y0, t1, solver="dopri5")
        assert np.all(np.asarray(sol.n_sticks) >= 1)
    grads = jax.grad(f)(p0)
    for name in ("D", "V0", "mu_inf", "dmu", "alpha"):
        x = float(p0[name])
        h = 1e-6 * max(1.0, abs(x))
        fd = (float(f({**p0, name: x + h})) - float(f({**p0, name: x - h}))) / (2 * h)
        assert abs(float(grads[name]) - fd) <= 1e-5 * abs(fd) + 1e-9, (name, float(grads[name]), fd)
    for i in range(2):
        for j in range(2):
            e = jnp.zeros((2, 2)).at[i, j].set(1e-6)
            fd = (float(f({**p0, "y0": y0 + e})) - float(f({**p0, "y0": y0 - e}))) / 2e-6
            g = float(grads["y0"][i, j])
            assert abs(g - fd) <= 1e-5 * abs(fd) + 1e-8, (i, j, g, fd)


@pytest.mark.slow
def test_jacobian_after_stick_is_rank_one_along_the_flow():
    osc = paper_osc(0.03)
    y0 = jnp.array([-0.2, 0.0])  # first stick at t ~ 7.53, exit ~ 8.01, second stick ~ 13.7
    ts = jnp.array([7.8, 11.0])  # while sticking, and after the first stick phase

    def ys(y0):
        return jf.simulate(osc, y0, 11.0, solver="dopri5", saveat=jf.SaveAt(ts=ts)).ys

    sol = jf.simulate(osc, y0, 11.0, solver="dopri5", saveat=jf.SaveAt(ts=ts))
    assert int(sol.modes[0]) == jf.STICK and int(sol.modes[1]) == jf.SLIP_FORWARD
    J = np.asarray(jax.jacrev(ys)(y0))  # (2 times, 2 state, 2 y0)
    # while sticking: d v / d y0 = 0 exactly, d xi / d y0 != 0 (time shift of the stick entry)
    assert np.all(J[0, 1] == 0.0)
    assert np.linalg.norm(J[0, 0]) > 1e-2
    # after the stick phase: the Jacobian has rank one, its columns parallel to f(y(t))
    Jt = J[1]
    y = np.asarray(sol.ys[1])
    fy = np.asarray(osc.vector_field(0.0, jnp.asarray(y)))
    assert np.linalg.norm(Jt) > 1e-2  # it does NOT vanish: the time shift remains
    assert abs(np.linalg.det(Jt)) < 1e-9 * np.linalg.norm(Jt) ** 2
    for col in Jt.T:
        cross = col[0] * fy[1] - col[1] * fy[0]
        assert abs(cross) < 1e-9 * np.linalg.norm(col) * np.linalg.norm(fy)
    # and it agrees with central differences
    for j in range(2):
        e = jnp.zeros(2).at[j].set(1e-6)
        fd = (np.asarray(ys(y0 + e))[1] - np.asarray(ys(y0 - e))[1]) / 2e-6
        np.testing.assert_allclose(Jt[:, j], fd, rtol=1e-5, atol=1e-8)


@pytest.mark.slow
def test_forward_mode_with_lax_loop():
    osc = paper_osc(0.03)
    y0 = jnp.array([-0.2, 0.0])

    def f(D):
        return jf.simulate(osc.replace(D=D), y0, 10.0, kind="lax").y1

    jf_ = jax.jacfwd(f)(osc.D)
    jr = jax.jacrev(lambda D: jf.simulate(osc.replace(D=D), y0, 10.0).y1)(osc.D)
    np.testing.assert_allclose(np.asarray(jf_), np.asarray(jr), rtol=1e-10, atol=1e-12)


# ---------------------------------------------------------------------- batching and scale
def test_batched_equals_looped_and_chunked():
    osc = paper_osc(0.03)
    rng = np.random.default_rng(0)
    y0 = np.stack([rng.uniform(-1, 1, 7), rng.uniform(-0.5, 1.5, 7)], axis=-1)
    ts = jf.SaveAt(ts=jnp.array([5.0, 20.0]))
    full = jf.simulate(osc, jnp.asarray(y0), 20.0, saveat=ts)
    chunked = jf.simulate(osc, jnp.asarray(y0), 20.0, saveat=ts, chunk_size=3)
    for a, b in zip(jax.tree.leaves(full), jax.tree.leaves(chunked)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-13)
    for i in (0, 3, 6):
        one = jf.simulate(osc, jnp.asarray(y0[i]), 20.0, saveat=ts)
        assert one.ys.shape == (2, 2) and one.y1.shape == (2,)
        np.testing.assert_allclose(
            np.asarray(one.ys), np.asarray(full.ys[i]), rtol=1e-13, atol=1e-13
        )
        assert int(one.n_sticks) == int(full.n_sticks[i])
    # batch shape is kept
    grid = jf.simulate(osc, jnp.asarray(y0).reshape(7, 1, 2), 20.0, saveat=ts)
    assert grid.ys.shape == (7, 1, 2, 2) and jf.RESULTS.code(grid.result).shape == (7, 1)
    np.testing.assert_allclose(
        np.asarray(grid.y1).reshape(7, 2), np.asarray(full.y1), rtol=1e-13, atol=1e-13
    )


@pytest.mark.slow
def test_two_devices_equal_one():
    code = textwrap.dedent(
        """
        import jax, numpy as np, jax.numpy as jnp
        jax.config.update("jax_enable_x64", True)
        import jaxfric as jf
        assert len(jax.devices()) == 2
        osc = jf.BeltOscillator.paper_example(D=0.03)
        rng = np.random.default_rng(1)
        y0 = jnp.asarray(np.stack([rng.uniform(-1, 1, 9), rng.uniform(-0.5, 1.5, 9)], -1))
        a = jf.simulate(osc, y0, 20.0, devices=jax.local_devices()[:1])
        b = jf.simulate(osc, y0, 20.0, devices=jax.local_devices())
        c = jf.simulate(osc, y0, 20.0, devices=jax.local_devices(), chunk_size=4)
        for x, y in ((a, b), (a, c)):
            np.testing.assert_allclose(np.asarray(x.y1), np.asarray(y.y1), rtol=1e-13, atol=1e-13)
            np.testing.assert_array_equal(np.asarray(x.n_sticks), np.asarray(y.n_sticks))
            np.testing.assert_array_equal(jf.RESULTS.code(x.result), jf.RESULTS.code(y.result))
        print("OK", int(a.n_sticks.sum()))
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "OK" in r.stdout


def test_no_recompile_when_parameters_change(monkeypatch):
    import jaxfric._integrate._simulate as integ

    counted = eqx.debug.assert_max_traces(integ._solve_lanes, max_traces=1)
    monkeypatch.setattr(integ, "_solve_lanes", counted)
    y0 = jnp.array([[0.3, 0.1], [-0.2, 0.0]])
    for D, alpha in ((0.03, 3.6), (0.04, 3.0), (0.05, 2.5)):
        law = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=alpha)
        osc = jf.BeltOscillator(D=D, V0=0.5, law=law)
        jf.simulate(osc, y0, 3.125, dt=0.0125)


def test_float32_preserved():
    osc = paper_osc(0.03)
    y0 = np.array([[-0.2, 0.0], [-0.5, 1.5]])
    s32 = jf.simulate(
        osc, jnp.asarray(y0, jnp.float32), 20.0, saveat=jf.SaveAt(ts=jnp.array([10.0, 20.0]))
    )
    s64 = jf.simulate(osc, jnp.asarray(y0), 20.0, saveat=jf.SaveAt(ts=jnp.array([10.0, 20.0])))
    assert s32.ys.dtype == jnp.float32 and s32.y1.dtype == jnp.float32
    assert s32.ts.dtype == jnp.float32 and s32.first_stick_time.dtype == jnp.float32
    assert np.all(s32.result == jf.RESULTS.successful)
    np.testing.assert_array_equal(np.asarray(s32.n_sticks), np.asarray(s64.n_sticks))
    # with the compensated float32 clock what is left is the round-off of the state updates,
    # ~ sqrt(n_steps) eps32 |y| ~ 5e-6 over 2000 steps (2e-5 allows a factor 4). An
    # uncompensated float32 clock drifts by up to eps32 |t| / 2 per step and gave 2.0e-4 here.
    diff = np.max(np.abs(np.asarray(s32.ys, np.float64) - np.asarray(s64.ys)))
    assert 0 < diff < 2e-5  # (> 0: really computed in float32)


def test_float32_clock_is_compensated():
    # 3000 slip steps of dt = fl32(0.01) from near the (stable) steady state: no events. The
    # lane time t - t_c must equal the exact sum of the float32 steps to a few ulp of t; a plain
    # float32 running sum is off by ~1e-4 here.
    osc = jf.BeltOscillator(D=0.1, V0=0.5, law=jf.ExponentialDecay(0.25, 0.15, 2.0))
    xs = float(osc.steady_state())
    st = core.init_lanes(
        osc, jnp.asarray([xs + 0.01], jnp.float32), jnp.asarray([0.0], jnp.float32)
    )
    dt = jnp.float32(0.01)
    step = jax.jit(lambda s: core.lane_step(osc, s, jnp.float32(1e3), dt=dt)[0])
    st = jax.lax.fori_loop(0, 3000, lambda i, s: step(s), st)
    assert int(st.n_steps[0]) == 3000 and int(st.n_sticks[0]) == 0
    exact = 3000 * float(np.float32(0.01))  # (float64 product of the float32 step)
    t = float(st.t[0]) - float(st.t_c[0])
    ulp = float(np.spacing(np.float32(exact)))
    assert abs(t - exact) <= 2 * ulp
    naive = np.float32(0.0)
    for _ in range(3000):
        naive = np.float32(naive + np.float32(0.01))
    assert abs(float(naive) - exact) > 20 * ulp  # (the test would catch a plain clock)


# ---------------------------------------------------------------------- kernels
def test_rk_step_local_order():
    osc = paper_osc(0.03)
    p = paper_params(0.03)
    xi, v = 0.2, 0.1

    def exact(h):
        f = lambda t, y: [y[1], -2 * p["D"] * y[1] - y[0] + p["law"](p["V0"] - y[1])]
        return solve_ivp(f, (0, h), [xi, v], method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]

    for solver, order in (("rk4", 4), ("dopri5", 5)):
        errs = []
        hs = [0.4, 0.2, 0.1]
        for h in hs:
            x1, v1 = core.rk_step(osc, jnp.array(xi), jnp.array(v), 1.0, h, solver)
            errs.append(np.abs(np.array([float(x1), float(v1)]) - exact(h)).max())
        slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
        assert abs(slope - (order + 1)) < 0.4, (solver, errs, slope)


def test_lane_step_loop_matches_simulate():
    osc = paper_osc(0.03)
    y0 = jnp.array([[-0.2, 0.0], [-0.5, 1.5], [0.35, 0.1]])
    st = core.init_lanes(osc, y0[:, 0], y0[:, 1], 0.0)

    @jax.jit
    def run(st):
        return jax.lax.while_loop(
            lambda s: jnp.any(s.t < 10.0), lambda s: core.lane_step(osc, s, 10.0)[0], st
        )

    st = run(st)
    sol = jf.simulate(osc, y0, 10.0)
    np.testing.assert_allclose(np.asarray(st.xi), np.asarray(sol.y1[:, 0]), rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(np.asarray(st.n_sticks), np.asarray(sol.n_sticks))
    np.testing.assert_array_equal(np.asarray(st.t), 10.0)


@pytest.mark.parametrize(
    "dtype, kwargs",
    [
        (jnp.float64, dict(t1=30.0)),
        pytest.param(jnp.float32, dict(t1=30.0), marks=pytest.mark.slow),
        pytest.param(
            jnp.float64,
            dict(t1=30.0, saveat=jf.SaveAt(ts=jnp.linspace(0.0, 30.0, 401))),
            marks=pytest.mark.slow,
        ),
        pytest.param(jnp.float64, dict(t1=10.0, solver="dopri5", dt=0.02), marks=pytest.mark.slow),
    ],
)
def test_ordinary_steps_equal_full_iterations(monkeypatch, dtype, kwargs):
    # simulate's exact loop takes ordinary steps in the cheaper `ExactSwitch.advance`; the
    # results must be those of full iterations only, bit for bit (sticks, reversals, stick
    # exits, save times and touches included)
    osc = paper_osc(0.03)
    xs = float(osc.steady_state())
    rng = np.random.default_rng(3)
    y0 = np.stack([xs + rng.uniform(-1.5, 1.5, 512), rng.uniform(-1.5, 1.5, 512)], -1)
    y0[:4] = [[xs, 0.0], [xs + 0.2, float(osc.V0)], [-0.5, 1.5], [0.35, 0.1]]
    y0 = jnp.asarray(y0, dtype)
    t1 = kwargs.pop("t1")
    monkeypatch.setattr(core._simulate, "_EXACT_SUBSTEPS", 1)
    ref = jf.simulate(osc, y0, t1, **kwargs)
    monkeypatch.setattr(core._simulate, "_EXACT_SUBSTEPS", 8)
    fast = jf.simulate(osc, y0, t1, **kwargs)
    assert int(np.max(np.asarray(ref.n_sticks))) >= 1
    for f in ("ys", "modes", "y1", "mode1", "n_steps", "n_sticks", "first_stick_time"):
        np.testing.assert_array_equal(np.asarray(getattr(fast, f)), np.asarray(getattr(ref, f)), f)


# ---------------------------------------------------------------------- failures and validation
def test_result_codes_and_throw():
    osc = paper_osc(0.03)
    y0 = jnp.array([[0.3, 0.1], [-0.2, 0.0]])
    sol = jf.simulate(osc, y0, 20.0, max_steps=50, throw=False)
    assert np.all(sol.result == jf.RESULTS.max_steps_reached)
    with pytest.raises(RuntimeError, match="max_steps"):
        jf.simulate(osc, y0, 20.0, max_steps=50, throw=True)
    # RK4 with dt = 3 is unstable for the oscillator: the state overflows to inf
    bad = jf.simulate(
        osc, jnp.array([[10.0, 3.0]]), 9000.0, dt=3.0, switch="smooth", eps=0.1, throw=False
    )
    assert jf.RESULTS.name_of(bad.result) == ["nonfinite"]
    assert np.all(np.isfinite(np.asarray(bad.y1)))  # frozen at the last finite state
    assert jf.RESULTS.name(jf.RESULTS.nonfinite) == "nonfinite"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(y0=jnp.zeros(3)), "shape"),
        (dict(y0=jnp.array([jnp.nan, 0.0])), "finite"),
        (dict(t1=0.0), "t1"),
        (dict(dt=0.0), "dt"),
        (dict(dt=-1.0), "dt"),
        (dict(switch="filippov"), "switch"),
        (dict(solver="euler"), "solver"),
        (dict(switch="smooth", eps=0.0), "eps"),
        (dict(saveat=jf.SaveAt(ts=jnp.array([1.0, 0.5]))), "non-decreasing"),
        (dict(saveat=jf.SaveAt(ts=jnp.array([1.0, 50.0]))), r"\[t0, t1\]"),
        (dict(chunk_size=0), "chunk_size"),
    ],
)
def test_input_validation(kwargs, match):
    osc = paper_osc(0.03)
    args = dict(y0=jnp.array([0.3, 0.0]), t1=10.0)
    args.update(kwargs)
    y0, t1 = args.pop("y0"), args.pop("t1")
    with pytest.raises(ValueError, match=match):
        jf.simulate(osc, y0, t1, **args)


def test_physical_units():
    osc = paper_osc(0.03)
    sol = jf.simulate(osc, jnp.array([0.3, 0.0]), 10.0, saveat=jf.SaveAt(ts=jnp.array([5.0, 10.0])))
    phys = sol.to_physical(osc)
    np.testing.assert_allclose(np.asarray(phys.ts), np.array([5.0, 10.0]) / 5000.0)
    np.testing.assert_allclose(np.asarray(phys.ys[..., 0]), np.asarray(sol.ys[..., 0]) * 3.6e-4)
    np.testing.assert_allclose(np.asarray(phys.ys[..., 1]), np.asarray(sol.ys[..., 1]) * 1.8)


def test_gradient_starting_exactly_at_the_stick_exit_state():
    # A lane starting at (mu(0) - 2 D V0, V0) is on the stick/slip border: it leaves stick at
    # once (h_exit = 0). The solution is still differentiable in D (one-sided finite
    # differences agree); the derivative must not be split at the tie h_exit = 0.
    osc = jf.BeltOscillator.paper_example(D=0.03)
    y0 = jnp.asarray(osc.stick_exit_state())

    def xi_end(D, kind):
        sol = jf.simulate(osc.replace(D=D), y0, 15.0, dt=0.01, kind=kind)
        return sol.ys[-1, 0]

    D, h = 0.03, 1e-6
    right = (xi_end(D + h, "lax") - xi_end(D, "lax")) / h
    left = (xi_end(D, "lax") - xi_end(D - h, "lax")) / h
    central = (xi_end(D + h, "lax") - xi_end(D - h, "lax")) / (2 * h)
    assert float(right) == pytest.approx(float(left), rel=1e-4)  # differentiable here
    fwd = jax.jacfwd(lambda d: xi_end(d, "lax"))(D)
    rev = jax.grad(lambda d: xi_end(d, "checkpointed"))(D)
    assert float(fwd) == pytest.approx(float(central), rel=1e-5)
    assert float(rev) == pytest.approx(float(central), rel=1e-5)


def test_chunks_on_threads_equal_one_after_the_other(monkeypatch):
    """Chunks run at once on host threads (2 or 3 threads, an uneven last chunk) give every
    array of the same chunks run one after the other, bit for bit, and the thread path is
    taken."""
    import jaxfric._integrate._simulate as S
    from jaxfric import _threads

    osc = paper_osc(0.03)
    rng = np.random.default_rng(1)
    y0 = jnp.asarray(np.stack([rng.uniform(-1, 1.5, 45), rng.uniform(-1, 1.5, 45)], -1))
    ts = jf.SaveAt(ts=jnp.linspace(0.0, 8.0, 5))
    monkeypatch.setenv("JAXFRIC_THREADS", "1")
    one = jf.simulate(osc, y0, 8.0, saveat=ts, chunk_size=16)
    calls = []
    real = _threads.map_chunks
    monkeypatch.setattr(
        _threads, "map_chunks", lambda fn, items, n: calls.append(n) or real(fn, items, n)
    )
    monkeypatch.setattr(S, "_THREAD_CHUNK_SIZE", 16)
    for threads in ("2", "3"):
        monkeypatch.setenv("JAXFRIC_THREADS", threads)
        got = jf.simulate(osc, y0, 8.0, saveat=ts)
        for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(got)):
            assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    assert calls == [2, 3]


@pytest.mark.slow
def test_chunk_size_does_not_change_results():
    """Chunks of 8, 16 or 64 lanes (other compiled shapes) give the same arrays bit for bit."""
    osc = paper_osc(0.03)
    rng = np.random.default_rng(1)
    y0 = jnp.asarray(np.stack([rng.uniform(-1, 1.5, 45), rng.uniform(-1, 1.5, 45)], -1))
    ts = jf.SaveAt(ts=jnp.linspace(0.0, 8.0, 5))
    ref = jf.simulate(osc, y0, 8.0, saveat=ts, chunk_size=64)
    for size in (8, 16):
        got = jf.simulate(osc, y0, 8.0, saveat=ts, chunk_size=size)
        for a, b in zip(jax.tree.leaves(ref), jax.tree.leaves(got)):
            assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def test_thread_count_setting(monkeypatch):
    from jaxfric import _threads

    for bad in ("0", "two", "-1"):
        monkeypatch.setenv("JAXFRIC_THREADS", bad)
        with pytest.raises(ValueError, match="JAXFRIC_THREADS"):
            _threads.workers(jax.local_devices()[:1])
    monkeypatch.setenv("JAXFRIC_THREADS", "3")
    assert _threads.workers(jax.local_devices()[:1]) == 3
    # in order, errors raised, and a call from a pool thread runs its items in that thread
    assert _threads.map_chunks(lambda x: x * x, range(7), 3) == [x * x for x in range(7)]
    with pytest.raises(ZeroDivisionError):
        _threads.map_chunks(lambda x: 1 // (x - 2), range(5), 2)
    nested = _threads.map_chunks(
        lambda x: _threads.map_chunks(lambda y: x + y, [1, 2], 2), [0, 10], 2
    )
    assert nested == [[1, 2], [11, 12]]


def test_thread_local_jax_settings_keep_chunks_in_the_caller(monkeypatch):
    """Inside a thread-local JAX setting (here `jax.default_device`), the chunks run in the
    calling thread, which sees the setting."""
    import threading

    from jaxfric import _threads

    monkeypatch.setenv("JAXFRIC_THREADS", "2")
    seen = []

    def where(x):
        seen.append(threading.current_thread().name)
        return x

    assert _threads.map_chunks(where, range(4), 2) == list(range(4))
    assert any(n.startswith("jaxfric-chunk") for n in seen)
    seen.clear()
    with jax.default_device(jax.devices()[0]):
        assert _threads.map_chunks(where, range(4), 2) == list(range(4))
    assert seen == [threading.current_thread().name] * 4
