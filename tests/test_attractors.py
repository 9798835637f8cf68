"""The attractor search of the basins: one search shared with the orbits, one set of orbit
result types, remembered attractors, a fast first search (float64). References: scipy
DOP853 with tight tolerances, the order-8 shooting of the orbits package, and the labeller
itself."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import jaxfric as jf
from jaxfric._basins import _attractors as att_mod


def _cubic_basin():
    # K1 = 2D + mu'(V0) < 0, K3 > 0: supercritical, one stable sliding cycle; the stick-exit
    # orbit decays onto it (no stick-slip cycle)
    return jf.BeltOscillator(D=0.05, V0=0.5, law=jf.Cubic(mu0=0.4, k1=-0.9, k2=0.0, k3=1.0))


def _belt():
    return jf.BeltOscillator(D=0.05, V0=1.5, law=jf.ExponentialDecay(0.5, 0.5, 2.0))


def _sliding_vmax(osc, A):
    """max xi' over one revolution of the forward-sliding flow from (xi_S + A, 0) (scipy)."""
    D, V0 = float(osc.D), float(osc.V0)
    xs = float(osc.steady_state())

    def f(t, y):
        return [y[1], -2 * D * y[1] - y[0] + float(osc.law(jnp.asarray(V0 - y[1])))]

    def ev(t, y):
        return y[1]

    ev.direction = -1
    sol = scipy.integrate.solve_ivp(
        f,
        (0, 3 * math.pi),
        [xs + A, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
        events=ev,
    )
    T = sol.t_events[0][sol.t_events[0] > 1.0][0]
    t = np.linspace(0, T, 40001)
    return float(np.max(sol.sol(t)[1]))


@pytest.fixture(scope="module")
def belt_att():
    att_mod.clear_attractor_memo()
    return _belt(), jf.find_attractors(_belt())


def test_belt_cycle_vs_shooting_and_a_stick_vs_scipy(belt_att):
    osc, att = belt_att
    # the unstable cycle of the labeller's RK4 map agrees with the order-8 shooting to RK4
    # accuracy
    (c,) = att.cycles
    (ref,) = [
        r for r in jf.find_limit_cycles(osc, amplitude_range=(0.5, 1.5)) if not r.touches_stick
    ]
    assert abs(c.section_amplitude - float(ref.section_amplitude)) < 1e-6
    assert not c.stable and c.multiplier > 1
    assert c.multiplier == pytest.approx(float(ref.multiplier), rel=1e-4)
    assert c.period == pytest.approx(float(ref.period), abs=1e-4)
    # A_stick: the orbit through it touches w = 0 (max xi' = V0, scipy), nearly tangentially
    V0 = float(osc.V0)
    assert _sliding_vmax(osc, att.a_stick) == pytest.approx(V0, abs=1e-4)
    assert _sliding_vmax(osc, 0.99 * att.a_stick) < V0 < _sliding_vmax(osc, 1.01 * att.a_stick)
    # the stick-slip cycle exists; its period agrees with the orbits' stick_slip_cycle
    ss = jf.stick_slip_cycle(osc)
    assert att.stick_slip.exists and bool(ss.exists)
    assert att.stick_slip.period == pytest.approx(float(ss.period), abs=1e-3)


def test_one_set_of_orbit_result_types(belt_att):
    osc, att = belt_att
    (c,) = att.cycles
    assert isinstance(c, jf.LimitCycle) and isinstance(att.stick_slip, jf.StickSlipCycle)
    # what the basins need of an orbit is a field: the label and the trace
    assert c.label == -2  # unstable: no basin label of its own
    assert c.orbit.shape[1] == 2 and len(c.orbit) > 100
    xs = float(osc.steady_state())
    np.testing.assert_allclose(c.orbit[0], [xs + c.section_amplitude, 0.0])
    np.testing.assert_allclose(c.orbit[-1], [xs + c.section_amplitude, 0.0], atol=1e-6)
    ss = att.stick_slip
    assert ss.fate == jf.STICK_SLIP
    np.testing.assert_allclose(ss.orbit[-1], np.asarray(osc.stick_exit_state()))
    assert ss.period == pytest.approx(ss.slip_time + ss.stick_time, abs=1e-14)
    # the orbits' own results have no basin fields
    (r,) = jf.find_limit_cycles(osc, amplitude_range=(0.5, 1.5))
    assert r.label is None and r.orbit is None


def test_exit_fate_walk_equals_labeller():
    """The fate of the stick-exit orbit from the section walk is the fast labeller's label."""
    osc = _cubic_basin()
    att = jf.find_attractors(osc, memo=False)
    assert att.stick_slip.fate == jf.SLIDING_CYCLE and not att.stick_slip.exists
    tb = att.tables(osc)
    xe, V0 = np.asarray(osc.stick_exit_state())
    lab = att_mod._label_exit(osc, tb, jnp.asarray([xe]), jnp.asarray([V0]), "fast")
    assert lab == att.stick_slip.fate


def test_memo_reuses_and_is_bounded(monkeypatch):
    att_mod.clear_attractor_memo()
    osc = jf.BeltOscillator.paper_example(D=0.04)
    first = jf.find_attractors(osc)
    calls = []
    orig = att_mod._find_attractors
    monkeypatch.setattr(att_mod, "_find_attractors", lambda *a: calls.append(a) or orig(*a))
    # the same values (a fresh object, without physical scales) -> the same attractors
    same = jf.BeltOscillator(D=osc.D, V0=osc.V0, law=osc.law)
    assert jf.find_attractors(same) is first and not calls
    # jf.basins reuses them too
    bm = jf.basins(osc, jf.basin_grid(osc, (4, 4)))
    assert bm.attractors is first and not calls
    # other values or settings -> a new search
    jf.find_attractors(osc.replace(D=0.041))
    jf.find_attractors(osc, dt=0.04)
    assert len(calls) == 2
    fresh = jf.find_attractors(osc, memo=False)
    assert fresh is not first and len(calls) == 3
    assert fresh.cycles[0].section_amplitude == first.cycles[0].section_amplitude
    # bounded
    monkeypatch.setattr(att_mod, "_MEMO_SIZE", 2)
    for D in (0.042, 0.043, 0.044):
        jf.find_attractors(osc.replace(D=D))
    assert len(att_mod._MEMO) == 2


def test_first_search_needs_few_map_evaluations(monkeypatch):
    """The whole search (A_stick, cycles, multipliers, interval signs, exit fate, traces) is a
    few vectorised evaluations of the labeller's kernel."""
    n = []
    orig = att_mod._queue
    monkeypatch.setattr(att_mod, "_queue", lambda *a: n.append(1) or orig(*a))
    att = jf.find_attractors(_belt(), memo=False)
    assert len(att.cycles) == 1
    assert len(n) <= 25


def test_bad_settings():
    osc = _belt()
    with pytest.raises(ValueError, match="cycle_search"):
        jf.find_attractors(osc, cycle_search="grid")
    with pytest.raises(ValueError, match="method"):
        jf.find_attractors(osc, method="slow")
