"""Fewer compilations on the first answers (issue 13): the host paths compile nothing per call,
and the shortcuts taken for that give the values of the plain computation."""

import logging
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfric as jf
from jaxfric._basins._attractors import osc_constants, table_template
from jaxfric._orbits._section import plain, traced
from jaxfric._orbits._stick_slip import _stick_slip_jit, _stick_slip_lanes


class _Compiles(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.names = []

    def emit(self, record):
        msg = record.getMessage()
        if msg.startswith("Finished XLA compilation of"):
            self.names.append(msg.split()[4])


@pytest.fixture
def compiles():
    h = _Compiles()
    lg = logging.getLogger("jax")
    old_level = lg.level
    lg.addHandler(h)
    lg.setLevel(logging.DEBUG)
    with jax.log_compiles(True):
        yield h.names
    lg.removeHandler(h)
    lg.setLevel(old_level)


def test_osc_constants_are_the_methods_values():
    # one compiled kernel, the same values as the oscillator's own (eager) methods
    for osc in (
        jf.BeltOscillator(D=0.05, V0=1.5, law=jf.ExponentialDecay(0.5, 0.5, 2)),
        jf.BeltOscillator.paper_example(D=0.03),
        jf.BeltOscillator(D=0.02, V0=0.7, law=jf.Cubic(0.4, -0.3, 0.2, -0.05)),
    ):
        c = osc_constants(osc)
        assert c["xs"] == float(osc.steady_state())
        assert c["mu0"] == float(osc.mu_static)
        assert c["x_exit"] == float(osc.stick_exit_state()[0])
        assert c["k1"] == float(osc.linear_stability().extended_damping)


def test_table_template_has_the_tables_types():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    tb = jf.find_attractors(osc).tables(osc)
    tmpl = table_template(jnp.result_type(osc.D))
    assert jax.tree.structure(tb) == jax.tree.structure(tmpl)
    for a, b in zip(jax.tree.leaves(tb), jax.tree.leaves(tmpl)):
        assert (np.shape(a), np.asarray(a).dtype) == (np.shape(b), np.asarray(b).dtype)


def test_second_attractor_search_compiles_nothing(compiles):
    # another oscillator of the same law type: every kernel and host step is reused
    law = jf.ExponentialDecay(0.5, 0.5, 2.0)
    jf.find_attractors(jf.BeltOscillator(D=0.05, V0=1.5, law=law), memo=False)
    compiles.clear()
    jf.find_attractors(jf.BeltOscillator(D=0.06, V0=1.4, law=law.replace(alpha=2.5)), memo=False)
    assert compiles == []


def test_search_and_labelling_share_one_kernel(compiles):
    # the attractor search runs on the labeller: after one call for an oscillator of a law
    # type, the search and the labelling of 5000 and of 20000 states for another compile nothing
    law = jf.ExponentialDecay(0.5, 0.5, 2.0)
    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-2, 2, 20000), rng.uniform(0, 2, 20000)], -1)
    jf.basins(jf.BeltOscillator(D=0.05, V0=1.5, law=law), states[:50])
    compiles.clear()
    for D, n in ((0.055, 5000), (0.045, 20000)):
        bm = jf.basins(jf.BeltOscillator(D=D, V0=1.5, law=law), states[:n])
        assert set(np.unique(bm.labels)) <= {jf.STEADY_SLIDING, jf.STICK_SLIP}
    assert compiles == []


@pytest.mark.slow
def test_stick_slip_lanes_match_the_unpadded_kernel(compiles):
    # padding to 16 lanes (copies of the last) leaves every lane's result unchanged, and a
    # scalar oscillator and a 9-value branch share one compilation
    osc = jf.BeltOscillator.paper_example(D=0.03)
    dt, ms = traced(plain(osc), 0.05, 2000)
    for o in (osc, osc.replace(D=jnp.linspace(0.02, 0.05, 9))):
        po = plain(o)
        got = _stick_slip_lanes(po, dt, ms, "dopri8")
        ref = _stick_slip_jit(po, dt, ms, "dopri8")
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(ref)):
            assert np.shape(a) == np.shape(b)
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    compiles.clear()
    jf.stick_slip_cycle(osc.replace(D=0.035))
    jf.stick_slip_branch(osc, "D", jnp.linspace(0.02, 0.05, 11))
    assert "jit(_stick_slip_impl)" not in compiles


@pytest.mark.slow
def test_stability_map_quadrature_matches_averaging():
    # the Newton shortcut for brackets without a root leaves the map's values those of
    # `averaging` point by point (valid cycles, A < V0: there Newton converges)
    osc = jf.BeltOscillator.paper_example(D=0.04)
    D = jnp.linspace(0.0, 0.1, 5)
    alpha = jnp.linspace(1.0, 8.0, 4)
    sm = jf.stability_map(osc, ("D", D), ("alpha", alpha))
    V0 = float(osc.V0)
    n_valid = 0
    for i, a in enumerate(np.asarray(alpha)):
        for j, d in enumerate(np.asarray(D)):
            o = osc.replace(D=float(d), alpha=float(a))
            av = jf.averaging(o, amplitude_range=(1e-6 * V0, 2 * V0), n_scan=200, max_cycles=1)
            got = float(sm.cycle_amplitude[i, j])
            want = float(av.amplitudes[0])
            assert np.isnan(got) == np.isnan(want)
            if not np.isnan(want) and want < V0:
                n_valid += 1
                assert got == pytest.approx(want, rel=1e-9)
    assert n_valid >= 3


def test_kept_executable_runs_the_kernel_and_is_read_back(tmp_path, monkeypatch, compiles):
    # the executable written by the first call is read back by a later one (as by a new
    # process: the in-process table emptied) and gives the jitted kernel's values; traced
    # arguments and a cache that is off take the plain path
    from jaxfric import _aot

    monkeypatch.setattr(_aot, "_folder", lambda: tmp_path / "aot")
    monkeypatch.setattr(_aot, "_LOADED", {})

    def f(osc, x):
        return dict(y=jnp.sin(x) * osc.D + osc.steady_state(), n=jnp.sum(x > 0))

    jitted = jax.jit(f)
    osc = plain(jf.BeltOscillator.paper_example(D=0.03))
    x = jnp.linspace(-1.0, 2.0, 7)
    ref = jitted(osc, x)
    got = _aot.call("test.f", f, jitted, osc, x)
    assert len(list((tmp_path / "aot").iterdir())) == 1
    monkeypatch.setattr(_aot, "_LOADED", {})
    compiles.clear()
    again = _aot.call("test.f", f, jitted, osc, x)
    assert compiles == []
    for r in (got, again):
        assert jax.tree.structure(r) == jax.tree.structure(ref)
        for a, b in zip(jax.tree.leaves(r), jax.tree.leaves(ref)):
            assert np.asarray(a).dtype == np.asarray(b).dtype
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    traced = jax.jit(lambda x: _aot.call("test.f", f, jitted, osc, x)["y"])(x)
    np.testing.assert_array_equal(np.asarray(traced), np.asarray(ref["y"]))
    monkeypatch.setattr(_aot, "_folder", lambda: None)
    np.testing.assert_array_equal(np.asarray(_aot.call("test.f", f, jitted, osc, x)["y"]), ref["y"])


@pytest.mark.slow
def test_basins_from_kept_executables_match(tmp_path, monkeypatch):
    # the labels and the attractors of basins with the labeller (the search's kernel too) kept
    # on disk (written, then read back) are those of the plain kernel
    from jaxfric import _aot
    from jaxfric._basins import _runner

    osc = jf.BeltOscillator(D=0.05, V0=1.5, law=jf.ExponentialDecay(0.5, 0.5, 2.0))
    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-2, 2, 600), rng.uniform(0, 2, 600)], -1)
    ref = jf.basins(osc, states, progress=False)
    monkeypatch.setattr(_aot, "_folder", lambda: tmp_path / "aot")
    for _ in range(2):
        monkeypatch.setattr(_aot, "_LOADED", {})
        monkeypatch.setattr(_runner, "_WARMED", set())
        jf.clear_attractor_memo()
        bm = jf.basins(osc, states, progress=False)
        np.testing.assert_array_equal(np.asarray(bm.labels), np.asarray(ref.labels))
        np.testing.assert_array_equal(bm.attractors.interval_bounds, ref.attractors.interval_bounds)
    assert len(list((tmp_path / "aot").iterdir())) == 1  # one kernel for the search and labels


def test_executable_read_from_jax_cache_is_not_kept(tmp_path, monkeypatch):
    # an executable that JAX read back from its own cache is only used in memory (serialised
    # again it can lack compiled functions)
    from jaxfric import _aot

    monkeypatch.setattr(_aot, "_folder", lambda: tmp_path / "aot")
    monkeypatch.setattr(_aot, "_LOADED", {})
    hits = iter(range(100))
    monkeypatch.setattr(_aot, "_cache_hits", lambda: next(hits))
    f = lambda x: jnp.cos(x) + 1.0  # noqa: E731
    x = jnp.linspace(0.0, 1.0, 5)
    got = _aot.call("test.g", f, jax.jit(f), x)
    np.testing.assert_array_equal(np.asarray(got), np.asarray(jax.jit(f)(x)))
    assert not (tmp_path / "aot").exists() or not list((tmp_path / "aot").iterdir())


def test_plain_name_says_the_whole_value():
    from jaxfric import _aot
    from jaxfric._averaging._common import chunk_size

    assert _aot.plain_name("k", 0.1, (1e-6, 2.0), None, ("a", (3, True))) == (
        "'k'/0.1/(1e-06, 2.0)/None/('a', (3, True))"
    )
    # different values, different names: 1 and 1.0 and True, a string with the separator
    names = {_aot.plain_name(x) for x in (1, 1.0, True, "1", -0.0, 0.0)}
    assert len(names) == 6
    assert _aot.plain_name("a/b") != _aot.plain_name("a", "b")
    for other in (np.float64(0.5), [1, 2], (1, [2]), jnp.ones(2), object()):
        assert _aot.plain_name("k", other) is None
    assert _aot.function_name(chunk_size) == "jaxfric._averaging._common.chunk_size"
    k = 2

    # a module-level function of another module: its source is not in the keys
    namespace = {"__name__": "other"}
    exec("def outside(x):\n    return x", namespace)
    for fn in (
        lambda x: x,
        lambda x: x * k,
        np.sum,
        jnp.sin,
        jf.BeltOscillator.paper_example,
        namespace["outside"],
    ):
        assert _aot.function_name(fn) is None


@pytest.mark.slow
def test_averaging_maps_from_kept_executables_match(tmp_path, monkeypatch, compiles):
    # the chunk kernels of map_points and the single-oscillator averaging kernel, kept on disk
    # (written, then read back without compiling), give the values of the plain kernels
    from jaxfric import _aot

    osc = jf.BeltOscillator.paper_example(D=0.04)
    values = jnp.linspace(0.035, 0.06, 5)

    def run():
        abd = jf.averaged_bifurcation_diagram(osc, "D", values, n_scan=64, n_nodes=16)
        av = jf.averaging(osc, n_scan=64, n_nodes=16)
        return jax.tree.leaves((abd, av.amplitudes, av.slopes, av.cubic_coefficient))

    ref = run()
    monkeypatch.setattr(_aot, "_folder", lambda: tmp_path / "aot")
    for i in range(2):
        monkeypatch.setattr(_aot, "_LOADED", {})
        compiles.clear()
        got = run()
        if i:
            assert compiles == [], compiles
        assert len(got) == len(ref)
        for a, b in zip(got, ref):
            assert np.asarray(a).dtype == np.asarray(b).dtype
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert len(list((tmp_path / "aot").iterdir())) >= 3


def test_kept_executables_pruned_least_recently_used(tmp_path):
    """Above the size bound the oldest entries go first, down to the kept size; a read marks
    an entry as recent; other files are left alone."""
    import os

    from jaxfric import _aot

    folder = tmp_path / "aot"
    folder.mkdir()
    paths = []
    for i in range(6):
        p = folder / f"{i:02d}{_aot._SUFFIX}"
        p.write_bytes(b"x" * 100)
        os.utime(p, (1000 + i, 1000 + i))
        paths.append(p)
    other = folder / "notes.txt"
    other.write_bytes(b"y" * 10_000)
    _aot._prune(folder, max_bytes=600, keep_bytes=400)
    assert all(p.exists() for p in paths)  # at the bound: nothing removed
    _aot._touch(paths[0])  # entry 0 was just used
    (folder / f"06{_aot._SUFFIX}").write_bytes(b"x" * 100)
    _aot._prune(folder, max_bytes=600, keep_bytes=400)
    left = sorted(p.name for p in folder.glob(f"*{_aot._SUFFIX}"))
    assert left == [f"{i:02d}{_aot._SUFFIX}" for i in (0, 4, 5, 6)]
    assert other.exists()


def _copies(exe) -> int:
    """The buffer copies in the optimised program of a compiled executable."""
    return len(re.findall(r"= \S+ copy\(", exe.as_text()))


def _both_compilations(fn, *args, options=None):
    """`fn(*args)` compiled with XLA's default options and with `options` (default
    `_aot.QUICK_COMPILE`)."""
    from jaxfric import _aot

    quick = options is None
    options = dict(_aot.QUICK_COMPILE if quick else options)
    lowered = jax.jit(fn).lower(*args)
    exe_default = lowered.compile()
    exe_other = lowered.compile(compiler_options=options)
    # both sets change the compiled program (the emitters, and the copies that region analysis
    # leaves out; the vector width changes only the generated code)
    assert exe_default.as_text() != exe_other.as_text()
    assert _copies(exe_other) < _copies(exe_default)
    return jax.tree.leaves(exe_default(*args)), jax.tree.leaves(exe_other(*args))


def _assert_bitwise(default, quick):
    assert len(default) == len(quick) > 0
    for a, b in zip(default, quick):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()


def test_quick_compile_keeps_the_return_map_bit_for_bit():
    # the orbits' kernels compile with the classic fusion emitters (latency): the same values
    from jaxfric._orbits._return_map import _return_map_body

    osc = plain(jf.BeltOscillator.paper_example(D=0.04))
    A = jnp.asarray([0.05, 0.2433, 0.4, 0.6])
    dt, ms = traced(osc, 0.05, 504)
    _assert_bitwise(
        *_both_compilations(
            lambda o, a, d, m: _return_map_body(o, a, d, m, "dopri8", True), osc, A, dt, ms
        )
    )


@pytest.mark.slow
def test_quick_compile_keeps_cycles_and_averaging_bit_for_bit():
    from jaxfric._averaging._cycles import _averaging_point
    from jaxfric._orbits._continuation import _G_and_jac_body
    from jaxfric._orbits._stick_slip import _stick_slip_impl

    for D in (0.03, 0.04):
        osc = plain(jf.BeltOscillator.paper_example(D=D))
        dt, ms = traced(osc, 0.05, 8000)
        _assert_bitwise(
            *_both_compilations(lambda o, d, m: _stick_slip_impl(o, d, m, "dopri8"), osc, dt, ms)
        )
    osc = plain(jf.BeltOscillator.paper_example(D=0.04))
    dt, ms = traced(osc, 0.05, 504)
    _assert_bitwise(
        *_both_compilations(
            lambda o, p, a, d, m: _G_and_jac_body(o, "D", p, a, d, m, "dopri8"),
            osc,
            jnp.asarray(0.04),
            jnp.asarray(0.2433),
            dt,
            ms,
        )
    )
    bounds = (jnp.asarray(1e-6), jnp.asarray(2.0))
    statics = (False, "sliding", 64, None, 400, 8, True)
    _assert_bitwise(*_both_compilations(lambda o, b: _averaging_point(o, b, *statics), osc, bounds))


@pytest.mark.slow
def test_batch_compile_keeps_simulate_and_labels_bit_for_bit():
    # the batch kernels compile preferring 512-bit vectors: the same states and labels
    from jaxfric import _aot
    from jaxfric._basins._classify import AOT_OF, labeller, pad_piece
    from jaxfric._integrate._simulate import _Config, _solve_lanes
    from jaxfric._integrate._tableau import RK4

    osc = plain(jf.BeltOscillator.paper_example(D=0.03))
    rng = np.random.default_rng(3)
    xs = float(osc.steady_state())
    xi0 = jnp.asarray(xs + rng.uniform(-1.5, 1.5, 512))
    v0 = jnp.asarray(rng.uniform(-1.5, 1.5, 512))
    config = _Config("exact", RK4, 1, False, 1 << 12, "plain", 16, True, 6)
    args = (osc, xi0, v0, jnp.asarray(0.0), jnp.asarray(5.0), jnp.asarray(0.01))
    _assert_bitwise(
        *_both_compilations(
            lambda *a: _solve_lanes(*a, config),
            *args,
            jnp.asarray([5.0]),
            jnp.asarray(0.01),
            options=_aot.BATCH_COMPILE,
        )
    )
    p = jf.BeltOscillator.paper_example(D=0.04)
    tb = jf.find_attractors(p).tables(p)
    X, V = np.meshgrid(*jf.basin_grid(p, (64, 64)), indexing="ij")
    xi, v, counts = pad_piece(X.ravel(), V.ravel(), 1, np.float64)
    _, body = AOT_OF[id(labeller("fast", 256, jax.local_devices()[:1])[0])]
    _assert_bitwise(
        *_both_compilations(body, plain(p), tb, xi, v, counts, options=_aot.BATCH_COMPILE)
    )
