"""The oscillator: the paper's numbers, scaling, steady state, linear stability, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import all_laws_dimensionless, all_laws_physical

import jaxfric as jf


# ---------------------------------------------------------------- the paper's example (sec. 3.3)
def test_paper_numbers_from_physical_parameters():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    sc = osc.scales
    np.testing.assert_allclose(sc.L, 3.6e-4, rtol=1e-14)  # L = N / c = 9000 / 25e6
    np.testing.assert_allclose(sc.omega0, 5000.0, rtol=1e-14)
    np.testing.assert_allclose(osc.law.alpha, 3.6, rtol=1e-14)  # alpha = a omega0 L
    np.testing.assert_allclose(osc.V0, 0.5556, atol=5e-5)  # V0 = v0 / (omega0 L)
    gamma = osc.law.dmu * jnp.exp(-osc.law.alpha * osc.V0)
    np.testing.assert_allclose(gamma, 0.0203, atol=5e-5)
    np.testing.assert_allclose(osc.D, 0.04, rtol=1e-14)  # D = d / (2 m omega0)
    # the stability border D = gamma alpha / 2 = 0.03654 (the paper's value)
    border = float(gamma * osc.law.alpha / 2)
    np.testing.assert_allclose(border, 0.03654, atol=5e-6)
    assert jf.BeltOscillator.paper_example(D=border * (1 + 1e-6)).linear_stability().stable
    assert not jf.BeltOscillator.paper_example(D=border * (1 - 1e-6)).linear_stability().stable
    assert jf.BeltOscillator.paper_example(D=0.03654 + 1e-5).linear_stability().stable
    assert not jf.BeltOscillator.paper_example(D=0.03654 - 1e-5).linear_stability().stable


def test_extended_damping_physical_form():
    # d + N mu'(v0) > 0 (eq. 8) is the same criterion as 2D + mu'(V0) > 0 in dimensionless form
    law = jf.ExponentialDecay(0.25, 0.15, 2.0)
    for d in (300.0, 365.0, 366.0, 500.0):
        osc = jf.BeltOscillator.from_physical(m=1.0, c=25e6, d=d, N=9000.0, v0=1.0, law=law)
        phys = d + 9000.0 * float(law.slope(1.0))
        k1 = float(osc.linear_stability().extended_damping)
        # K1 = (d + N mu'(v0)) / (m omega0)
        np.testing.assert_allclose(k1, phys / 5000.0, rtol=1e-9, atol=1e-15)
        assert bool(osc.linear_stability().stable) == (phys > 0)


def test_steady_state_is_an_equilibrium():
    for law in all_laws_dimensionless().values():
        osc = jf.BeltOscillator(D=0.05, V0=0.5, law=law)
        f = osc.vector_field(0.0, osc.equilibrium())
        np.testing.assert_allclose(f, 0.0, atol=1e-15)
        np.testing.assert_allclose(osc.steady_state(), law(0.5), rtol=1e-15)


# ---------------------------------------------------------------- linear stability vs jacfwd
@pytest.mark.parametrize("name", list(all_laws_dimensionless()))
@pytest.mark.parametrize("D, V0", [(0.0, 0.3), (0.03, 0.5556), (0.2, 0.7), (1.5, 0.4)])
def test_linear_stability_matches_jacobian_eigenvalues(name, D, V0):
    law = all_laws_dimensionless()[name]
    osc = jf.BeltOscillator(D=D, V0=V0, law=law)
    J = jax.jacfwd(osc.sliding_vector_field)(osc.equilibrium())
    ev_ref = np.sort_complex(np.linalg.eigvals(np.asarray(J)))
    st = osc.linear_stability()
    ev = np.sort_complex(np.asarray(st.eigenvalues))
    np.testing.assert_allclose(ev, ev_ref, rtol=1e-10, atol=1e-12)
    assert bool(st.stable) == bool(np.all(ev_ref.real < 0))
    np.testing.assert_allclose(
        st.extended_damping, -np.trace(np.asarray(J)), rtol=1e-10, atol=1e-15
    )


def test_fixed_point_kinds_and_fig9_borders():
    # K1 = 2D + mu'(V0); focus for |K1| < 2, node for |K1| > 2 (cond. 1 and 4 of Fig. 9)
    law = jf.ExponentialDecay(0.25, 0.15, 3.6)
    slope = float(law.slope(0.5556))

    def kind(K1):
        return jf.BeltOscillator(D=(K1 - slope) / 2, V0=0.5556, law=law).linear_stability().kind

    assert kind(0.5) == "stable focus"
    assert kind(2.5) == "stable node"
    # unstable kinds need negative extended damping: use a steep law with D = 0
    steep = jf.ExponentialDecay(0.25, 2.0, 12.0)
    st = jf.BeltOscillator(D=0.0, V0=0.05, law=steep).linear_stability()
    k1 = float(st.extended_damping)
    assert k1 < -2 and st.kind == "unstable node"
    st = jf.BeltOscillator(D=0.0, V0=0.5556, law=law).linear_stability()
    assert -2 < float(st.extended_damping) < 0 and st.kind == "unstable focus"
    # at the border the eigenvalues sit on the imaginary axis (not hyperbolic)
    st = jf.BeltOscillator(D=-slope / 2, V0=0.5556, law=law).linear_stability()
    assert abs(float(st.extended_damping)) < 1e-15
    np.testing.assert_allclose(np.sort(np.asarray(st.eigenvalues).imag), [-1.0, 1.0], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(st.eigenvalues).real, 0.0, atol=1e-15)
    st0 = jf.LinearStability(
        extended_damping=jnp.array(0.0),
        eigenvalues=jnp.array([1j, -1j]),
        stable=jnp.array(False),
        hyperbolic=jnp.array(False),
        node_focus_margin=jnp.array(-4.0),
    )
    assert st0.kind == "center"


# ---------------------------------------------------------------- units
def test_physical_conversions_round_trip():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    y = jnp.array([[0.3, 0.1], [-0.2, 0.55]])
    phys = osc.to_physical_state(y)
    np.testing.assert_allclose(phys[:, 0], y[:, 0] * 3.6e-4, rtol=1e-14)
    np.testing.assert_allclose(phys[:, 1], y[:, 1] * 1.8, rtol=1e-14)
    np.testing.assert_allclose(osc.from_physical_state(phys), y, rtol=1e-14)
    np.testing.assert_allclose(osc.to_physical_time(5000.0), 1.0, rtol=1e-14)
    np.testing.assert_allclose(osc.from_physical_time(osc.to_physical_time(7.5)), 7.5, rtol=1e-14)
    # the belt speed converts to the physical belt speed
    np.testing.assert_allclose(osc.to_physical_state(jnp.array([0.0, osc.V0]))[1], 1.0, rtol=1e-14)


@pytest.mark.parametrize("name", list(all_laws_physical()))
def test_from_physical_rescales_every_law(name):
    law = all_laws_physical()[name]
    osc = jf.BeltOscillator.from_physical(m=2.0, c=8e6, d=100.0, N=5000.0, v0=0.8, law=law)
    v = float(osc.scales.velocity)
    np.testing.assert_allclose(v, np.sqrt(8e6 / 2.0) * 5000.0 / 8e6, rtol=1e-14)
    w = jnp.linspace(0.0, 2.0, 9)
    np.testing.assert_allclose(osc.law(w / v), law(w), rtol=1e-13)
    np.testing.assert_allclose(osc.V0, 0.8 / v, rtol=1e-14)
    np.testing.assert_allclose(osc.steady_state(), law(0.8), rtol=1e-13)


def test_no_scales_conversion_error():
    osc = jf.BeltOscillator(D=0.04, V0=0.5, law=jf.ExponentialDecay(0.25, 0.15, 3.6))
    with pytest.raises(ValueError, match="from_physical"):
        osc.to_physical_state(jnp.zeros(2))


def test_replace_and_parameter():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    o2 = osc.replace(D=0.05, alpha=4.0)
    assert float(o2.D) == 0.05 and float(o2.law.alpha) == 4.0 and o2.scales is None
    assert float(o2.parameter("alpha")) == 4.0
    with pytest.raises(ValueError, match="unknown parameter"):
        osc.replace(beta=1.0)


def test_stick_exit_state():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    xe, ve = np.asarray(osc.stick_exit_state())
    np.testing.assert_allclose(xe, 0.4 - 2 * 0.03 * float(osc.V0), rtol=1e-14)
    np.testing.assert_allclose(ve, osc.V0, rtol=1e-15)
    assert bool(osc.can_stick(xe)) and not bool(osc.can_stick(xe + 1e-9))


def test_oscillator_is_a_pytree_for_grad_and_vmap():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    g = jax.grad(lambda o: o.linear_stability().extended_damping)(osc)
    np.testing.assert_allclose(g.D, 2.0, rtol=1e-14)
    Ds = jnp.array([0.03, 0.04, 0.05])
    k1 = jax.vmap(lambda D: osc.replace(D=D).linear_stability().extended_damping)(Ds)
    np.testing.assert_allclose(k1, 2 * Ds + osc.friction_slope(), rtol=1e-14)


# ---------------------------------------------------------------- bad input
LAW = jf.ExponentialDecay(0.25, 0.15, 2.0)
GOOD = dict(m=1.0, c=25e6, d=400.0, N=9000.0, v0=1.0, law=LAW)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(m=0.0), r"^m must be > 0"),
        (dict(m=-1.0), r"^m must be > 0"),
        (dict(c=0.0), r"^c must be > 0"),
        (dict(N=-5.0), r"^N must be > 0"),
        (dict(v0=0.0), r"^v0 must be > 0"),
        (dict(d=-1.0), r"^d \(viscous damping\) must be >= 0"),
        (dict(m=np.nan), r"^m must be finite"),
        (dict(c=np.inf), r"^c must be finite"),
        (dict(law=jf.Cubic(0.2, -1.0, 0.0, 0.0)), r"friction coefficient must be >= 0"),
        (dict(law="exponential"), r"friction law"),
    ],
)
def test_bad_physical_input(change, match):
    kw = dict(GOOD, **change)
    with pytest.raises((ValueError, TypeError), match=match):
        jf.BeltOscillator.from_physical(**kw)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(D=-0.01, V0=0.5), r"D \(damping ratio\) must be >= 0"),
        (dict(D=np.nan, V0=0.5), r"D \(damping ratio\) must be finite"),
        (dict(D=0.04, V0=0.0), r"V0 \(dimensionless belt speed\) must be > 0"),
        (dict(D=0.04, V0=-0.5), r"V0 \(dimensionless belt speed\) must be > 0"),
    ],
)
def test_bad_dimensionless_input(kw, match):
    with pytest.raises(ValueError, match=match):
        jf.BeltOscillator(law=jf.ExponentialDecay(0.25, 0.15, 3.6), **kw)


def test_negative_law_on_range_rejected():
    # Cubic truncation of the paper's law is negative beyond w ~ 0.72: fine at V0 = 0.5556,
    # rejected when the belt speed puts it in the range used
    cub = jf.Cubic.from_exponential(jf.ExponentialDecay(0.25, 0.15, 3.6))
    jf.BeltOscillator(D=0.04, V0=0.5556, law=cub)
    with pytest.raises(ValueError, match=r"friction coefficient must be >= 0 on the range used"):
        jf.BeltOscillator(D=0.04, V0=1.5, law=cub)


def test_check_state():
    from jaxfric._oscillator import check_state

    with pytest.raises(ValueError, match=r"y0 must have shape \(\.\.\., 2\)"):
        check_state(jnp.zeros(3))
    with pytest.raises(ValueError, match="y0 must be finite"):
        check_state(jnp.array([0.0, np.nan]))


def test_scales_to_dict_is_plain_floats_of_the_closed_forms():
    osc = jf.BeltOscillator.from_physical(
        m=2.0, c=8e6, d=300.0, N=4000.0, v0=0.5, law=jf.ExponentialDecay(0.25, 0.15, 2.0)
    )
    s = osc.scales.to_dict()
    assert all(type(v) is float for v in s.values())
    assert s["omega0"] == pytest.approx(2000.0, rel=1e-15)
    assert s["L"] == pytest.approx(5e-4, rel=1e-15)
    assert s["velocity_scale"] == pytest.approx(1.0, rel=1e-15)
    assert (s["m"], s["c"], s["d"], s["N"], s["v0"]) == (2.0, 8e6, 300.0, 4000.0, 0.5)
