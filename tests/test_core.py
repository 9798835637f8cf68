"""The integrator core (`jaxfric._integrate`): one section crossing for every caller, located
events with implicit-function-theorem derivatives, stops, tableaus, dense output (float64)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxfric as jf
from jaxfric import _integrate as core
from jaxfric._basins._attractors import return_map_numeric
from jaxfric._basins._classify import label_states


@pytest.fixture(scope="module")
def paper04():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    return osc, jf.find_attractors(osc)


def _section_return(osc, A, dt=0.05, solver="rk4"):
    xs = osc.steady_state()
    st = core.init_lanes(osc, xs + A, jnp.zeros_like(A))
    st = core.run_lanes(osc, st, 1e3, dt=dt, solver=solver, stop_at_section=True)
    return st.xi - xs, st.t, st.stop


def test_one_section_crossing_for_labeller_return_map_and_simulate(paper04):
    osc, att = paper04
    xs = float(osc.steady_state())
    amps = np.linspace(0.06, 0.23, 18)  # labelled at their first return (fp_tol = 0.05)
    A = jnp.asarray(amps)
    P, T, stop = (np.asarray(a) for a in jax.jit(lambda a: _section_return(osc, a))(A))
    assert np.all(stop == core.STOP_SECTION)
    # the basin labeller
    tb = att.tables(osc)
    f = eqx.filter_jit(
        lambda o, t, x, u: label_states(o, t, x, u, method="fast", lanes=4, return_states=True)
    )
    lab, _, t_l, xi_l, v_l = (np.asarray(a) for a in f(osc, tb, A + xs, jnp.zeros_like(A)))
    assert np.all(lab == jf.STEADY_SLIDING)
    np.testing.assert_allclose(t_l, T, rtol=0, atol=1e-13)
    np.testing.assert_allclose(xi_l - xs, P, rtol=0, atol=1e-13)
    # the basins' return map
    P2, T2, st2 = return_map_numeric(osc, amps, dt=0.05)
    assert np.all(st2 == 1)
    np.testing.assert_allclose(P2, P, rtol=0, atol=1e-13)
    np.testing.assert_allclose(T2, T, rtol=0, atol=1e-13)
    # simulate to the crossing time lands on the section
    for k in range(0, amps.size, 6):
        sol = jf.simulate(osc, jnp.array([xs + amps[k], 0.0]), float(T[k]), dt=0.05)
        np.testing.assert_allclose(np.asarray(sol.y1), [xs + P[k], 0.0], rtol=0, atol=1e-13)
    # and the crossing is that of the exact flow (scipy, tight), to RK4 accuracy at dt = 0.05
    for k in (0, 17):
        ev = lambda t, y: y[1]  # noqa: E731
        ev.direction = -1

        def rhs(t, y):
            return [y[1], float(osc.acceleration(y[0], y[1], 1.0))]

        r = solve_ivp(rhs, [0, 10], [xs + amps[k], 0.0], rtol=1e-12, atol=1e-13, events=ev)
        j = int(np.argmax(r.t_events[0] > 1.0))  # (not the start point on the section)
        assert abs(r.t_events[0][j] - T[k]) < 1e-6
        assert abs(r.y_events[0][j][0] - xs - P[k]) < 1e-6


def test_section_derivatives_implicit_function_theorem(paper04):
    osc, _ = paper04
    A0, h = 0.2, 1e-5

    def f(a, D):
        P, T, _ = _section_return(osc.replace(D=D), jnp.atleast_1d(a))
        return jnp.stack([P[0], T[0]])

    J = jax.jacfwd(f, argnums=(0, 1))(jnp.asarray(A0), osc.D)
    fd_A = (f(A0 + h, osc.D) - f(A0 - h, osc.D)) / (2 * h)
    fd_D = (f(A0, osc.D + h) - f(A0, osc.D - h)) / (2 * h)
    np.testing.assert_allclose(np.asarray(J[0]), np.asarray(fd_A), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.asarray(J[1]), np.asarray(fd_D), rtol=1e-6, atol=1e-9)
    # the return map is monotone and close to the identity near the unstable cycle (0.243)
    assert 0.9 < float(J[0][0]) < 1.2


def test_stop_at_stick_is_simulates_first_stick(paper04):
    osc, _ = paper04
    xs = float(osc.steady_state())
    xi0 = jnp.asarray(xs + np.linspace(0.5, 0.8, 6))
    st = core.init_lanes(osc, xi0, jnp.zeros(6))
    st = jax.jit(lambda s: core.run_lanes(osc, s, 50.0, stop_at_stick=True))(st)
    assert np.all(np.asarray(st.stop) == core.STOP_STICK)
    assert np.all(np.asarray(st.mode) == core.STICK) and np.all(np.asarray(osc.can_stick(st.xi)))
    sol = jf.simulate(osc, jnp.stack([xi0, jnp.zeros(6)], -1), 50.0)
    np.testing.assert_array_equal(np.asarray(st.t), np.asarray(sol.first_stick_time))
    # resumed lanes go on through the analytic stick phase like simulate
    st2 = jax.jit(lambda s: core.run_lanes(osc, core.resume(s), 50.0))(st)
    np.testing.assert_allclose(np.asarray(st2.xi), np.asarray(sol.y1[:, 0]), atol=1e-12)


@pytest.mark.parametrize(
    "solver, order, hs",
    [("dopri8", 8, (1.2, 0.6)), ("tsit5", 5, (0.2, 0.1)), ("dopri5", 5, (0.2, 0.1))],
)
def test_tableau_local_order(solver, order, hs):
    osc = jf.BeltOscillator.paper_example(D=0.04)
    xi, v = 0.3, 0.1

    def rhs(t, y):
        return [y[1], float(osc.acceleration(y[0], y[1], 1.0))]

    errs = []
    for h in hs:
        ref = solve_ivp(rhs, [0, h], [xi, v], method="DOP853", rtol=3e-14, atol=1e-16).y[:, -1]
        x1, v1 = core.rk_step(osc, jnp.array(xi), jnp.array(v), 1.0, h, solver)
        errs.append(np.hypot(float(x1) - ref[0], float(v1) - ref[1]))
    assert np.log2(errs[0] / errs[1]) > order + 0.5


def test_hermite_dense_output_is_the_cubic():
    # the Hermite cubic reproduces any cubic exactly
    p = np.polynomial.Polynomial([0.3, -1.2, 0.7, 2.0])
    dp = p.deriv()
    h, t0 = 0.4, 0.0
    th = np.linspace(0, 1, 7)
    got = core.hermite(p(t0), p(t0 + h), dp(t0), dp(t0 + h), h, th)
    np.testing.assert_allclose(np.asarray(got), p(t0 + th * h), rtol=0, atol=1e-14)


def test_stop_conditions_need_the_exact_switch():
    with pytest.raises(ValueError, match="switch='exact'"):
        core.make_switch("smooth", stop_at_section=True)
