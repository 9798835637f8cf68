"""`continue_cycles` through a fold (saddle-node) of sliding limit cycles, and its start at a
parameter value without a sliding cycle, against this file's own scipy shooting.

The law is the Gaussian Stribeck curve mu(w) = 0.25 + 0.15 exp(-(w / 0.4)^2) at V0 = 0.52
(w / v_s = 1.3, just past the degenerate Hopf point mu'''(V0) = 0 at w / v_s = sqrt(3/2)):
the Hopf point in D is subcritical, and its unstable cycle turns around at a fold into a stable
cycle, both well inside the sliding range (amplitudes 0.1-0.4 < V0)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

import jaxfric as jf


RTOL, ATOL = 1e-11, 1e-13
LAW = jf.Stribeck(mu_c=0.25, mu_s=0.4, v_s=0.4, delta=2.0, viscous=0.0)


def stribeck(mu_c, mu_s, v_s):
    return lambda w: mu_c + (mu_s - mu_c) * math.exp(-((w / v_s) ** 2))


def return_map(mu, D, V0, a):
    """Section xi' = 0 (downward), xi = xi_S + a: (image amplitude, max velocity) of one turn
    of the forward-slip field; None if the orbit reaches w = 0."""
    xs = mu(V0)

    def f(t, y):
        return [y[1], -2 * D * y[1] - y[0] + mu(V0 - y[1])]

    def stick(t, y):
        return V0 - y[1]

    stick.terminal = True

    def sec(t, y):
        return y[1]

    sec.terminal, sec.direction = True, -1
    kw = dict(method="DOP853", rtol=RTOL, atol=ATOL)
    s1 = solve_ivp(f, (0, 1.0), [xs + a, 0.0], events=stick, **kw)
    if s1.status == 1:
        return None
    s2 = solve_ivp(f, (1.0, 40.0), s1.y[:, -1], events=[sec, stick], **kw)
    if len(s2.t_events[1]):
        return None
    assert s2.status == 1 and len(s2.t_events[0]) == 1
    return s2.y_events[0][0][0] - xs, max(s1.y[1].max(), s2.y[1].max())


# ------------------------------------------------------------------------------------- fold
MU = stribeck(0.25, 0.4, 0.4)
V0 = 0.52


def G(a, D):
    return return_map(MU, D, V0, a)[0] - a


def multiplier(a, D, h=1e-5):
    return 1.0 + (G(a + h, D) - G(a - h, D)) / (2 * h)


def peak(D):
    """max over a of P(a) - a between the two cycles (> 0 iff both exist) and its argmax."""
    r = minimize_scalar(
        lambda a: -G(a, D), bounds=(0.12, 0.38), method="bounded", options={"xatol": 1e-8}
    )
    return -r.fun, r.x


@pytest.fixture(scope="module")
def fold_reference():
    # the averaged equation locates the fold: A' = g(A) = A (h(A) - D) with h independent of
    # D, so the averaged fold is D = max h at the fold amplitude
    osc0 = jf.BeltOscillator(D=0.0, V0=V0, law=LAW)
    A = np.linspace(0.01, 0.45, 441)
    h = np.asarray(jf.amplitude_rate(osc0, A)) / A
    k = int(np.argmax(h))
    assert 5 < k < len(A) - 5  # an interior maximum: a fold of the averaged cycles
    D_av = float(h[k])
    # fold of the return map: the D where the peak of P(a) - a comes down to 0 (bisection
    # bracket from averaging), and the double root there
    D_f = brentq(lambda D: peak(D)[0], D_av - 5e-4, D_av + 5e-4, xtol=1e-13, rtol=1e-13)
    A_f = peak(D_f)[1]
    return D_av, D_f, A_f


@pytest.mark.slow
def test_fold_reference_two_cycles_below_none_above(fold_reference):
    D_av, D_f, A_f = fold_reference
    assert abs(D_av - D_f) < 1e-4 * D_f  # first-order averaging: close, not equal
    lo, hi = D_f - 2e-4, D_f + 2e-4
    # below the fold: an unstable (multiplier > 1) and a stable sliding cycle, far from w = 0
    m, a_mid = peak(lo)
    assert m > 1e-4
    r1 = brentq(lambda a: G(a, lo), 0.05, a_mid, xtol=1e-14)
    r2 = brentq(lambda a: G(a, lo), a_mid, 0.45, xtol=1e-14)
    assert multiplier(r1, lo) > 1.005 and multiplier(r2, lo) < 0.99
    assert return_map(MU, lo, V0, r2)[1] < V0 - 0.2
    # above: P(a) < a everywhere on the sliding range up to amplitude 0.45 (no cycle)
    assert peak(hi)[0] < -1e-4
    assert all(G(a, hi) < 0 for a in np.linspace(0.01, 0.45, 23))
    # jaxfric's cycle search agrees on both sides
    below = jf.find_limit_cycles(jf.BeltOscillator(D=lo, V0=V0, law=LAW), (0.005, V0))
    assert [float(c.section_amplitude) for c in below] == pytest.approx([r1, r2], abs=1e-9)
    assert [bool(c.stable) for c in below] == [False, True]
    assert not jf.find_limit_cycles(jf.BeltOscillator(D=hi, V0=V0, law=LAW), (0.005, V0))


@pytest.mark.slow
def test_continuation_through_the_fold(fold_reference):
    _, D_f, A_f = fold_reference
    osc = jf.BeltOscillator(D=0.0905, V0=V0, law=LAW)
    br = jf.continue_cycles(osc, "D", direction=1, parameter_range=(0.089, 0.092))
    assert br.stop_reason == "range"
    # one fold, at the reference's parameter value and double root
    assert len(br.folds) == 1 and len(br.fold_amplitudes) == 1
    assert abs(br.folds[0] - D_f) < 1e-10
    assert abs(br.fold_amplitudes[0] - A_f) < 1e-6
    p = np.asarray(br.parameter)
    A = np.asarray(br.section_amplitude)
    mult = np.asarray(br.multiplier)
    # the branch runs from the unstable inner cycle round the fold to the stable outer one,
    # sliding all along (maximum velocity well below V0)
    assert np.all(np.diff(A) > 0) and p.max() < D_f + 1e-12
    assert not np.any(np.asarray(br.touches_stick))
    assert np.all(np.asarray(br.velocity_max) < V0 - 0.1)
    inner, outer = A < A_f, A > A_f
    assert inner.sum() >= 3 and outer.sum() >= 3
    # the multiplier passes through +1 at the fold: > 1 before it, < 1 after it, and the
    # linear interpolation of the crossing lands within one step of the fold amplitude
    assert np.all(mult[inner] > 1) and np.all(mult[outer] < 1)
    assert np.array_equal(np.asarray(br.stable), outer)
    k = int(np.argmax(outer))
    a_cross = A[k - 1] + (1 - mult[k - 1]) * (A[k] - A[k - 1]) / (mult[k] - mult[k - 1])
    assert abs(a_cross - A_f) < 0.5 * (A[k] - A[k - 1])
    # every branch point is a cycle of the scipy return map, multipliers agree too
    for i in range(0, len(p), 3):
        assert abs(G(A[i], p[i])) < 1e-10, i
    for i in (k - 1, k):
        assert mult[i] == pytest.approx(multiplier(A[i], p[i]), abs=1e-7)


@pytest.mark.slow
def test_continuation_through_the_fold_in_float32(fold_reference):
    # the corrector tolerance has a floor at the dtype's resolution: with the float64 default
    # 1e-11 a float32 start or corrector Newton never meets it
    _, D_f, A_f = fold_reference
    f32 = jnp.float32
    law = jf.Stribeck(mu_c=f32(0.25), mu_s=f32(0.4), v_s=f32(0.4), delta=f32(2.0), viscous=f32(0))
    osc = jf.BeltOscillator(D=f32(0.0905), V0=f32(V0), law=law)
    br = jf.continue_cycles(osc, "D", direction=1, parameter_range=(0.089, 0.092))
    assert br.parameter.dtype == jnp.float32
    assert br.stop_reason == "range" and len(br.folds) == 1
    assert abs(br.folds[0] - D_f) < 2e-7
    assert abs(br.fold_amplitudes[0] - A_f) < 2e-5


# ------------------------------------------------------------------- start without a cycle
@pytest.mark.slow
def test_start_without_a_sliding_cycle_fails_saying_so():
    # Stribeck(0.25, 0.4, 0.4, 2, 0) at V0 = 0.6, D = 0.055: steady sliding is unstable and the
    # Hopf point (D_H = -mu'(V0)/2 = 0.0593) is subcritical, so below it no sliding cycle
    # exists: every sliding orbit grows until it reaches w = 0
    mu, V0_, D = stribeck(0.25, 0.4, 0.4), 0.6, 0.055
    osc = jf.BeltOscillator(D=D, V0=V0_, law=LAW)
    assert not bool(osc.linear_stability().stable)
    grid = np.linspace(0.005, 0.55, 30)
    images = [return_map(mu, D, V0_, a) for a in grid]
    assert all(r is not None for r in images)  # sliding turns up to amplitude 0.55
    growth = np.array([r[0] for r in images]) - grid
    assert np.all(growth > 0.01 * grid), growth
    # beyond the grid the orbits reach w = 0 within one turn
    assert return_map(mu, D, V0_, 0.62) is None
    # the averaged equation agrees: its only root is the invalid one at the stick line A = V0
    assert not any(bool(c.valid) for c in jf.averaging(osc).cycles)
    with pytest.raises(ValueError, match="at D = 0.055 the return map has no fixed point"):
        jf.continue_cycles(osc, "D")
    # from a guess inside the sliding range the start Newton cannot converge
    with pytest.raises(ValueError, match=r"amplitude = 0.2 did not converge.*no sliding cycle"):
        jf.continue_cycles(osc, "D", amplitude=0.2)
