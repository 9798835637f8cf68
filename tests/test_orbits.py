"""Tests of jaxfric._orbits (the orbit package on the stick/slip core) against references nobody tuned: scipy solve_ivp (DOP853, tight
tolerances, events), closed forms of the averaged amplitudes, finite differences."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.special

import jaxfric as jf


# ----------------------------------------------------------------------------- helpers
def _paper(D):
    return jf.BeltOscillator.paper_example(D=D)


def _cubic(D=0.05):
    # supercritical: k3 > 0; K1 = 2 D + mu'(V0) crosses 0 at D_H = -mu'(V0)/2 = 0.0574...
    law = jf.Cubic(mu0=0.4, k1=-0.3, k2=0.0, k3=0.2)
    return jf.BeltOscillator(D=D, V0=0.5556, law=law)


def _rhs(osc, direction=1.0):
    D, V0 = float(osc.D), float(osc.V0)
    law = osc.law

    def f(t, y):
        w = V0 - y[1]
        mu = float(law(jnp.asarray(direction * w)))
        return [y[1], -2 * D * y[1] - y[0] + direction * mu]

    return f


def _scipy_return(osc, A):
    """Return map by DOP853 (rtol 1e-12) with an event on xi' = 0 crossed from above."""
    xs = float(osc.steady_state())

    def ev(t, y):
        return y[1]

    ev.direction = -1
    sol = scipy.integrate.solve_ivp(
        _rhs(osc),
        (0, 4 * math.pi),
        [xs + A, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        events=ev,
    )
    ts = sol.t_events[0]
    ys = sol.y_events[0]
    k = np.nonzero(ts > 1.0)[0][0]  # skip the start point (xi' = 0 at t = 0)
    return ys[k, 0] - xs, ts[k]


def _exp_averaged_amplitude(osc):
    """Averaged amplitude of the exponential law: D A = gamma I1(alpha A) (closed form of (18))."""
    law = osc.law
    D, V0 = float(osc.D), float(osc.V0)
    alpha, dmu = float(law.alpha), float(law.dmu)
    gamma = dmu * math.exp(-alpha * V0)
    g = lambda A: -D * A + gamma * scipy.special.i1(alpha * A)  # noqa: E731
    return scipy.optimize.brentq(g, 1e-6, 2.0, xtol=1e-15)


# ----------------------------------------------------------------------------- return map
AS = [0.05, 0.2, 0.4]  # one shape (3,) for most calls: the compiled map is reused


def test_return_map_vs_scipy():
    osc = _paper(0.04)
    rm = jf.return_map(osc, jnp.asarray(AS))
    for i, A in enumerate(AS):
        P_ref, T_ref = _scipy_return(osc, A)
        assert jf.RESULTS.name_of(rm.result)[i] == "successful"
        assert abs(float(rm.image[i]) - P_ref) < 1e-10
        assert abs(float(rm.period[i]) - T_ref) < 1e-9


def test_return_map_cubic_vs_scipy():
    osc = _cubic(0.05)
    rm = jf.return_map(osc, jnp.asarray(AS))
    for i, A in enumerate(AS):
        P_ref, T_ref = _scipy_return(osc, A)
        assert abs(float(rm.image[i]) - P_ref) < 1e-10
        assert abs(float(rm.period[i]) - T_ref) < 1e-9


def test_return_map_converges_with_step():
    """Order-8 method: each halving of dt shrinks the error by 2^8 (above round-off: the
    errors here run from 1e-8 down to 1e-13, the scipy reference is good to ~1e-14)."""
    osc = _paper(0.04)
    ref, _ = _scipy_return(osc, AS[2])
    dts = (0.8, 0.4, 0.2)
    errs = [abs(float(jf.return_map(osc, jnp.asarray(AS), dt=dt).image[2]) - ref) for dt in dts]
    local = np.diff(np.log(errs)) / np.diff(np.log(dts))
    assert np.all((local > 7.5) & (local < 9.5)), (errs, local)


def test_return_map_vectorised_equals_looped():
    osc = _paper(0.04)
    As = jnp.asarray([0.05, 0.15, 0.3])
    rm = jf.return_map(osc, As)
    for i, A in enumerate(np.asarray(As)):
        r1 = jf.return_map(osc, jnp.asarray([A]))
        assert float(r1.image[0]) == pytest.approx(float(rm.image[i]), rel=1e-13, abs=1e-15)
        assert float(r1.period[0]) == pytest.approx(float(rm.period[i]), rel=1e-13)


def test_return_map_parameter_lanes():
    """Array parameters broadcast: one lane per parameter set (SoA)."""
    Ds = jnp.asarray([0.035, 0.04, 0.045])
    lanes = _paper(0.04).replace(D=Ds)
    rm = jf.return_map(lanes, jnp.asarray(0.2))
    for i, D in enumerate(np.asarray(Ds)):
        r1 = jf.return_map(_paper(0.04).replace(D=float(D)), jnp.asarray([0.2]))
        assert float(r1.image[0]) == pytest.approx(float(rm.image[i]), rel=1e-12)


def test_multiplier_autodiff_vs_finite_difference():
    osc = _paper(0.04)
    As = jnp.asarray(AS)
    rm = jf.return_map(osc, As, derivative=True)
    h = 1e-5
    fd = (
        np.asarray(jf.return_map(osc, As + h).image) - np.asarray(jf.return_map(osc, As - h).image)
    ) / (2 * h)
    np.testing.assert_allclose(np.asarray(rm.derivative), fd, rtol=1e-7)


def test_parameter_gradient_vs_finite_difference():
    """d P / d D by forward-mode autodiff through the event location."""
    A = jnp.asarray(0.25)

    def P(D):
        return jf.return_map(_paper(0.04).replace(D=D), A).image

    g = jax.jvp(P, (jnp.asarray(0.04),), (jnp.asarray(1.0),))[1]
    h = 1e-6
    fd = (float(P(0.04 + h)) - float(P(0.04 - h))) / (2 * h)
    assert float(g) == pytest.approx(fd, rel=1e-6)


def test_return_map_flags_stick():
    osc = _paper(0.04)
    V0 = float(osc.V0)
    rm = jf.return_map(osc, jnp.asarray([0.2, 0.4, 0.7]))
    assert not bool(np.any(rm.touches_stick[:2]))
    assert bool(rm.touches_stick[2])  # amplitude beyond V0 reaches w = 0
    assert float(rm.velocity_max[2]) >= V0
    assert not bool(rm.valid[2])


def test_return_map_bad_input():
    osc = _paper(0.04)
    with pytest.raises(ValueError, match="amplitudes"):
        jf.return_map(osc, jnp.asarray([-0.1, 0.2]))
    with pytest.raises(ValueError, match="solver"):
        jf.return_map(osc, jnp.asarray([0.1]), solver="euler")
    with pytest.raises(ValueError, match="dt"):
        jf.return_map(osc, jnp.asarray([0.1]), dt=-1.0)


# ----------------------------------------------------------------------------- sliding cycles
def test_paper_example_unstable_cycle():
    osc = _paper(0.04)
    cycles = jf.find_limit_cycles(osc, amplitude_range=(0.01, 0.5))
    assert len(cycles) == 1
    (c,) = cycles
    assert float(c.residual) < 1e-10
    assert bool(c.result == jf.RESULTS.successful)
    assert float(c.multiplier) > 1.0
    assert not bool(c.stable)
    assert not bool(c.touches_stick)
    assert abs(float(c.period) - 2 * math.pi) < 0.02
    A_av = _exp_averaged_amplitude(osc)
    assert abs(float(c.velocity_amplitude) - A_av) / A_av < 0.01
    # the multiplier agrees with a central difference of the return map at the cycle
    A = float(c.section_amplitude)
    h = 1e-5
    img = np.asarray(jf.return_map(osc, jnp.asarray([A - h, A, A + h])).image)
    fd = (img[2] - img[0]) / (2 * h)
    assert float(c.multiplier) == pytest.approx(fd, rel=1e-7)
    # velocity amplitude: compare the located extremes with a dense scipy solution
    xs = float(osc.steady_state())
    sol = scipy.integrate.solve_ivp(
        _rhs(osc),
        (0, float(c.period)),
        [xs + A, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
    )
    t = np.linspace(0, float(c.period), 20001)
    v = sol.sol(t)[1]
    assert float(c.velocity_max) == pytest.approx(v.max(), abs=1e-8)
    assert float(c.velocity_min) == pytest.approx(v.min(), abs=1e-8)


def test_no_cycle_below_hopf_border_exponential():
    """D = 0.03 < border: steady state unstable; averaging predicts no sliding cycle."""
    assert jf.find_limit_cycles(_paper(0.03), amplitude_range=(0.01, 0.5)) == ()


def test_supercritical_cubic_continuation_and_hopf():
    osc = _cubic(0.05)
    br = jf.continue_cycles(osc, "D", direction=1, ds=0.05)
    assert br.stop_reason == "hopf"
    mu1 = float(osc.friction_slope())
    D_H = -mu1 / 2  # averaged border K1 = 0
    assert abs(float(br.hopf) - D_H) / D_H < 1e-3
    # relative difference to the averaged amplitude sqrt(-4 K1 / (3 K3)) shrinks towards Hopf
    D = np.asarray(br.parameter)
    K1 = 2 * D + mu1
    keep = K1 < -1e-4
    A_av = np.sqrt(-4 * K1[keep] / (3 * 0.2))
    rel = np.abs(np.asarray(br.velocity_amplitude)[keep] - A_av) / A_av
    assert rel[-1] < rel[0] / 3
    assert np.all(np.diff(rel[D[keep].argsort()]) < 1e-12)  # monotone in D towards D_H
    assert bool(np.all(np.asarray(br.stable)[:-1]))


@pytest.mark.slow
def test_exponential_continuation_hopf_and_grazing():
    osc = _paper(0.04)
    down = jf.continue_cycles(osc, "D", direction=-1)
    assert down.stop_reason == "hopf"
    D_H = float(-osc.friction_slope() / 2)  # = gamma alpha / 2 = 0.03654
    assert abs(float(down.hopf) - D_H) / D_H < 1e-3
    assert not bool(np.any(np.asarray(down.stable)[:-1]))
    up = jf.continue_cycles(osc, "D", direction=1, ds=0.05)
    assert up.stop_reason == "grazing"
    # at grazing the cycle's maximum velocity is V0: check by a fresh shooting there
    o = osc.replace(D=float(up.grazing))
    c = jf.limit_cycle(o, float(up.grazing_amplitude))
    assert float(c.velocity_max) == pytest.approx(float(osc.V0), abs=1e-7)


# ----------------------------------------------------------------------------- stick-slip
def _scipy_stick_slip(osc):
    """Independent event loop: slip forward from the stick-exit state until w = 0."""
    D, V0 = float(osc.D), float(osc.V0)
    mu0 = float(osc.mu_static)
    y0 = [mu0 - 2 * D * V0, V0]

    def ev(t, y):
        return V0 - y[1]

    ev.terminal = True
    ev.direction = -1
    sol = scipy.integrate.solve_ivp(
        _rhs(osc),
        (1e-3, 200.0),
        list(_exit_piece(osc, 1e-3)),
        method="DOP853",
        rtol=1e-13,
        atol=1e-15,
        events=ev,
    )
    t_slip = sol.t_events[0][0]
    xi_c = sol.y_events[0][0][0]
    assert abs(xi_c + 2 * D * V0) <= mu0  # sticks
    t_stick = (y0[0] - xi_c) / V0
    return t_slip, t_stick, xi_c


def _exit_piece(osc, t):
    """State a short time t after leaving stick (forward slip from the exact exit state)."""
    D, V0 = float(osc.D), float(osc.V0)
    y0 = [float(osc.mu_static) - 2 * D * V0, V0]
    sol = scipy.integrate.solve_ivp(
        _rhs(osc), (0.0, t), y0, method="DOP853", rtol=1e-13, atol=1e-15
    )
    return sol.y[:, -1]


def test_stick_slip_cycle_paper_D003():
    osc = _paper(0.03)
    ss = jf.stick_slip_cycle(osc)
    assert bool(ss.exists)
    assert bool(ss.result == jf.RESULTS.successful)
    t_slip, t_stick, xi_c = _scipy_stick_slip(osc)
    assert float(ss.slip_time) == pytest.approx(t_slip, abs=1e-9)
    assert float(ss.stick_time) == pytest.approx(t_stick, abs=1e-9)
    assert float(ss.stick_position) == pytest.approx(xi_c, abs=1e-9)
    assert float(ss.period) == pytest.approx(t_slip + t_stick, abs=1e-9)
    # periodic: from the stick onset the analytic stick phase ends at the exit state
    xe = np.asarray(osc.stick_exit_state())
    end = float(ss.stick_position) + float(osc.V0) * float(ss.stick_time)
    assert abs(end - xe[0]) < 1e-12


def test_stick_slip_period_vs_long_simulation():
    """Times between successive stick onsets of a long independent simulation (scipy event
    loop over several cycles, from a state off the cycle) converge to the cycle's period."""
    osc = _paper(0.03)
    ss = jf.stick_slip_cycle(osc)
    D, V0, mu0 = float(osc.D), float(osc.V0), float(osc.mu_static)
    xs = float(osc.steady_state())

    def ev(t, y):
        return V0 - y[1]

    ev.terminal = True
    ev.direction = -1
    # start near the unstable steady state; it spirals out into stick-slip
    t, y = 0.0, [xs + 0.05, 0.0]
    onsets = []
    for _ in range(6):
        sol = scipy.integrate.solve_ivp(
            _rhs(osc), (t, t + 500.0), y, method="DOP853", rtol=1e-12, atol=1e-14, events=ev
        )
        tc, xc = sol.t_events[0][0], sol.y_events[0][0][0]
        assert abs(xc + 2 * D * V0) <= mu0
        onsets.append(tc)
        t_exit = tc + (mu0 - 2 * D * V0 - xc) / V0
        # leave stick: a short accurate piece from the exact exit state
        t, y = t_exit + 1e-3, list(_exit_piece(osc, 1e-3))
    periods = np.diff(onsets)
    assert periods[-1] == pytest.approx(float(ss.period), abs=1e-8)


def test_stick_slip_cycle_vs_simulate():
    """jf.simulate (exact Filippov switch, the integrator's own event handling) from the
    stick-exit state returns to it after one and after five periods."""
    osc = _paper(0.03)
    ss = jf.stick_slip_cycle(osc)
    ye = osc.stick_exit_state()
    for k in (1, 5):
        sol = jf.simulate(osc, ye, k * float(ss.period), dt=0.01, solver="dopri5")
        np.testing.assert_allclose(np.asarray(sol.y1), np.asarray(ye), rtol=0, atol=1e-9)
    # and it is not periodic with a slightly different period
    sol = jf.simulate(osc, ye, float(ss.period) * (1 + 1e-3), dt=0.01, solver="dopri5")
    assert np.max(np.abs(np.asarray(sol.y1) - np.asarray(ye))) > 1e-5


def test_stick_slip_decays_for_supercritical_cubic():
    """A stable small sliding cycle attracts the exit orbit: no stick-slip cycle."""
    osc = _cubic(0.05)
    ss = jf.stick_slip_cycle(osc)
    assert not bool(ss.exists)
    assert bool(ss.result == jf.RESULTS.decayed)
    assert np.isnan(float(ss.period))


@pytest.mark.slow
def test_stick_slip_branch_lanes_equal_single():
    Ds = [0.03, 0.04]
    br = jf.stick_slip_branch(_paper(0.04), "D", jnp.asarray(Ds))
    for i, D in enumerate(Ds):
        ss = jf.stick_slip_cycle(_paper(D))
        assert float(br.cycles.period[i]) == pytest.approx(float(ss.period), rel=1e-12)
        assert bool(br.cycles.exists[i]) == bool(ss.exists)


def test_float32_dtype_kept():
    law = jf.ExponentialDecay(
        mu_inf=jnp.float32(0.25), dmu=jnp.float32(0.15), alpha=jnp.float32(3.6)
    )
    osc = jf.BeltOscillator(D=jnp.float32(0.04), V0=jnp.float32(0.5556), law=law)
    rm = jf.return_map(osc, jnp.asarray([0.1, 0.2], jnp.float32), derivative=True)
    assert rm.image.dtype == jnp.float32
    assert rm.derivative.dtype == jnp.float32
    ref = jf.return_map(_paper(0.04).replace(V0=0.5556), jnp.asarray([0.1, 0.2]))
    np.testing.assert_allclose(np.asarray(rm.image), np.asarray(ref.image), atol=1e-5)


def test_find_limit_cycles_bad_input():
    osc = _paper(0.04)
    with pytest.raises(ValueError, match="amplitude_range"):
        jf.find_limit_cycles(osc, amplitude_range=(0.0, 0.5))
    with pytest.raises(ValueError, match="lo < hi|amplitude_range"):
        jf.find_limit_cycles(osc, amplitude_range=(0.5, 0.1))
    with pytest.raises(ValueError, match="n must be"):
        jf.find_limit_cycles(osc, amplitude_range=(0.1, 0.5), n=1)
    with pytest.raises(ValueError, match="unknown parameter"):
        jf.continue_cycles(osc, "E", amplitude=0.24)
    with pytest.raises(ValueError, match="direction"):
        jf.continue_cycles(osc, "D", amplitude=0.24, direction=0)


@pytest.mark.slow
def test_cli_bifurcation_writes_figure_and_data(tmp_path):
    import csv
    import json

    from jaxfric import cli

    out = tmp_path / "bif"
    rc = cli.main(["bifurcation", "--example", "cubic", "--quick", "--out", str(out)])
    assert rc == 0
    for suffix in (".png", ".json", "_branches.csv", "_stick_slip.csv"):
        assert (out / f"bifurcation_D{suffix}").stat().st_size > 0
    data = json.loads((out / "bifurcation_D.json").read_text())
    (br,) = data["branches"]
    K1_border = data["linear_border"]
    assert abs(br["hopf"] - K1_border) / K1_border < 1e-3
    assert all(br["stable"][:-1])
    with open(out / "bifurcation_D_branches.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][1] == "D" and len(rows) > 5
    assert cli.main(["bifurcation", "--param", "E", "--out", str(out)]) == 2


# ----------------------------------------------------------------------------- one core
def test_return_map_is_the_cores_section_crossing():
    """Below the stick line the sliding return map (forward-sliding switch, shifted
    coordinate) and the core's exact switch with the same tableau and its section stop give
    the same crossing to round-off; so does the attractor search's kernel with RK4."""
    from jaxfric import _integrate as core
    from jaxfric._basins._attractors import return_map_numeric

    osc = _paper(0.04)
    xs = osc.steady_state()
    A = jnp.asarray(AS)
    rm = jf.return_map(osc, A)
    for solver, dt, tol in (("dopri8", 0.05, 1e-12), ("rk4", 0.05, 1e-14)):
        st = core.init_lanes(osc, xs + A, jnp.zeros_like(A))
        st = core.run_lanes(osc, st, 1e3, dt=dt, solver=solver, stop_at_section=True)
        assert np.all(np.asarray(st.stop) == core.STOP_SECTION)
        if solver == "dopri8":
            np.testing.assert_allclose(np.asarray(st.xi - xs), np.asarray(rm.image), atol=tol)
            np.testing.assert_allclose(np.asarray(st.t), np.asarray(rm.period), atol=tol)
        else:
            A1, T, status = return_map_numeric(osc, np.asarray(A), dt=dt)
            assert np.all(status == 1)
            np.testing.assert_allclose(A1, np.asarray(st.xi - xs), rtol=0, atol=tol)
            np.testing.assert_allclose(T, np.asarray(st.t), rtol=0, atol=tol)


def test_stick_slip_first_section_amplitude():
    """The exit orbit's first section amplitude: order-8 stick_slip_cycle vs the attractor
    search's RK4 trace (two step sizes and schemes) and vs scipy DOP853."""
    osc = _paper(0.03)
    ss = jf.stick_slip_cycle(osc)
    att = jf.find_attractors(osc)
    assert float(ss.section_amplitude) == pytest.approx(att.stick_slip.section_amplitude, abs=1e-6)
    xs = float(osc.steady_state())
    V0 = float(osc.V0)

    def ev(t, y):
        return y[1]

    ev.direction = -1
    ev.terminal = True
    y1 = _exit_piece(osc, 1e-3)
    sol = scipy.integrate.solve_ivp(
        _rhs(osc), (1e-3, 20.0), list(y1), method="DOP853", rtol=1e-13, atol=1e-15, events=ev
    )
    assert max(sol.y[1]) < V0  # no stick before the section
    assert float(ss.section_amplitude) == pytest.approx(sol.y_events[0][0][0] - xs, abs=1e-9)


def test_diagram_parts_on_threads_equal_the_direct_calls():
    # numerical_bifurcation_diagram computes its stick-slip branch and its averaged data on
    # threads of their own beside the sliding branches: the same values as the direct calls
    osc = _paper(0.04)
    lo, hi = 0.037, 0.05
    bd = jf.numerical_bifurcation_diagram(osc, "D", (lo, hi), n=5, n_starts=0)
    ssb = jf.stick_slip_branch(osc, "D", jnp.linspace(lo, hi, 5), max_time=400.0)
    av = jf.averaged_bifurcation_diagram(osc, "D", jnp.asarray(np.linspace(lo, hi, 201)))
    for got, want in ((bd.stick_slip, ssb), (bd.averaged, av)):
        g, w = jax.tree.leaves(got), jax.tree.leaves(want)
        assert len(g) == len(w) > 0
        for a, b in zip(g, w):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_diagram_error_in_a_threaded_part_is_raised(monkeypatch):
    import jaxfric._orbits._diagram as dg

    def broken(*a, **k):
        raise RuntimeError("stick-slip branch failed")

    monkeypatch.setattr(dg, "stick_slip_branch", broken)
    with pytest.raises(RuntimeError, match="stick-slip branch failed"):
        jf.numerical_bifurcation_diagram(_paper(0.04), "D", (0.037, 0.05), n=3, n_starts=0)
