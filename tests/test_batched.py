"""Batched oscillators: every public analysis function gives, for an oscillator whose
parameter fields are arrays, the values of `jax.vmap` over the batch (or of a Python loop over
its elements, for the functions that return Python-level results), or raises a clear error
naming the batched fields (the functions that take one parameter set).

The law registry comes from `jf.all_law_types()`; the reference is always the per-element
computation, never the batched code path itself.
"""

import json
import os
import subprocess
import sys
import textwrap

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


# ----------------------------------------------------------------------------- beyond averaging
# simulate, limit_cycle, stick_slip_cycle and return_map are elementwise over batched parameter
# fields (one parameter set per lane); the reference is the per-element call (a loop), or
# jax.vmap over the same function where noted.
TS = jnp.linspace(0.0, 12.0, 7)


@law_types
def test_simulate(law_type):
    osc = _batched(law_type)
    y0 = jnp.array([[0.4, 0.0], [0.1, 0.3], [-0.2, -0.4]])
    kw = dict(saveat=jf.SaveAt(ts=TS), throw=False)
    got = jf.simulate(osc, y0, 12.0, chunk_size=2, **kw)  # two chunks: the parameters follow
    assert got.ys.shape == (N, len(TS), 2)
    ref = jax.vmap(lambda o, y: jf.simulate(o, y, 12.0, **kw), in_axes=(_in_axes(osc), 0))(osc, y0)
    for field in ("ys", "modes", "n_sticks", "first_stick_time", "n_steps"):
        _close(getattr(got, field), getattr(ref, field))
    for i in range(N):
        one = jf.simulate(_element(osc, i), y0[i], 12.0, **kw)
        _close(got.ys[i], one.ys, rtol=1e-12, atol=1e-12)
        assert int(got.n_sticks[i]) == int(one.n_sticks)
    # one initial state for every parameter set broadcasts
    _close(
        jf.simulate(osc, y0[0], 12.0, **kw).ys[2],
        jf.simulate(_element(osc, 2), y0[0], 12.0, **kw).ys,
    )


def test_simulate_batch_must_broadcast_with_y0():
    osc = _batched(jf.ExponentialDecay)
    with pytest.raises(ValueError, match=r"D \(shape \(3,\)\), V0 \(shape \(3,\)\), law\.alpha"):
        jf.simulate(osc, jnp.zeros((2, 2)), 1.0)


@law_types
def test_limit_cycle(law_type):
    osc = _batched(law_type)
    guess = 0.25
    got = jf.limit_cycle(osc, guess, throw=False)
    assert got.section_amplitude.shape == (N,) and got.section_state.shape == (N, 2)
    for i in range(N):
        one = jf.limit_cycle(_element(osc, i), guess, throw=False)
        assert jf.RESULTS.name_of(got.result)[i] == jf.RESULTS.name_of(one.result)
        A = float(one.section_amplitude)
        if (
            one.result == jf.RESULTS.successful and 1e-6 < A != guess
        ):  # a cycle, not the steady state
            for field in ("section_amplitude", "period", "multiplier", "velocity_amplitude"):
                _close(getattr(got, field)[i], getattr(one, field), rtol=1e-9, atol=1e-12)


def test_limit_cycle_paper_cycles():
    # the unstable cycle of the exponential law near the Hopf border D = 0.03654 (Fig. 7):
    # three damping values, three cycles, each equal to its own call
    paper = jf.BeltOscillator.paper_example(D=0.04)
    osc = jf.BeltOscillator(D=jnp.array([0.038, 0.04, 0.042]), V0=paper.V0, law=paper.law)
    got = jf.limit_cycle(osc, 0.25)
    assert bool(jnp.all(got.result == jf.RESULTS.successful))
    A = np.asarray(got.section_amplitude)
    assert np.all(np.diff(A) > 0) and np.all(A > 0.05)  # the cycle grows away from the border
    for i, D in enumerate((0.038, 0.04, 0.042)):
        one = jf.limit_cycle(paper.replace(D=D), 0.25)
        _close(A[i], one.section_amplitude, rtol=1e-11)
        _close(got.multiplier[i], one.multiplier, rtol=1e-9)
        assert float(one.multiplier) > 1  # unstable (subcritical Hopf)
    # a batch of guesses per parameter set: shape (2, 3)
    two = jf.limit_cycle(osc, jnp.array([[0.25], [0.3]]))
    assert two.section_amplitude.shape == (2, 3)
    _close(two.section_amplitude[0], A, rtol=1e-11)


@law_types
def test_stick_slip_cycle(law_type):
    osc = _batched(law_type)
    got = jf.stick_slip_cycle(osc, throw=False)
    assert got.period.shape == (N,)
    for i in range(N):
        one = jf.stick_slip_cycle(_element(osc, i), throw=False)
        assert jf.RESULTS.name_of(got.result)[i] == jf.RESULTS.name_of(one.result)
        for field in ("period", "stick_time", "xi_min", "xi_max", "amplitude", "n_reversals"):
            _close(getattr(got, field)[i], getattr(one, field), rtol=1e-12, atol=1e-13)


@law_types
def test_return_map(law_type):
    osc = _batched(law_type)
    A = jnp.array([0.1, 0.2, 0.3])
    got = jf.return_map(osc, A, derivative=True)
    for i in range(N):
        one = jf.return_map(_element(osc, i), A[i], derivative=True)
        assert jf.RESULTS.name_of(got.result)[i] == jf.RESULTS.name_of(one.result)
        for field in ("image", "period", "derivative", "velocity_max"):
            _close(getattr(got, field)[i], getattr(one, field), rtol=1e-12, atol=1e-13)
    with pytest.raises(ValueError, match=r"return_map: the batched parameter\(s\) D .*amplitudes"):
        jf.return_map(osc, jnp.array([0.1, 0.2]))


def _single_only(osc, law_type):
    """The public functions that take one parameter set, as calls on `osc`."""
    law = LAWS[law_type]
    ts = jnp.linspace(0.0, 1.0, 11)
    return {
        "find_limit_cycles": lambda: jf.find_limit_cycles(osc, n=4),
        "find_attractors": lambda: jf.find_attractors(osc),
        "basins": lambda: jf.basins(osc, (np.zeros(2), np.zeros(2))),
        "basin_grid": lambda: jf.basin_grid(osc, (2, 2)),
        "basin_sweep": lambda: jf.basin_sweep(osc, "D", [0.01], (np.zeros(2), np.zeros(2))),
        "continue_cycles": lambda: jf.continue_cycles(osc, "D", amplitude=0.2),
        "numerical_bifurcation_diagram": lambda: jf.numerical_bifurcation_diagram(
            osc, "D", (0.01, 0.02)
        ),
        "stick_slip_branch": lambda: jf.stick_slip_branch(osc, "D", jnp.array([0.01])),
        "fit_trajectory": lambda: jf.fit_trajectory(osc, ts, jnp.zeros(11)),
        "sensitivities": lambda: jf.sensitivities(osc),
        "fit_friction": (
            None
            if isinstance(law, jf.Tabulated)
            else lambda: jf.fit_friction(osc.law, jnp.linspace(0.1, 1, 8), jnp.ones(8))
        ),
    }


@law_types
def test_single_parameter_set_functions_raise(law_type):
    osc = _batched(law_type)
    fields = ["D", "V0"] + [f"law.{n}" for n in _scalar_fields(osc.law)[-1:]]
    for name, call in _single_only(osc, law_type).items():
        if call is None:
            continue
        with pytest.raises(ValueError, match="batched parameter") as err:
            call()
        msg = str(err.value)
        assert msg.startswith(f"{name}:"), msg
        want = [f[4:] for f in fields[2:]] if name == "fit_friction" else fields
        assert all(f"{f} (shape (3,))" in msg for f in want), msg
        assert "loop" in msg or "once per" in msg, msg


@pytest.mark.slow
def test_simulate_batched_parameters_on_two_devices():
    # the parameter sets are sharded with their trajectories (a tabulated curve is replicated)
    code = textwrap.dedent(
        """
        import jax, numpy as np, jax.numpy as jnp
        jax.config.update("jax_enable_x64", True)
        import jaxfric as jf
        assert len(jax.devices()) == 2
        paper = jf.BeltOscillator.paper_example(D=0.03)
        w = jnp.linspace(0.0, 3.0, 21)
        for law in (paper.law.replace(alpha=jnp.linspace(3.0, 4.0, 5)), jf.Tabulated(w, paper.law(w))):
            osc = jf.BeltOscillator(D=jnp.linspace(0.01, 0.05, 5), V0=paper.V0, law=law)
            y0 = jnp.stack([jnp.linspace(-0.5, 0.8, 5), jnp.zeros(5)], -1)
            one = jf.simulate(osc, y0, 15.0, devices=jax.local_devices()[:1], throw=False)
            two = jf.simulate(osc, y0, 15.0, devices=jax.local_devices(), chunk_size=4, throw=False)
            np.testing.assert_allclose(np.asarray(one.y1), np.asarray(two.y1), rtol=1e-13, atol=1e-13)
            np.testing.assert_array_equal(np.asarray(one.n_sticks), np.asarray(two.n_sticks))
        print("OK")
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "OK" in r.stdout
