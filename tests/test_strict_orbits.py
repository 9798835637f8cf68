"""Sliding limit cycles against this file's own scipy shooting on the return map of the
section xi' = 0, xi > xi_S: amplitude, period and Floquet multiplier of the supercritical
cubic cycle (previously checked only for stability and residual) and of the paper's unstable
cycle."""

import math

import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import jaxfric as jf


RTOL, ATOL = 1e-12, 1e-14


def shooting(D, V0, mu, xs, a_lo, a_hi):
    """(amplitude, period, multiplier) of the sliding cycle with section amplitude in
    (a_lo, a_hi): forward slip field xi'' = -2 D xi' - xi + mu(V0 - xi'), mu a Python
    function; the multiplier is the derivative of the return map (central difference)."""

    def f(t, y):
        return [y[1], -2 * D * y[1] - y[0] + mu(V0 - y[1])]

    def stick(t, y):
        return V0 - y[1]

    stick.terminal = True

    def sec(t, y):
        return y[1]

    sec.terminal, sec.direction = True, -1

    def P(a):
        s1 = solve_ivp(
            f, (0, 1.0), [xs + a, 0.0], method="DOP853", rtol=RTOL, atol=ATOL, events=stick
        )
        assert s1.status == 0
        s2 = solve_ivp(
            f, (1.0, 40.0), s1.y[:, -1], method="DOP853", rtol=RTOL, atol=ATOL, events=[sec, stick]
        )
        assert s2.status == 1 and len(s2.t_events[0]) == 1
        return s2.y_events[0][0][0] - xs, s2.t_events[0][0]

    A = brentq(lambda a: P(a)[0] - a, a_lo, a_hi, xtol=1e-14, rtol=1e-14)
    T = P(A)[1]
    h = 1e-5 * A
    m = (P(A + h)[0] - P(A - h)[0]) / (2 * h)
    return A, T, m


def test_supercritical_cubic_cycle_amplitude_period_multiplier():
    k = dict(mu0=0.4, k1=-0.3, k2=0.0, k3=0.2)
    osc = jf.BeltOscillator(D=0.05, V0=0.5556, law=jf.Cubic(**k))
    D, V0 = 0.05, 0.5556
    mu = lambda w: k["mu0"] + k["k1"] * w + k["k2"] * w**2 + k["k3"] * w**3
    xs = mu(V0)
    (c,) = jf.find_limit_cycles(osc, amplitudes=(0.02, 0.5))
    # first-order averaging A = sqrt(-4 K1 / (3 K3)) brackets the shooting search
    K1 = 2 * D + k["k1"] + 2 * k["k2"] * V0 + 3 * k["k3"] * V0**2
    A_av = math.sqrt(-4 * K1 / (3 * k["k3"]))
    A, T, m = shooting(D, V0, mu, xs, 0.7 * A_av, 1.3 * A_av)
    assert abs(A - A_av) < 0.1 * A_av  # the averaging is a first-order approximation
    assert float(c.section_amplitude) == pytest.approx(A, abs=1e-9)
    assert float(c.period) == pytest.approx(T, abs=1e-8)
    assert float(c.multiplier) == pytest.approx(m, rel=1e-5)
    assert 0 < m < 1 and bool(c.stable)


def test_paper_unstable_cycle_amplitude_period_multiplier():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    D, V0 = float(osc.D), float(osc.V0)
    law = osc.law
    mi, dm, al = float(law.mu_inf), float(law.dmu), float(law.alpha)
    mu = lambda w: mi + dm * math.exp(-al * w)
    A, T, m = shooting(D, V0, mu, mu(V0), 0.2, 0.3)
    c = jf.limit_cycle(osc, 0.24)
    assert float(c.section_amplitude) == pytest.approx(A, abs=1e-9)
    assert float(c.period) == pytest.approx(T, abs=1e-8)
    assert float(c.multiplier) == pytest.approx(m, rel=1e-5)
    assert m > 1 and not bool(c.stable)
