"""Tests of the first-order averaging analysis (jaxfric/_averaging.py).

References: closed forms (Bessel I1, the cubic amplitude equation, the rational-law integral),
scipy (special.i1, integrate.quad with break points, optimize.brentq), finite differences, and
the paper's numbers (border D = 0.03654).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize
import scipy.special
from helpers import all_laws_dimensionless

import jaxfric as jf
from jaxfric._averaging import _with_slope_perturbation


V0_PAPER = 1 / 1.8


@pytest.fixture(scope="module")
def paper():
    return jf.BeltOscillator.paper_example(D=0.04)


def _osc(law, D=0.04, V0=V0_PAPER):
    return jf.BeltOscillator(D=D, V0=V0, law=law)


def _cubic_with(K1, K2, K3, D=0.01, V0=0.5, mu0=0.4):
    k = np.asarray(jf.k_from_K(jnp.array([K1, K2, K3]), D=D, V0=V0))
    return _osc(jf.Cubic(mu0, *k), D=D, V0=V0)


def _reference_average(osc, A):
    """(1/pi) int_0^pi [sign(w) mu(|w|) - mu(V0)] cos t dt by scipy.quad with the kink."""
    law = osc.law
    V0 = float(osc.V0)
    mu = lambda w: float(law(jnp.asarray(w)))

    def integrand(t):
        w = V0 - A * math.cos(t)
        return (np.sign(w) * mu(abs(w)) - mu(V0)) * math.cos(t)

    points = [math.acos(V0 / A)] if A > V0 else None
    val, _ = scipy.integrate.quad(
        integrand, 0, math.pi, points=points, epsabs=1e-14, epsrel=1e-13, limit=200
    )
    return val / math.pi - float(osc.D) * A


# ----------------------------------------------------------------------------- paper numbers
def test_paper_border():
    # gamma and alpha from the physical parameters of section 3.3
    N, m, omega0, v0, dmu, a = 9000.0, 1.0, 5000.0, 1.0, 0.15, 2.0
    L = N / (m * omega0**2)
    alpha = a * omega0 * L
    V0 = v0 / (omega0 * L)
    gamma = dmu * math.exp(-alpha * V0)
    assert abs(alpha - 3.6) < 1e-12 and abs(gamma - 0.0203) < 5e-5
    D_star = gamma * alpha / 2
    assert round(D_star, 5) == 0.03654
    osc = jf.BeltOscillator.paper_example(D=0.04)
    border = float(jf.hopf_border(osc, "D"))
    assert abs(border - D_star) < 1e-14
    # agreement with linear stability on both sides of the border
    for fac, stable in ((1 - 1e-9, False), (1 + 1e-9, True)):
        o = jf.BeltOscillator.paper_example(D=border * fac)
        assert bool(o.linear_stability().stable) is stable
        assert bool(jf.averaging(o, method="closed").steady_state_stable) is stable


def test_paper_example_cycle(paper):
    """D = 0.04: stable steady state inside a valid unstable cycle (Fig. 11b); D = 0.03: none."""
    av = jf.averaging(paper)
    assert av.hopf_type == "subcritical"
    law = paper.law
    gamma = float(law.dmu * jnp.exp(-law.alpha * paper.V0))
    alpha = float(law.alpha)
    ref = scipy.optimize.brentq(
        lambda A: -0.04 * A + gamma * scipy.special.i1(alpha * A), 1e-3, 0.55, xtol=1e-15
    )
    c = av.cycles[0]
    assert abs(float(c.amplitude) - ref) < 1e-12
    assert not bool(c.stable) and bool(c.valid) and c.validity == jf.CYCLE_VALIDITY.valid
    av3 = jf.averaging(jf.BeltOscillator.paper_example(D=0.03))
    assert not bool(av3.steady_state_stable)
    assert all(not bool(c.valid) for c in av3.cycles)


# ----------------------------------------------------------------------------- g(A)
def test_i1_matches_scipy():
    x = np.concatenate([np.linspace(0, 2, 41), np.linspace(2, 40, 39), [1e-10, 1e-4]])
    got = np.asarray(jax.scipy.special.i1(jnp.asarray(x)))
    np.testing.assert_allclose(got, scipy.special.i1(x), rtol=1e-14, atol=0)


@pytest.mark.parametrize("kind", ["exponential", "cubic", "cubic_generic", "rational"])
def test_closed_form_equals_quadrature(kind):
    laws = all_laws_dimensionless()
    if kind == "cubic_generic":
        law = jf.Cubic(0.4, -0.3, 0.2, 0.05)
    else:
        law = laws[kind]
    osc = _osc(law)
    A = jnp.linspace(0.0, float(osc.V0), 57)
    q = jf.amplitude_rate(osc, A)
    c = jf.amplitude_rate(osc, A, method="closed")
    np.testing.assert_allclose(np.asarray(q), np.asarray(c), rtol=0, atol=1e-10)
    # and odd in A
    np.testing.assert_allclose(np.asarray(jf.amplitude_rate(osc, -A)), -np.asarray(q), atol=1e-15)


def test_closed_forms_against_scipy_quad():
    laws = all_laws_dimensionless()
    for kind in ("exponential", "rational", "cubic"):
        osc = _osc(laws[kind])
        for A in (0.05, 0.3, 0.55):
            ref = _reference_average(osc, A)
            got = float(jf.amplitude_rate(osc, A, method="closed"))
            assert abs(got - ref) < 1e-11, (kind, A)


@pytest.mark.parametrize("kind", ["exponential", "popp_stelter", "cubic", "stribeck", "rational"])
def test_quadrature_beyond_stick_line(kind):
    """A > V0: the split (kinked) quadrature against scipy.quad with the break point."""
    osc = _osc(all_laws_dimensionless()[kind])
    for A in (0.6, 0.8, 1.5):
        ref = _reference_average(osc, A)
        got = float(jf.amplitude_rate(osc, A))
        assert abs(got - ref) < 1e-10, (kind, A, got, ref)


def test_series_converges_to_bessel(paper):
    A = jnp.linspace(0.0, float(paper.V0), 23)
    exact = np.asarray(jf.amplitude_rate(paper, A, method="closed"))
    errs = []
    for n in (1, 2, 3, 4, 6, 8, 10):
        s = np.asarray(jf.amplitude_rate(paper, A, method="series", n_terms=n))
        errs.append(np.max(np.abs(s - exact)))
    assert all(e1 < e0 for e0, e1 in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-14
    # one-term series is the linearisation g'(0) A
    s1 = np.asarray(jf.amplitude_rate(paper, A, method="series", n_terms=1))
    np.testing.assert_allclose(
        s1, float(jf.averaging(paper).slope_at_zero) * np.asarray(A), atol=1e-15
    )


@pytest.mark.parametrize("kind", list(all_laws_dimensionless()))
def test_slope_and_cubic_coefficient(kind):
    """g'(0) = -(2D + mu'(V0))/2 and g3 = -mu'''(V0)/16, checked by an odd polynomial fit of
    the quadrature g(A) at small A (mu', mu''' by finite differences of the law)."""
    law = all_laws_dimensionless()[kind]
    osc = _osc(law)
    av = jf.averaging(osc, find_cycles=False)
    V0 = float(osc.V0)
    mu = lambda w: float(law(jnp.asarray(w)))
    h = 1e-3
    d1 = (mu(V0 + 1e-5) - mu(V0 - 1e-5)) / 2e-5
    d3 = (mu(V0 + 2 * h) - 2 * mu(V0 + h) + 2 * mu(V0 - h) - mu(V0 - 2 * h)) / (2 * h**3)
    assert abs(float(av.slope_at_zero) + (0.08 + d1) / 2) < 1e-8
    assert abs(float(av.cubic_coefficient) + d3 / 16) < 1e-4 * max(1.0, abs(d3))
    A = np.linspace(0.002, 0.03, 15)
    g = np.asarray(jf.amplitude_rate(osc, jnp.asarray(A)))
    X = np.stack([A, A**3, A**5], 1)
    coef = np.linalg.lstsq(X, g, rcond=None)[0]
    assert abs(coef[0] - float(av.slope_at_zero)) < 1e-9
    assert abs(coef[1] - float(av.cubic_coefficient)) < 1e-5 * max(1.0, abs(coef[1]))


# ----------------------------------------------------------------------------- cubic analysis
def test_K_map_and_inverse():
    rng = np.random.default_rng(0)
    k = rng.normal(size=(20, 3))
    D, V0 = 0.03, 0.7
    K = jf.K_from_k(k, D=D, V0=V0)
    k1, k2, k3 = k.T
    ref = np.stack([2 * D + k1 + 2 * k2 * V0 + 3 * k3 * V0**2, -(k2 + 3 * k3 * V0), k3], -1)
    np.testing.assert_allclose(np.asarray(K), ref, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(np.asarray(jf.k_from_K(K, D=D, V0=V0)), k, rtol=1e-13, atol=1e-13)
    # cubic_coefficients of a Cubic law equal the map; det M = -1
    for row in k[:3]:
        osc = _osc(jf.Cubic(0.5, *row), D=D, V0=V0)
        cc = jf.cubic_coefficients(osc)
        K1, K2, K3 = cc
        np.testing.assert_allclose(
            [float(K1), float(K2), float(K3)], np.asarray(jf.K_from_k(row, D=D, V0=V0)), atol=1e-13
        )
    M = np.asarray(jf.K_from_k(np.eye(3), D=0.0, V0=V0)).T
    assert abs(np.linalg.det(M) + 1) < 1e-12


@pytest.mark.parametrize("k3,expected", [(0.2, "supercritical"), (-0.2, "subcritical")])
def test_cubic_hopf_type_and_cycles(k3, expected):
    osc0 = _cubic_with(0.0, 0.1, k3)
    assert abs(float(jf.cubic_coefficients(osc0).K1)) < 1e-14
    av0 = jf.averaging(osc0, find_cycles=False)
    assert av0.hopf_type == expected
    assert abs(float(av0.cubic_coefficient) + 3 * k3 / 8) < 1e-14
    # on the side where the cycle exists (K1 K3 < 0): A2 = sqrt(-4K1/(3K3)), slope K1 (eq. 41)
    K1 = -0.01 if k3 > 0 else 0.01
    osc = _cubic_with(K1, 0.1, k3)
    av = jf.averaging(osc, amplitude_range=(1e-4, 0.45))
    assert len(av.cycles) == 1
    c = av.cycles[0]
    A2 = math.sqrt(-4 * K1 / (3 * k3))
    assert abs(float(c.amplitude) - A2) < 1e-12
    assert abs(float(c.slope) - K1) < 1e-10
    assert bool(c.stable) is (k3 > 0)
    assert bool(c.valid)
    # and no cycle on the other side
    osc_other = _cubic_with(-K1, 0.1, k3)
    assert jf.averaging(osc_other, amplitude_range=(1e-4, 0.45)).cycles == ()


def test_cubic_degenerate():
    osc = _cubic_with(0.0, 0.1, 0.0)
    assert jf.averaging(osc, find_cycles=False).hopf_type == "degenerate"


@pytest.mark.parametrize("kind", ["popp_stelter", "stribeck", "rational", "exponential"])
def test_hopf_type_consistent_with_mu3(kind):
    law = all_laws_dimensionless()[kind]
    osc = _osc(law)
    V0 = float(osc.V0)
    mu = lambda w: float(law(jnp.asarray(w)))
    h = 1e-3
    d3 = (mu(V0 + 2 * h) - 2 * mu(V0 + h) + 2 * mu(V0 - h) - mu(V0 - 2 * h)) / (2 * h**3)
    assert abs(d3) > 1e-3
    av = jf.averaging(osc, find_cycles=False)
    assert av.hopf_type == ("supercritical" if d3 > 0 else "subcritical")
    if kind == "popp_stelter":
        assert (
            abs(float(av.cubic_coefficient) + 3 * float(law.dmu) / float(law.vm) ** 3 / 16) < 1e-14
        )


def test_validity_is_an_item_and_the_old_strings_still_compare():
    av = jf.averaging(jf.BeltOscillator.paper_example(D=0.04))
    inner, outer = av.cycles  # A2 = 0.238 < V0 = 0.4444 < 0.556: inside and beyond B1
    V0 = float(av.oscillator.V0)
    assert float(inner.amplitude) < V0 < float(outer.amplitude)
    assert inner.validity == jf.CYCLE_VALIDITY.valid
    assert outer.validity == jf.CYCLE_VALIDITY.touches_stick
    assert str(outer.validity) == "touches_stick" and f"{inner.validity}" == "valid"
    for cycle, old, other in ((inner, "valid", "outside"), (outer, "touches stick", "valid")):
        with pytest.warns(DeprecationWarning, match="CYCLE_VALIDITY item"):
            assert cycle.validity == old
        with pytest.warns(DeprecationWarning, match="CYCLE_VALIDITY item"):
            assert cycle.validity != other


def test_validity_borders_B1():
    """Eqs. (44)-(46): the cycle is valid iff A2 < V0, i.e. K3 < -4K1/(3V0^2) for K1 > 0."""
    V0 = 0.5
    K1 = 0.02
    K3_B1 = -4 * K1 / (3 * V0**2)
    for K3, valid in ((K3_B1 * 1.05, True), (K3_B1 * 0.95, False)):
        osc = _cubic_with(K1, 0.0, K3, V0=V0)
        av = jf.averaging(osc, method="closed")
        assert bool(av.cycles[0].valid) is valid
    qm = jf.quadrant_map(jnp.array([K1]), jnp.array([K3_B1 * 1.05, K3_B1 * 0.95]), V0=V0)
    assert list(np.asarray(qm.validity_code)[:, 0]) == [jf.VALID, jf.TOUCHES_STICK]
    np.testing.assert_allclose(float(qm.border_B1(K1)), K3_B1)


def test_quadrant_map_codes():
    qm = jf.quadrant_map(
        jnp.array([-1.0, 1.0]), jnp.array([-1.0, 1.0]), V0=0.5, stick_slip_radius=0.8
    )
    code = np.asarray(qm.code)  # rows K3, cols K1
    assert code[1, 1] == jf.S_X and code[0, 1] == jf.S_U
    assert code[1, 0] == jf.U_S and code[0, 0] == jf.U_X
    assert jf.QUADRANT.name_of(code[0, 1]) == "S_U"
    assert jf.QUADRANT.message_of(code[0, 1]).startswith("S/U:")
    A = np.asarray(qm.amplitude)
    assert np.isnan(A[1, 1]) and abs(A[0, 1] - math.sqrt(4 / 3)) < 1e-15
    assert np.asarray(qm.validity_code)[0, 1] == jf.OUTSIDE_STICK_SLIP


def test_friction_planes_signed_distance():
    D, V0 = 0.02, 0.6
    planes = jf.friction_planes(D=D, V0=V0)
    rng = np.random.default_rng(1)
    k = rng.normal(size=(10, 3))
    S1 = np.asarray(planes.S1(k))
    n1 = np.array([1.0, 2 * V0, 3 * V0**2])
    for ki, s in zip(k, S1):
        # Euclidean distance to the plane n1.k + 2D = 0 by projection
        foot = ki - (n1 @ ki + 2 * D) / (n1 @ n1) * n1
        assert abs(n1 @ foot + 2 * D) < 1e-13
        assert abs(abs(s) - np.linalg.norm(ki - foot)) < 1e-13
    K = np.asarray(jf.K_from_k(k, D=D, V0=V0))
    np.testing.assert_array_equal(np.sign(S1), np.sign(K[:, 0]))
    np.testing.assert_allclose(np.asarray(planes.S2(k)), K[:, 2], atol=1e-15)
    assert float(planes.S1(np.zeros(3))) > 0  # origin side is positive (stable)
    fm = jf.friction_plane_map(jnp.linspace(-1, 1, 5), jnp.linspace(-1, 1, 4), D=D, V0=V0)
    assert fm.S1.shape == (4, 5)
    stable = np.asarray(fm.S1) > 0
    np.testing.assert_array_equal(np.isin(np.asarray(fm.code), [jf.S_X, jf.S_U]), stable)
    cyc = np.isfinite(np.asarray(fm.amplitude))
    np.testing.assert_array_equal(cyc, np.asarray(fm.S1) * np.asarray(fm.S2) < 0)


# ----------------------------------------------------------------------------- Hopf border
def test_hopf_border_other_parameters(paper):
    law = paper.law
    dmu, alpha, V0, D = (float(x) for x in (law.dmu, law.alpha, paper.V0, paper.D))
    V0_star = float(jf.hopf_border(paper, "V0"))
    assert abs(V0_star - math.log(dmu * alpha / (2 * D)) / alpha) < 1e-12
    dmu_star = float(jf.hopf_border(paper, "dmu"))
    assert abs(dmu_star - 2 * D * math.exp(alpha * V0) / alpha) < 1e-12
    a_star = float(jf.hopf_border(paper, "alpha"))
    assert abs(2 * D - dmu * a_star * math.exp(-a_star * V0)) < 1e-13
    # the border is where linear stability changes
    for name, val in (("V0", V0_star), ("dmu", dmu_star), ("alpha", a_star)):
        o = paper.replace(**{name: val})
        assert abs(float(o.linear_stability().extended_damping)) < 1e-12
    with pytest.raises(ValueError, match="unknown parameter"):
        jf.hopf_border(paper, "k9")


def test_hopf_border_analytic_derivatives(paper):
    law = paper.law
    dmu, alpha, V0, D = (float(x) for x in (law.dmu, law.alpha, paper.V0, paper.D))
    # D* = dmu alpha exp(-alpha V0) / 2
    dDda = jax.grad(lambda a: jf.hopf_border(paper.replace(alpha=a), "D"))(law.alpha)
    assert abs(float(dDda) - dmu * math.exp(-alpha * V0) * (1 - alpha * V0) / 2) < 1e-13
    # V0* = ln(dmu alpha / (2 D)) / alpha: dV0*/dD = -1/(alpha D) (through optimistix IFT)
    dVdD = jax.grad(lambda d: jf.hopf_border(paper.replace(D=d), "V0"))(paper.D)
    assert abs(float(dVdD) + 1 / (alpha * D)) < 1e-9 * abs(1 / (alpha * D))
    s = jf.sensitivities(paper, border="V0", amplitude=np.nan)
    assert abs(float(s.d_hopf_border["D"]) + 1 / (alpha * D)) < 1e-9 / (alpha * D)
    assert abs(float(s.d_hopf_border["dmu"]) - 1 / (alpha * dmu)) < 1e-9 / (alpha * dmu)


# ----------------------------------------------------------------------------- sensitivities
def _fd(f, x, rel=1e-5):
    x = float(x)
    h = rel * max(abs(x), 1e-2)
    return (f(x + h) - f(x - h)) / (2 * h)


def _perturbed_value(osc, q, val):
    if q == "friction_slope":
        return _with_slope_perturbation(osc, val)
    return osc.replace(**{q: val})


@pytest.mark.parametrize("kind", ["exponential", "popp_stelter"])
def test_sensitivities_vs_finite_differences(kind):
    laws = all_laws_dimensionless()
    osc = _osc(laws[kind], D=0.04) if kind == "exponential" else _osc(laws[kind], D=0.07)
    av = jf.averaging(osc)
    valid = [c for c in av.cycles if bool(c.valid)]
    assert valid
    A0 = valid[0].amplitude
    s = jf.sensitivities(osc, amplitude=A0)
    for q in s.parameter_names:
        x0 = 0.0 if q == "friction_slope" else osc.parameter(q)

        def slope0(x):
            o = _perturbed_value(osc, q, x)
            return float(jf.averaging(o, find_cycles=False).slope_at_zero)

        def amp(x):
            return float(jf.cycle_amplitude(_perturbed_value(osc, q, x), A0))

        for fun, deriv in ((slope0, s.d_slope_at_zero[q]), (amp, s.d_cycle_amplitude[q])):
            fd = _fd(fun, x0)
            assert abs(float(deriv) - fd) <= 1e-6 * max(abs(fd), 1e-3), (q, float(deriv), fd)
        if q != "D":
            fd = _fd(lambda x: float(jf.hopf_border(_perturbed_value(osc, q, x), "D")), x0)
            d = float(s.d_hopf_border[q])
            assert abs(d - fd) <= 1e-6 * max(abs(fd), 1e-3), (q, d, fd)
    assert float(s.d_slope_at_zero["D"]) == -1.0
    assert abs(float(s.d_slope_at_zero["friction_slope"]) + 0.5) < 1e-15
    assert abs(float(s.d_hopf_border["friction_slope"]) + 0.5) < 1e-15


def test_cycle_amplitude_grad_is_ift(paper):
    av = jf.averaging(paper)
    A0 = av.cycles[0].amplitude
    s = jf.sensitivities(paper, amplitude=A0)
    for q in ("D", "alpha"):
        g = jax.grad(lambda p: jf.cycle_amplitude(paper.replace(**{q: p}), A0))(paper.parameter(q))
        assert abs(float(g) - float(s.d_cycle_amplitude[q])) < 1e-10 * abs(float(g))


# ----------------------------------------------------------------------------- maps
def test_bifurcation_diagram_matches_averaging(paper):
    Ds = jnp.linspace(0.03, 0.06, 7)
    bd = jf.averaged_bifurcation_diagram(paper, "D", Ds)
    assert bd.amplitudes.shape[0] == 7
    for i, D in enumerate(np.asarray(Ds)):
        av = jf.averaging(paper.replace(D=D))
        got = np.asarray(bd.amplitudes[i])
        got = got[np.isfinite(got)]
        ref = np.array([float(c.amplitude) for c in av.cycles])
        np.testing.assert_allclose(got, ref, rtol=1e-12)
        assert bool(bd.steady_state_stable[i]) is bool(av.steady_state_stable)
    K1 = 2 * Ds - float(paper.law.dmu * jnp.exp(-paper.law.alpha * paper.V0) * paper.law.alpha)
    np.testing.assert_allclose(np.asarray(bd.extended_damping), np.asarray(K1), atol=1e-15)
    labels = bd.portrait_labels()
    assert labels[2].startswith("stable focus + unstable cycle")
    assert labels[0].startswith("unstable focus")


def test_portrait_codes():
    osc = _cubic_with(0.0, 0.0, 0.1)
    bd = jf.averaged_bifurcation_diagram(osc, "D", jnp.array([-1.5, -0.5, 0.5, 1.5]) + 0.01)
    # K1 = 2D + mu'(V0) with mu'(V0) = -0.02 here, so K1 = 2 D - 0.02
    np.testing.assert_array_equal(
        np.asarray(bd.portrait_code),
        [jf.UNSTABLE_NODE, jf.UNSTABLE_FOCUS, jf.STABLE_FOCUS, jf.STABLE_NODE],
    )


def test_stability_map_exponential(paper):
    Ds = jnp.linspace(0.0, 0.08, 6)
    alphas = jnp.linspace(1.0, 6.0, 5)
    sm = jf.stability_map(paper, ("D", Ds), ("alpha", alphas), method="closed")
    d, a = np.meshgrid(np.asarray(Ds), np.asarray(alphas))
    gamma = 0.15 * np.exp(-a * float(paper.V0))
    np.testing.assert_allclose(np.asarray(sm.extended_damping), 2 * d - gamma * a, atol=1e-15)
    sq = jf.stability_map(paper, ("D", Ds), ("alpha", alphas))
    # valid cycles (A < V0) agree; beyond V0 the quadrature uses sign(w) (Filippov), the
    # closed form the analytic continuation, so they may differ there.
    Aq, Ac = np.asarray(sq.cycle_amplitude), np.asarray(sm.cycle_amplitude)
    valid = Ac < float(paper.V0)
    assert valid.sum() >= 5
    np.testing.assert_allclose(Aq[valid], Ac[valid], rtol=1e-10)
    np.testing.assert_array_equal(Aq < float(paper.V0), valid)
    # subcritical: valid cycles only where the steady state is stable (f > 0), all unstable
    f = np.asarray(sm.extended_damping)
    assert not np.any(valid & (f <= 0))
    assert not np.any(np.asarray(sm.cycle_stable)[valid])


@pytest.mark.slow
@pytest.mark.parametrize("law", ["exponential", "rational"])
def test_maps_from_signs_equal_quadrature(paper, law, monkeypatch):
    """The maps' cycle search takes the signs of g from cheap sums with an error bound, in
    passes (`_maps._on_points_split`); its results are those of the quadrature itself, bit
    for bit, on a grid whose cycles reach V0 and beyond (where the quadrature drops)."""
    from jaxfric._averaging import _cycles, _maps

    osc = paper
    if law == "rational":
        osc = jf.BeltOscillator.paper_example(D=0.04, law=jf.RationalDecay(0.25, 0.15, 2.0))
    x, y = ("D", jnp.linspace(0.0, 0.1, 4)), ("alpha", jnp.linspace(0.1, 10.0, 4))
    values = jnp.linspace(0.0, 0.06, 16)

    def results():
        sm = jf.stability_map(osc, x, y)
        bd = jf.averaged_bifurcation_diagram(osc, "D", values, max_cycles=3)
        return [np.asarray(v) for v in (sm.cycle_amplitude, sm.cycle_stable, bd.amplitudes)]

    fast = results()
    monkeypatch.setattr(_maps, "has_fast_signs", lambda law: False)
    monkeypatch.setattr(_cycles, "has_fast_signs", lambda law: False)
    for got, want in zip(fast, results()):
        np.testing.assert_array_equal(got, want)
    assert np.isfinite(fast[0]).sum() >= 4 and np.isfinite(fast[2]).sum() >= 8


@pytest.mark.slow
def test_grouped_chunks_equal_one_call_per_chunk(paper, monkeypatch):
    """A map of many chunks runs them a group to a call (`_common._group_body`, a loop over
    the chunks inside one kernel); every value is that of one call per chunk, bit for bit.
    The group is made small here so that a small map has several groups (and padding)."""
    from jaxfric._averaging import _common

    x, y = ("D", jnp.linspace(0.0, 0.1, 12)), ("alpha", jnp.linspace(0.1, 10.0, 12))

    def results():
        sm = jf.stability_map(paper, x, y)
        return [np.asarray(v) for v in jax.tree.leaves(sm) if hasattr(v, "dtype")]

    one_by_one = results()
    groups = []
    run_chunk = _common._run_chunk

    def counted(fn, *a, grouped=False):
        if grouped:
            groups.append(fn.__name__)
        return run_chunk(fn, *a, grouped=grouped)

    monkeypatch.setattr(_common, "_GROUP", 2)
    monkeypatch.setattr(_common, "_GROUP_FROM", 2)
    monkeypatch.setattr(_common, "_run_chunk", counted)
    grouped = results()
    assert {"_scan_point", "_polish_point"} <= set(groups)
    assert len(grouped) == len(one_by_one) > 0
    for a, b in zip(grouped, one_by_one):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    assert np.isfinite(np.asarray(jf.stability_map(paper, x, y).cycle_amplitude)).sum() >= 4


def test_float32_dtype(paper):
    osc32 = jax.tree.map(
        lambda x: jnp.asarray(x, jnp.float32) if isinstance(x, jax.Array) else x, paper
    )
    g = jf.amplitude_rate(osc32, jnp.asarray([0.1, 0.2], jnp.float32))
    assert g.dtype == jnp.float32
    g64 = np.asarray(jf.amplitude_rate(paper, jnp.asarray([0.1, 0.2])))
    np.testing.assert_allclose(np.asarray(g), g64, rtol=1e-4, atol=1e-6)


def test_bad_input(paper):
    with pytest.raises(ValueError, match="method"):
        jf.averaging(paper, method="magic")
    with pytest.raises(ValueError, match="closed form"):
        jf.amplitude_rate(_osc(all_laws_dimensionless()["stribeck"]), 0.1, method="closed")
    with pytest.raises(ValueError, match="n_terms"):
        jf.amplitude_rate(paper, 0.1, method="series")
    with pytest.raises(ValueError, match="amplitude_range"):
        jf.averaging(paper, amplitude_range=(0.5, 0.1))
    with pytest.raises(ValueError, match="shape"):
        jf.K_from_k(jnp.ones(2), D=0.0, V0=1.0)
    with pytest.raises(ValueError, match="unknown parameter"):
        jf.averaged_bifurcation_diagram(paper, "nope", jnp.ones(3))
    with pytest.raises(TypeError):
        jf.averaging(paper.law)


def test_sliding_method_matches_closed_beyond_V0(paper):
    A = jnp.linspace(0.0, 1.5, 31)
    np.testing.assert_allclose(
        np.asarray(jf.amplitude_rate(paper, A, method="sliding")),
        np.asarray(jf.amplitude_rate(paper, A, method="closed")),
        atol=1e-13,
    )


def test_figures(tmp_path, paper):
    import jaxfric.plot as jp

    av = jf.averaging(paper)
    sm = jf.stability_map(
        paper, ("D", jnp.linspace(0, 0.1, 9)), ("alpha", jnp.linspace(0.5, 6, 8)), method="closed"
    )
    bd = jf.averaged_bifurcation_diagram(paper, "D", jnp.linspace(0.0, 0.08, 9), method="closed")
    qm = jf.quadrant_map(
        jnp.linspace(-0.2, 0.2, 11), jnp.linspace(-1, 1, 11), V0=0.5, stick_slip_radius=0.7
    )
    fm = jf.friction_plane_map(jnp.linspace(-2, 2, 11), jnp.linspace(-2, 2, 11), D=0.04, V0=0.5)
    figs = [
        jp.amplitude_rate_figure(av),
        jp.stability_map_figure(sm),
        jp.averaged_bifurcation_figure(bd),
        jp.averaged_section_figure(bd),
        jp.quadrant_map_figure(qm),
        jp.friction_plane_map_figure(fm),
        jp.friction_planes_figure(fm.planes, point=(-0.5, 0.2, 0.3)),
    ]
    for i, fig in enumerate(figs):
        path = jp.save_figure(fig, tmp_path / f"fig{i}.png")
        assert (tmp_path / f"fig{i}.png").stat().st_size > 1000, path


# ----------------------------------------------------------------------------- CLI
def test_cli_analyze_paper(capsys):
    import json

    from jaxfric.cli import main

    assert main(["analyze", "--paper", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert round(res["hopf_border"]["value"], 5) == 0.03654
    assert res["averaging"]["hopf_type"] == "subcritical"
    assert res["linear_stability"]["stable"] is True
    cyc = res["averaging"]["cycles"][0]
    assert cyc["valid"] and not cyc["stable"]
    assert abs(res["hopf_border"]["physical"]["d"] - 2 * 5000 * 0.0365405264738854) < 1e-6
    assert main(["analyze", "--paper", "--D", "0.03"]) == 0
    out = capsys.readouterr().out
    assert "unstable focus" in out and "subcritical" in out


def test_cli_analyze_toml_and_dimensionless(tmp_path, capsys):
    import json

    from jaxfric.cli import main

    cfg = tmp_path / "osc.toml"
    cfg.write_text(
        'units = "dimensionless"\n[oscillator]\nD = 0.02\nV0 = 0.5\n'
        '[law]\nname = "cubic"\nmu0 = 0.4\nk1 = -0.1\nk2 = 0.05\nk3 = 0.2\n'
    )
    assert main(["analyze", "--config", str(cfg), "--json", "--border", "k1"]) == 0
    res = json.loads(capsys.readouterr().out)
    # K1 = 2D + k1 + 2 k2 V0 + 3 k3 V0^2 = 0.04 - 0.1 + 0.05 + 0.15 = 0.14; border k1 = -0.1 - 0.14
    assert abs(res["linear_stability"]["extended_damping"] - 0.14) < 1e-14
    assert abs(res["hopf_border"]["value"] + 0.24) < 1e-12
    assert res["averaging"]["hopf_type"] == "supercritical"
    # flags override the file
    assert main(["analyze", "--config", str(cfg), "--json", "--D", "-0.0"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["dimensionless"]["D"] == 0.0


@pytest.mark.parametrize(
    "argv,match",
    [
        (["--law", "foo", "--D", "0.1", "--V0", "1"], "unknown friction law"),
        (["--D", "0.1", "--V0", "1"], "no friction law"),
        (["--paper", "--v0", "1", "--V0", "0.3"], "not both"),
        (["--law", "exponential", "--law-param", "alpha", "--D", "0.1", "--V0", "1"], "NAME=VALUE"),
        (
            ["--law", "exponential", "--law-param", "beta=1", "--D", "0.1", "--V0", "1"],
            "parameters are",
        ),
        (["--paper", "--D", "-1"], "D"),
        (["--config", "/nonexistent.toml"], "not found"),
        (
            [
                "--law",
                "cubic",
                "--law-param",
                "mu0=0.4",
                "--law-param",
                "k1=0",
                "--law-param",
                "k2=0",
                "--law-param",
                "k3=0",
                "--D",
                "0.1",
            ],
            "need",
        ),
    ],
)
def test_cli_analyze_errors(argv, match, capsys):
    from jaxfric.cli import main

    assert main(["analyze", *argv]) == 2
    err = capsys.readouterr().err
    assert "error" in err and match in err, err


@pytest.mark.slow
def test_newton_in_one_or_two_passes_identical(paper, monkeypatch):
    """Newton on the brackets in one pass with the full step budget, or in a short pass and
    then one over the rest (`_maps._ONE_PASS_POINTS`), gives the same amplitudes and slopes
    bit for bit."""
    from jaxfric._averaging import _maps

    values = jnp.linspace(0.036, 0.06, 300)
    budgets = []
    real = _maps.map_points

    def spy(fn, *args, **kwargs):
        if fn is _maps._polish_point:
            budgets.append(args[2][-1])
        return real(fn, *args, **kwargs)

    monkeypatch.setattr(_maps, "map_points", spy)

    def diagram():
        budgets.clear()
        bd = jf.averaged_bifurcation_diagram(paper, "D", values)
        return [np.asarray(x) for x in (bd.amplitudes, bd.stable)], sorted(set(budgets))

    monkeypatch.setattr(_maps, "_ONE_PASS_POINTS", 0)
    two, passes_two = diagram()
    monkeypatch.setattr(_maps, "_ONE_PASS_POINTS", 10**9)
    one, passes_one = diagram()
    assert passes_two == [4, 64] and passes_one == [64]
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a, b)
    assert np.isfinite(one[0]).sum() >= 100


@pytest.mark.slow
def test_map_chunks_on_threads_identical(paper, monkeypatch):
    """The chunks of an averaged map run at once on host threads give the values of one chunk
    after the other, bit for bit (same chunk size)."""
    from jaxfric._averaging import _common

    monkeypatch.setattr(_common, "_MAX_CHUNK", 8)
    calls = []
    real = _common._threads.map_chunks
    monkeypatch.setattr(
        _common._threads, "map_chunks", lambda f, items, n: calls.append(n) or real(f, items, n)
    )

    def values():
        sm = jf.stability_map(
            paper, ("D", jnp.linspace(0.0, 0.1, 7)), ("alpha", jnp.linspace(0.5, 6.0, 5))
        )
        return [np.asarray(x) for x in (sm.cycle_amplitude, sm.cycle_stable, sm.extended_damping)]

    monkeypatch.setenv("JAXFRIC_THREADS", "1")
    one = values()
    monkeypatch.setenv("JAXFRIC_THREADS", "3")
    for a, b in zip(one, values()):
        np.testing.assert_array_equal(a, b)
    assert 3 in calls
