"""Friction laws: closed forms, conformance, rescaling, Taylor series, bad input."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.interpolate
from helpers import all_laws_dimensionless, all_laws_physical
from jax.flatten_util import ravel_pytree

import jaxfric as jf


LAWS = all_laws_dimensionless()
PHYS = all_laws_physical()


def _to_dtype(law, dtype):
    return jax.tree.map(lambda x: jnp.asarray(x, dtype) if eqx.is_inexact_array(x) else x, law)


# ---------------------------------------------------------------- closed forms (numpy, by hand)
def test_closed_forms_against_numpy():
    w = np.linspace(0.0, 2.0, 41)
    e = jf.ExponentialDecay(0.25, 0.15, 3.6)
    np.testing.assert_allclose(e(w), 0.25 + 0.15 * np.exp(-3.6 * w), rtol=1e-14)
    r = jf.RationalDecay(0.25, 0.15, 3.6)
    np.testing.assert_allclose(r(w), 0.25 + 0.15 / (1 + 3.6 * w), rtol=1e-14)
    c = jf.Cubic(0.4, -0.5, 0.3, -0.05)
    np.testing.assert_allclose(c(w), 0.4 - 0.5 * w + 0.3 * w**2 - 0.05 * w**3, rtol=1e-13)
    p = jf.PoppStelter(0.4, 0.15, 1.2)
    np.testing.assert_allclose(
        p(w), 0.4 - 0.15 * (1.5 * w / 1.2 - 0.5 * (w / 1.2) ** 3), rtol=1e-13
    )
    s = jf.Stribeck(0.25, 0.4, 0.4, 2.0, 0.01)
    np.testing.assert_allclose(s(w), 0.25 + 0.15 * np.exp(-((w / 0.4) ** 2)) + 0.01 * w, rtol=1e-13)


def test_popp_stelter_minimum_at_vm():
    p = jf.PoppStelter(0.4, 0.15, 1.2)
    assert abs(float(p.slope(1.2))) < 1e-14
    np.testing.assert_allclose(p(1.2), 0.4 - 0.15, rtol=1e-14)
    assert float(p.slope(2.0)) > 0  # rising again beyond vm


def test_stribeck_delta_one_is_exponential():
    s = jf.Stribeck(mu_c=0.25, mu_s=0.4, v_s=0.5, delta=1.0)
    e = jf.ExponentialDecay(0.25, 0.15, 2.0)
    w = jnp.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(s(w), e(w), rtol=1e-14)


def test_tabulated_matches_scipy_pchip():
    w = np.array([0.0, 0.1, 0.3, 0.35, 0.8, 1.5, 2.0])
    mu = np.array([0.4, 0.36, 0.30, 0.31, 0.27, 0.26, 0.26])  # not monotone: a bump
    t = jf.Tabulated(w, mu)
    ref = scipy.interpolate.PchipInterpolator(w, mu)
    x = np.linspace(0.0, 2.0, 401)
    np.testing.assert_allclose(t(x), ref(x), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(t.slope(x[1:-1]), ref.derivative()(x[1:-1]), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(t(w), mu, rtol=1e-14)


def test_tabulated_monotone_data_give_monotone_curve():
    w = np.linspace(0.0, 2.0, 9)
    mu = 0.25 + 0.15 * np.exp(-3.6 * w)
    t = jf.Tabulated(w, mu)
    x = np.linspace(0.0, 2.0, 2001)
    assert np.all(np.diff(np.asarray(t(x))) <= 1e-15)


def test_tabulated_extrapolates_linearly():
    t = jf.Tabulated([0.0, 1.0, 2.0], [0.4, 0.3, 0.25])
    s = float(t.slope(2.0))
    np.testing.assert_allclose(t(3.0), 0.25 + s * 1.0, rtol=1e-14)


# ---------------------------------------------------------------- conformance
@pytest.mark.parametrize("name", list(LAWS))
def test_conformance_scalar_and_batched(name):
    law = LAWS[name]
    w = jnp.linspace(0.0, 1.5, 12)
    batched = law(w)
    assert batched.shape == (12,)
    looped = jnp.stack([law(wi) for wi in w])
    np.testing.assert_allclose(batched, looped, rtol=1e-15)
    assert law(w.reshape(3, 4)).shape == (3, 4)
    assert jnp.shape(law(0.3)) == ()


@pytest.mark.parametrize("name", list(LAWS))
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_conformance_dtype_preserved(name, dtype):
    law = _to_dtype(LAWS[name], dtype)
    w = jnp.linspace(0.0, 1.0, 5, dtype=dtype)
    assert law(w).dtype == dtype
    assert law.slope(w).dtype == dtype
    assert law.static_friction().dtype == dtype


@pytest.mark.parametrize("name", list(LAWS))
def test_conformance_jit_equals_nojit(name):
    law = LAWS[name]
    w = jnp.linspace(0.0, 1.5, 17)
    np.testing.assert_allclose(jax.jit(lambda l, x: l(x))(law, w), law(w), rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize("name", list(LAWS))
def test_conformance_parameter_gradients_over_speeds_match_central_differences(name):
    # d/dparams of sum_k mu(w_k) over speeds from the stick line w = 0 into sliding (w = 0 alone
    # is in test_strict_friction); the tabulated knot speeds fix the domain, only values vary
    law = LAWS[name]
    ws = jnp.array([0.0, 0.23, 0.57, 1.13])
    params, static = eqx.partition(law, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)
    flat = np.asarray(flat, np.float64)
    free = np.arange(flat.size // 2, flat.size) if name == "tabulated" else np.arange(flat.size)

    @jax.jit
    def total(x):
        return jnp.sum(eqx.combine(unravel(x), static)(ws))

    grad = np.asarray(jax.grad(total)(jnp.asarray(flat)))
    assert grad.shape == flat.shape
    for i in free:
        h = 1e-6 * max(1.0, abs(flat[i]))
        e = np.zeros_like(flat)
        e[i] = h
        fd = (float(total(flat + e)) - float(total(flat - e))) / (2 * h)
        assert abs(grad[i] - fd) <= 1e-6 * max(1.0, abs(fd)), (i, grad[i], fd)


@pytest.mark.parametrize("name", list(LAWS))
def test_conformance_grad_matches_finite_difference(name):
    law = LAWS[name]
    for w0 in (0.23, 0.57, 1.13):  # off the table knots (C^1 only there)
        h = 1e-6
        fd = (float(law(w0 + h)) - float(law(w0 - h))) / (2 * h)
        np.testing.assert_allclose(float(law.slope(w0)), fd, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize("name", list(PHYS))
def test_conformance_vmap_over_parameters(name):
    law = PHYS[name]
    key = law.parameter_names[0]
    factors = jnp.array([1.0, 1.01, 1.02])
    stacked = jax.vmap(lambda f: law.replace(**{key: getattr(law, key) * f}))(factors)
    out = jax.vmap(lambda l: l(jnp.asarray(0.3)))(stacked)
    assert out.shape == (3,)
    for i, f in enumerate([1.0, 1.01, 1.02]):
        single = law.replace(**{key: getattr(law, key) * f})
        np.testing.assert_allclose(out[i], single(0.3), rtol=1e-14)


@pytest.mark.parametrize("name", list(PHYS))
def test_rescaling_is_exact_and_round_trips(name):
    law = PHYS[name]
    scale = 1.8  # omega0 L of the paper's example, m/s
    nd = law.rescale(scale)
    w = jnp.linspace(0.0, 3.0, 31)
    np.testing.assert_allclose(nd(w / scale), law(w), rtol=1e-13, atol=1e-15)
    back = nd.rescale(1.0 / scale)
    np.testing.assert_allclose(back(w), law(w), rtol=1e-13, atol=1e-15)
    # slopes transform with the chain rule
    np.testing.assert_allclose(nd.slope(w / scale), scale * law.slope(w), rtol=1e-10, atol=1e-13)


# ---------------------------------------------------------------- Taylor series, eq. (30)
def test_cubic_from_exponential_matches_taylor_series():
    e = jf.ExponentialDecay(0.25, 0.15, 2.0)
    c = jf.Cubic.from_exponential(e)
    de = np.asarray(e.derivatives(0.0, order=3))
    dc = np.asarray(c.derivatives(0.0, order=3))
    np.testing.assert_allclose(dc, de, rtol=1e-14)
    np.testing.assert_allclose(
        [c.mu0, c.k1, c.k2, c.k3], [0.4, -0.3, 0.15 * 4 / 2, -0.15 * 8 / 6], rtol=1e-14
    )
    # remainder is fourth order: (e - c) / w^4 -> dmu a^4 / 24
    for w in (1e-2, 3e-3):
        rem = (float(e(w)) - float(c(w))) / w**4
        np.testing.assert_allclose(rem, 0.15 * 2.0**4 / 24, rtol=2e-2)


def test_cubic_from_exponential_rejects_other_laws():
    with pytest.raises(TypeError, match="ExponentialDecay"):
        jf.Cubic.from_exponential(jf.RationalDecay(0.25, 0.15, 2.0))


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: jf.ExponentialDecay(0.25, 0.15, -1.0), r"ExponentialDecay.alpha must be >= 0"),
        (lambda: jf.ExponentialDecay(np.nan, 0.15, 1.0), r"ExponentialDecay.mu_inf must be finite"),
        (lambda: jf.RationalDecay(0.25, np.inf, 1.0), r"RationalDecay.dmu must be finite"),
        (lambda: jf.PoppStelter(0.4, 0.1, 0.0), r"PoppStelter.vm must be > 0"),
        (lambda: jf.Stribeck(0.2, 0.4, -0.1), r"Stribeck.v_s must be > 0"),
        (lambda: jf.Stribeck(0.2, 0.4, 0.1, delta=0.0), r"Stribeck.delta must be > 0"),
        (lambda: jf.Tabulated([0.0, 0.2, 0.2], [0.4, 0.3, 0.2]), r"strictly increasing"),
        (lambda: jf.Tabulated([0.0, 0.5, 0.2], [0.4, 0.3, 0.2]), r"strictly increasing"),
        (lambda: jf.Tabulated([-0.1, 0.5], [0.4, 0.3]), r"Tabulated.w must be >= 0"),
        (lambda: jf.Tabulated([0.0, 0.5], [0.4, 0.3, 0.1]), r"same length"),
        (lambda: jf.Tabulated([0.0], [0.4]), r"at least 2"),
        (lambda: jf.Tabulated([0.0, 0.5], [0.4, np.nan]), r"Tabulated.mu must be finite"),
        (lambda: jf.law_from_name("coulombic"), r"unknown friction law"),
    ],
)
def test_bad_law_input(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_law_from_name():
    law = jf.law_from_name("exponential", mu_inf=0.25, dmu=0.15, alpha=2.0)
    assert isinstance(law, jf.ExponentialDecay)
    with pytest.raises(ValueError, match="parameters are mu0, dmu, vm"):
        jf.law_from_name("popp-stelter", mu0=0.4)


def test_construct_under_jit_skips_python_checks():
    # inside jit the values are tracers: construction must still work (checks deferred)
    out = jax.jit(lambda a: jf.ExponentialDecay(0.25, 0.15, a)(0.5))(2.0)
    np.testing.assert_allclose(out, 0.25 + 0.15 * np.exp(-1.0), rtol=1e-14)
