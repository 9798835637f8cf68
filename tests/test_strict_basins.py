"""Basins: the minimal disturbance against this file's own scipy cycle orbit (replaces the
bracket (0.8 A, A]) and `basin_sweep` against per-value `basins` calls, the scipy orbit and
the Hopf border."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

import jaxfric as jf


RTOL, ATOL = 1e-12, 1e-14


def paper_cycle(D):
    """Section amplitude and the minimum distance to the steady state of the paper example's
    unstable sliding cycle at damping D (own scipy shooting, dense orbit)."""
    osc = jf.BeltOscillator.paper_example(D=D)
    V0 = float(osc.V0)
    law = osc.law
    mi, dm, al = float(law.mu_inf), float(law.dmu), float(law.alpha)
    xs = mi + dm * math.exp(-al * V0)

    def f(t, y):
        return [y[1], -2 * D * y[1] - y[0] + mi + dm * math.exp(-al * (V0 - y[1]))]

    def sec(t, y):
        return y[1]

    sec.terminal, sec.direction = True, -1

    def orbit(a):
        s1 = solve_ivp(
            f, (0, 1.0), [xs + a, 0.0], method="DOP853", rtol=RTOL, atol=ATOL, dense_output=True
        )
        s2 = solve_ivp(
            f,
            (1.0, 40.0),
            s1.y[:, -1],
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            events=sec,
            dense_output=True,
        )
        return s1, s2

    A = brentq(lambda a: orbit(a)[1].y_events[0][0][0] - xs - a, 0.05, 0.45, xtol=1e-14)
    s1, s2 = orbit(A)
    T = s2.t_events[0][0]
    sol = lambda t: s1.sol(t) if t <= 1.0 else s2.sol(t)
    dist = lambda t: math.hypot(sol(t)[0] - xs, sol(t)[1])
    ts = np.linspace(0, T, 4001)
    k = int(np.argmin([dist(t) for t in ts]))
    r = minimize_scalar(
        dist,
        bounds=(ts[max(k - 1, 0)], ts[min(k + 1, 4000)]),
        method="bounded",
        options={"xatol": 1e-12},
    )
    return A, float(r.fun)


def test_minimal_disturbance_is_the_distance_to_the_cycle_orbit():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    A, d_min = paper_cycle(0.04)
    bm = jf.basins(osc, jf.basin_grid(osc, (16, 16)))
    assert d_min < A  # the orbit is not a circle: the distance is a real minimum
    assert bm.min_disturbance_exact == pytest.approx(d_min, abs=2e-6)
    # the labelled states cannot beat the exact value (a coarse grid overestimates it)
    assert bm.min_disturbance >= bm.min_disturbance_exact - 1e-12


@pytest.mark.slow
def test_basin_sweep_matches_single_maps_and_the_scipy_cycle():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    values = [0.038, 0.04, 0.045]
    s = jf.UniformSamples(n=600, x_range=(-0.2, 0.8), v_range=(-0.5, 0.5), seed=3)
    sw = jf.basin_sweep(osc, "D", values, s)
    np.testing.assert_array_equal(np.asarray(sw.values), values)
    steady = sw.fraction(jf.STEADY_SLIDING)
    for i, D in enumerate(values):
        bm = jf.basins(osc.replace(D=D), s)
        assert steady[i] == pytest.approx(bm.fractions.get(jf.STEADY_SLIDING, 0.0), abs=1e-12)
        A, d_min = paper_cycle(D)
        assert sw.min_disturbance_exact[i] == pytest.approx(d_min, abs=2e-6)
        amps = np.asarray(sw.cycle_amplitudes[i])
        assert np.min(np.abs(amps - A)) < 1e-6
    # the unstable cycle grows with D away from the Hopf border: so do the steady basin and the
    # minimal disturbance
    assert np.all(np.diff(steady) > 0) and np.all(np.diff(sw.min_disturbance_exact) > 0)
    D_H = float(-osc.friction_slope() / 2)
    assert float(sw.hopf_border) == pytest.approx(D_H, rel=1e-6)
