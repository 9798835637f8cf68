"""Batched oscillators: every public analysis of the averaging gives, for an oscillator whose
parameter fields are arrays, the values of `jax.vmap` over the batch (or of a Python loop over
its elements, for the functions that return Python-level results), or raises a clear error.

The law registry comes from `jf.all_law_types()`; the reference is always the per-element
computation, never the batched code path itself.
"""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import all_laws_dimensionless

import jaxfric as jf


LAWS = {type(law): law for law in all_laws_dimensionless().values()}
N = 3
D_BATCH = jnp.array([0.01, 0.03, 0.05])
V0_BATCH = jnp.array([0.4, 0.55, 0.7])
# Small quadrature settings keep the compilations short; they are the same on both sides.
FAST = dict(n_nodes=16)
# The quadrature maps and averaging compile long kernels: over every law in the slow suite;
# the quick suite runs them with the exponential law's closed form.


def test_registry_covers_every_law():
    assert set(jf.all_law_types()) == set(LAWS)


def _scalar_fields(law):
    return [] if isinstance(law, jf.Tabulated) else list(law.parameter_names)


def _batched(law_type, *, law_field=True):
    """D and V0 batched, and (unless the law is a tabulated curve) its first field as well."""
    law = LAWS[law_type]
    fields = _scalar_fields(law)
    if law_field and fields:
        name = fields[-1]
        value = getattr(law, name)
        law = eqx.tree_at(lambda lw: getattr(lw, name), law, value * jnp.array([0.9, 1.0, 1.1]))
    return jf.BeltOscillator(D=D_BATCH, V0=V0_BATCH, law=law)


def _in_axes(osc):
    return jax.tree.map(lambda x: 0 if jnp.shape(x) == (N,) else None, osc)


def _vmap(fn, osc):
    return jax.vmap(fn, in_axes=(_in_axes(osc),))(osc)


def _element(osc, i):
    return jax.tree.map(lambda x: x[i] if jnp.shape(x) == (N,) else x, osc)


def _close(a, b, rtol=1e-12, atol=1e-14):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=rtol, atol=atol, equal_nan=True)


law_types = pytest.mark.parametrize("law_type", jf.all_law_types(), ids=lambda t: t.__name__)


slow_law_types = pytest.mark.parametrize(
    "law_type,method",
    [
        pytest.param(jf.ExponentialDecay, "closed", id="ExponentialDecay-closed"),
        *(
            pytest.param(t, "quadrature", marks=pytest.mark.slow, id=t.__name__)
            for t in jf.all_law_types()
        ),
    ],
)


@law_types
def test_amplitude_rate(law_type):
    osc = _batched(law_type)
    A = jnp.array([0.05, 0.3, 0.8])
    got = jf.amplitude_rate(osc, A, **FAST)
    assert got.shape == (N, 3)
    _close(got, _vmap(lambda o: jf.amplitude_rate(o, A, **FAST), osc))


@law_types
def test_hopf_border(law_type):
    osc = _batched(law_type)
    for name in ("D", "V0", *_scalar_fields(osc.law)[:1]):
        got = jf.hopf_border(osc, name)
        assert got.shape == (N,)
        _close(got, _vmap(lambda o: jf.hopf_border(o, name), osc))


def test_hopf_border_issue_example():
    # The example of the issue: four damping values, the border in alpha; one scalar NaN before.
    paper = jf.BeltOscillator.paper_example(D=0.04)
    osc = jf.BeltOscillator(D=jnp.linspace(0.03, 0.049, 4), V0=paper.V0, law=paper.law)
    got = np.asarray(jf.hopf_border(osc, "alpha"))
    assert got.shape == (4,) and np.all(np.isfinite(got))
    for i, D in enumerate(np.asarray(osc.D)):
        one = jf.BeltOscillator(D=float(D), V0=paper.V0, law=paper.law)
        assert got[i] == pytest.approx(float(jf.hopf_border(one, "alpha")), rel=1e-12)
        # at the border the extended damping vanishes: 2 D = gamma alpha with gamma(alpha)
        a = got[i]
        gamma = float(paper.law.dmu) * np.exp(-a * float(paper.V0))
        assert 2 * D == pytest.approx(gamma * a, rel=1e-10)


@law_types
def test_cubic_coefficients_and_radius(law_type):
    osc = _batched(law_type)
    got = jf.cubic_coefficients(osc)
    ref = _vmap(jf.cubic_coefficients, osc)
    for a, b in zip(got, ref):
        assert a.shape == (N,)
        _close(a, b)
    _close(jf.stick_slip_radius(osc), _vmap(jf.stick_slip_radius, osc))


@law_types
def test_cycle_amplitude(law_type):
    osc = _batched(law_type)
    got = jf.cycle_amplitude(osc, 0.3, **FAST)
    assert got.shape == (N,)
    _close(got, _vmap(lambda o: jf.cycle_amplitude(o, 0.3, **FAST), osc), rtol=1e-10)


@law_types
def test_linear_stability(law_type):
    osc = _batched(law_type)
    st = osc.linear_stability()
    ref = _vmap(lambda o: o.linear_stability(), osc)
    for field in ("extended_damping", "eigenvalues", "stable", "hyperbolic", "node_focus_margin"):
        assert getattr(st, field).shape == getattr(ref, field).shape
        _close(getattr(st, field), getattr(ref, field))
    kinds = st.kind
    assert kinds.shape == (N,)
    assert list(kinds) == [_element(osc, i).linear_stability().kind for i in range(N)]


@slow_law_types
def test_averaging(law_type, method):
    osc = _batched(law_type)
    kw = dict(n_scan=60, max_cycles=3, method=method, **FAST)
    av = jf.averaging(osc, **kw)
    assert av.amplitudes.shape == (N, 3)
    for i in range(N):
        one = jf.averaging(_element(osc, i), **kw)
        for field in ("amplitudes", "slopes", "found", "n_found", "slope_at_zero"):
            _close(getattr(av, field)[i], getattr(one, field), rtol=1e-10)
        _close(av.amplitude_range[i], one.amplitude_range)
        assert av.hopf_type[i] == one.hopf_type
        assert len(av.cycles[i]) == len(one.cycles)
        for c, d in zip(av.cycles[i], one.cycles):
            _close(c.amplitude, d.amplitude, rtol=1e-10)
            assert c.validity == d.validity
    _close(
        av.rate(jnp.array([0.2, 0.4])),
        _vmap(lambda o: jf.amplitude_rate(o, jnp.array([0.2, 0.4]), method=method, **FAST), osc),
    )
    data = json.loads(json.dumps(av.to_dict(), allow_nan=False))
    assert np.shape(data["slope_at_zero"]) == np.shape(av.slope_at_zero)
    with pytest.warns(DeprecationWarning, match="to_dict"):
        av.summary()


@slow_law_types
def test_maps(law_type, method):
    osc = _batched(law_type, law_field=False)
    kw = dict(n_scan=40, method=method, **FAST)
    values = jnp.array([0.0, 0.02, 0.04, 0.06])
    # max_cycles=1 and 3 x 4 points on both maps: one chunk kernel serves both
    bd = jf.averaged_bifurcation_diagram(osc, "D", values, max_cycles=1, **kw)
    ref = _vmap(lambda o: jf.averaged_bifurcation_diagram(o, "D", values, max_cycles=1, **kw), osc)
    for field in ("amplitudes", "stable", "valid", "validity_code", "extended_damping", "V0"):
        assert getattr(bd, field).shape[:2] == (N, 4)
        _close(getattr(bd, field), getattr(ref, field), rtol=1e-10)
    x, y = ("D", jnp.array([0.0, 0.05])), ("V0", jnp.array([0.3, 0.7]))
    sm = jf.stability_map(osc, x, y, **kw)
    ref = _vmap(lambda o: jf.stability_map(o, x, y, **kw), osc)
    for field in ("extended_damping", "cycle_amplitude", "cycle_stable", "V0"):
        assert getattr(sm, field).shape == (N, 2, 2)
        _close(getattr(sm, field), getattr(ref, field), rtol=1e-10)


def test_single_values_only():
    osc = _batched(jf.ExponentialDecay)
    with pytest.raises(ValueError, match="single oscillator"):
        jf.sensitivities(osc)
    with pytest.raises(ValueError, match="V0 must be a scalar"):
        jf.quadrant_map(jnp.ones(2), jnp.ones(2), V0=V0_BATCH)
    with pytest.raises(ValueError, match="D must be a scalar"):
        jf.friction_plane_map(jnp.ones(2), jnp.ones(2), D=D_BATCH, V0=0.5)
    with pytest.raises(ValueError, match="V0 must be a scalar"):
        jf.friction_planes(D=0.01, V0=V0_BATCH)
    with pytest.raises(ValueError, match="broadcast"):
        jf.hopf_border(jf.BeltOscillator(D=jnp.ones(2) * 0.01, V0=V0_BATCH, law=LAWS[jf.Cubic]))
