"""Result codes as enumerations, reprs with values, summary() text and to_dict() data, the
deprecated spellings, and forward/reverse derivatives through `simulate` with the defaults."""

import json
import re
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import jaxfric as jf


ENUMS = {
    "RESULTS": (jf.RESULTS, None),
    "BASIN_LABELS": (
        jf.BASIN_LABELS,
        {
            "unresolved": jf.UNRESOLVED,
            "steady_sliding": jf.STEADY_SLIDING,
            "stick_slip": jf.STICK_SLIP,
            "diverged": jf.DIVERGED,
            "sliding_cycle": jf.SLIDING_CYCLE,
        },
    ),
    "MODE": (
        jf.MODE,
        {"slip_backward": jf.SLIP_BACKWARD, "stick": jf.STICK, "slip_forward": jf.SLIP_FORWARD},
    ),
    "CYCLE_VALIDITY": (
        jf.CYCLE_VALIDITY,
        {
            "valid": jf.VALID,
            "touches_stick": jf.TOUCHES_STICK,
            "outside_stick_slip": jf.OUTSIDE_STICK_SLIP,
        },
    ),
    "PORTRAIT": (
        jf.PORTRAIT,
        {
            "unstable_node": jf.UNSTABLE_NODE,
            "unstable_focus": jf.UNSTABLE_FOCUS,
            "center": jf.CENTER,
            "stable_focus": jf.STABLE_FOCUS,
            "stable_node": jf.STABLE_NODE,
        },
    ),
    "QUADRANT": (jf.QUADRANT, {"S_X": jf.S_X, "S_U": jf.S_U, "U_S": jf.U_S, "U_X": jf.U_X}),
}


def _json(obj):
    """`obj.to_dict()` survives a strict JSON round trip (no NaN, no numpy types)."""
    d = obj.to_dict()
    assert isinstance(d, dict)
    return json.loads(json.dumps(d, allow_nan=False))


# ----------------------------------------------------------------------------- enumerations
@pytest.mark.parametrize("name", sorted(ENUMS))
def test_enumeration_items_messages_and_codes(name):
    enum, codes = ENUMS[name]
    names = enum.names()
    assert len(names) == len(enum) and len(set(names)) == len(names)
    for n in names:
        item = getattr(enum, n)
        assert enum.name_of(item) == n
        assert enum.message_of(item) == enum[item]
        assert enum.from_code(enum.code(item)) == item
        if n != "successful":
            assert enum[item], f"{name}.{n} has no message"
        assert f"`{n}`" in enum.__doc__
    if codes is not None:
        # the integer codes of the label arrays are the library's module constants
        assert {n: enum.code(getattr(enum, n)) for n in names} == codes
        arr = np.asarray(list(codes.values()), np.int8)
        assert enum.name_of(arr) == list(codes)
    with pytest.raises(ValueError, match=name):
        enum.from_code(-7)


def test_results_extends_optimistix_and_promotes():
    R = jf.RESULTS
    for n in ("successful", "max_steps_reached", "nonfinite", "no_return", "decayed"):
        assert n in R.names()
    assert set(optx.RESULTS._name_to_item) <= set(R.names())
    assert bool(R.promote(optx.RESULTS.nonfinite) == R.nonfinite)
    assert R.code(optx.RESULTS.nonfinite) == R.code(R.nonfinite)
    # batched items, under jit too
    item = jax.jit(R.from_code)(jnp.array([R.code(R.successful), R.code(R.no_return)]))
    np.testing.assert_array_equal(item == R.successful, [True, False])
    assert R.name_of(item) == ["successful", "no_return"]


def test_basin_labels_map_every_sliding_cycle():
    labels = np.array([jf.SLIDING_CYCLE, jf.SLIDING_CYCLE + 3, jf.UNRESOLVED], np.int8)
    assert jf.BASIN_LABELS.name_of(labels) == ["sliding_cycle", "sliding_cycle", "unresolved"]
    np.testing.assert_array_equal(
        jf.BASIN_LABELS.from_code(labels) == jf.BASIN_LABELS.sliding_cycle, [True, True, False]
    )


def test_deprecated_spellings_warn():
    with pytest.warns(DeprecationWarning, match="RESULTS.successful"):
        assert jf.RESULTS.success is jf.RESULTS.successful
    with pytest.warns(DeprecationWarning, match="jaxfric.RESULTS"):
        assert jf.ORBIT_RESULTS is jf.RESULTS
    osc = jf.BeltOscillator.from_physical(
        m=2.0, c=25e6, d=400.0, N=9000.0, v0=1.0, law=jf.ExponentialDecay(0.5, 0.2, 1.0)
    )
    with pytest.warns(DeprecationWarning, match="to_dict"):
        old = osc.scales.summary()
    assert old == osc.scales.to_dict()
    assert old["omega0"] == pytest.approx(np.sqrt(25e6 / 2.0), rel=1e-14)


# ----------------------------------------------------------------------------- result types
@pytest.fixture(scope="module")
def osc():
    return jf.BeltOscillator.paper_example(D=0.03)


def test_solution_codes_repr_summary_dict(osc):
    y0 = jnp.array([[0.3, 0.0], [10.0, 3.0]])
    sol = jf.simulate(osc, y0, 40.0, dt=0.01, max_steps=64, throw=False)
    assert isinstance(sol.result, jf.RESULTS)
    np.testing.assert_array_equal(sol.success, [False, False])
    assert jf.RESULTS.name_of(sol.result) == ["max_steps_reached"] * 2
    text = repr(sol)
    assert "f64[" not in text and "max_steps_reached" in text
    assert f"{float(sol.y1[0, 0]):.6g}" in text
    d = _json(sol)
    assert d["result"] == ["max_steps_reached"] * 2
    np.testing.assert_allclose(d["y1"], np.asarray(sol.y1), rtol=0, atol=0)
    s = sol.summary()
    assert isinstance(s, str) and s.startswith("Solution") and "max_steps_reached" in s
    # a non-finite state is reported, and inf first-stick times become null in JSON
    bad = jf.simulate(
        osc, jnp.array([[10.0, 3.0]]), 9000.0, dt=3.0, switch="smooth", eps=0.1, throw=False
    )
    assert jf.RESULTS.name_of(bad.result) == ["nonfinite"]
    assert not bool(bad.success[0])
    assert _json(bad)["result"] == ["nonfinite"]


def test_orbit_results_are_items_with_values(osc):
    rm = jf.return_map(osc, jnp.array([0.1, 0.2]))
    assert isinstance(rm.result, jf.RESULTS)
    np.testing.assert_array_equal(rm.valid, [True, True])
    assert f"image=[{float(rm.image[0]):.6g}" in repr(rm).replace(" ,", ",")
    assert _json(rm)["result"] == ["successful", "successful"]
    ss = jf.stick_slip_cycle(osc)
    assert bool(ss.result == jf.RESULTS.successful) and bool(ss.exists)
    assert "result=RESULTS.successful" in repr(ss)
    d = _json(ss)
    assert d["period"] == pytest.approx(float(ss.period), rel=1e-15)
    assert "StickSlipCycle" in ss.summary() and f"{float(ss.period):.6g}" in ss.summary()
    st = osc.linear_stability()
    assert isinstance(st.portrait, jf.PORTRAIT)
    # K1 = 2D + mu'(V0) is in (-2, 0) for the paper's example at D = 0.03
    assert -2 < float(st.extended_damping) < 0
    assert jf.PORTRAIT.name_of(st.portrait) == "unstable_focus" and st.kind == "unstable focus"
    assert "eigenvalues" in _json(st) and isinstance(st.summary(), str)


def test_batched_linear_stability_kind_and_portrait():
    # a steep law, so that K1 = 2D + mu'(V0) reaches every portrait with D >= 0
    law = jf.ExponentialDecay(0.25, 2.0, 12.0)
    slope = float(law.slope(0.05))
    assert slope < -2.5
    K1 = np.array([-2.5, -0.5, 0.5, 2.5])
    osc = jf.BeltOscillator(D=jnp.asarray((K1 - slope) / 2), V0=0.05, law=law)
    st = osc.linear_stability()
    np.testing.assert_allclose(st.extended_damping, K1, rtol=1e-12)
    expect = ["unstable_node", "unstable_focus", "stable_focus", "stable_node"]
    assert jf.PORTRAIT.name_of(st.portrait) == expect
    assert list(st.kind) == [e.replace("_", " ") for e in expect]


# ----------------------------------------------------------------------------- derivatives
def _central(f, x, h=1e-6):
    cols = [(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.shape[0])]
    return np.stack(cols, -1)


@pytest.mark.parametrize("y0", [(0.3, 0.1), (0.1, 0.9)], ids=["slip", "stick-slip"])
def test_jacfwd_and_jacrev_through_simulate_with_defaults(osc, y0):
    y0 = jnp.asarray(y0)

    def f(y):
        return jf.simulate(osc, y, 12.0, dt=0.01).y1

    sol = jf.simulate(osc, y0, 12.0, dt=0.01)
    assert bool(sol.success)
    if y0[1] > osc.V0:
        assert int(sol.n_sticks) >= 1  # the derivative goes through stick/slip events
    Jf = np.asarray(jax.jacfwd(f)(y0))
    Jr = np.asarray(jax.jacrev(f)(y0))
    Jc = _central(f, y0)
    np.testing.assert_allclose(Jf, Jc, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(Jr, Jc, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(Jf, Jr, rtol=1e-10, atol=1e-12)


def test_jacfwd_through_simulate_in_the_parameters(osc):
    y0 = jnp.array([0.3, 0.1])

    def f(D):
        return jf.simulate(jf.BeltOscillator(D=D, V0=osc.V0, law=osc.law), y0, 10.0).y1

    D = jnp.asarray(0.03)
    d_fwd = np.asarray(jax.jacfwd(f)(D))
    d_rev = np.asarray(jax.jacrev(f)(D))
    h = 1e-6
    d_fd = (np.asarray(f(D + h)) - np.asarray(f(D - h))) / (2 * h)
    np.testing.assert_allclose(d_fwd, d_fd, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(d_rev, d_fd, rtol=1e-5, atol=1e-7)


def test_orbit_branches_and_diagram_to_dict(osc):
    ssb = jf.stick_slip_branch(osc, "D", jnp.array([0.03, 0.035]))
    assert isinstance(ssb.cycles.result, jf.RESULTS)
    d = _json(ssb)
    assert d["parameter_name"] == "D" and d["cycles"]["result"] == ["successful"] * 2
    np.testing.assert_allclose(d["cycles"]["period"], np.asarray(ssb.cycles.period), rtol=0)
    # at D = 0.04 steady sliding is stable inside an unstable sliding cycle (the paper's case)
    cyc = jf.find_limit_cycles(jf.BeltOscillator.paper_example(D=0.04), (0.05, 0.5), n=16)
    assert cyc and all(bool(c.result == jf.RESULTS.successful) for c in cyc)
    c = cyc[0]
    assert _json(c)["multiplier"] == pytest.approx(float(c.multiplier), rel=1e-15)
    assert f"multiplier={float(c.multiplier):.6g}" in repr(c)
    # a branch and a diagram assembled from these pieces: NaN (no Hopf point) becomes null
    one = lambda x: jnp.atleast_1d(jnp.asarray(x))  # noqa: E731
    br = jf.CycleBranch(
        parameter_name="D",
        parameter=one(0.03),
        section_amplitude=one(c.section_amplitude),
        velocity_amplitude=one(c.velocity_amplitude),
        velocity_max=one(c.velocity_max),
        period=one(c.period),
        multiplier=one(c.multiplier),
        stable=one(c.stable),
        touches_stick=one(c.touches_stick),
        hopf=jnp.asarray(jnp.nan),
        folds=(),
        grazing=jnp.asarray(jnp.nan),
        grazing_amplitude=jnp.asarray(jnp.nan),
        stop_reason="range",
    )
    db = _json(br)
    assert db["hopf"] is None and db["stop_reason"] == "range"
    assert "CycleBranch" in br.summary() and "f64[" not in repr(br)
    bd = jf.NumericalBifurcationDiagram(
        parameter_name="D",
        branches=(br,),
        stick_slip=ssb,
        parameter_grid=ssb.parameter,
        averaged=None,
        linear_border=jnp.asarray(jnp.nan),
        extended_damping=2 * ssb.parameter + osc.friction_slope(),
        V0=jnp.full(2, osc.V0),
    )
    dd = _json(bd)
    assert dd["linear_border"] is None and len(dd["branches"]) == 1
    assert isinstance(bd.summary(), str) and "f64[" not in repr(bd)


def test_basin_results_to_dict(osc):
    att = jf.find_attractors(osc)
    da = _json(att)
    assert da["stick_slip"]["result"] == "successful"
    assert "Attractors" in att.summary()
    bm = jf.basins(osc, jf.basin_grid(osc, (4, 4)), attractors=att)
    db = _json(bm)
    np.testing.assert_array_equal(db["labels"], np.asarray(bm.labels))
    assert set(jf.BASIN_LABELS.name_of(bm.labels)[0]) <= set(jf.BASIN_LABELS.names())
    assert "basin map" in bm.summary() and "i8[" not in repr(bm)
    sw = jf.basin_sweep(osc, "D", [0.03, 0.032], jf.basin_grid(osc, (3, 3)))
    ds = _json(sw)
    assert ds["name"] == "D" and np.shape(ds["fractions"]) == (2, len(sw.label_codes))
    assert isinstance(sw.summary(), str) and "f64[" not in repr(sw)


def test_averaging_results_codes_and_to_dict():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    av = jf.averaging(osc)
    d = _json(av)
    assert d["slope_at_zero"] == pytest.approx(float(av.slope_at_zero), rel=1e-15)
    assert [c["validity"] for c in d["cycles"]] == [
        jf.CYCLE_VALIDITY.name_of(c.validity) for c in av.cycles
    ]
    # the exponential law at D = 0.04: the unstable cycle inside B1, the stable one beyond it
    assert [c["validity"] for c in d["cycles"]] == ["valid", "touches_stick"]
    for c in av.cycles:
        # the validity code is a CYCLE_VALIDITY code: valid exactly when A2 < V0 (cond. 3)
        name = jf.CYCLE_VALIDITY.name_of(c.validity_code)
        assert (name == "valid") == bool(float(c.amplitude) < float(osc.V0))
        assert _json(c)["validity_code"] == int(c.validity_code)
    assert "f64[" not in repr(av)
    with pytest.warns(DeprecationWarning, match="to_dict"):
        old = av.summary()
    assert json.loads(json.dumps(old, allow_nan=False)) == d
    K = jf.cubic_coefficients(osc)
    assert _json(K)["K1"] == pytest.approx(float(K.K1), rel=1e-15)
    bd = jf.averaged_bifurcation_diagram(osc, "D", jnp.array([0.02, 0.04]))
    assert jf.PORTRAIT.name_of(bd.portrait_code) == [
        jf.PORTRAIT.name_of(jf.PORTRAIT.code(osc.replace(D=D).linear_stability().portrait))
        for D in (0.02, 0.04)
    ]
    _json(bd)
    q = jf.quadrant_map(jnp.array([0.5, -0.5]), jnp.array([-1.0, 1.0]), V0=osc.V0)
    # rows K3, columns K1 (Fig. 12): K1 > 0 > K3: S/U, K1 < 0 < K3: U/S, K1 K3 > 0: no cycle
    assert jf.QUADRANT.name_of(q.code) == [["S_U", "U_X"], ["S_X", "U_S"]]
    assert jf.QUADRANT.message_of(jf.S_U).startswith("S/U:")
    assert _json(q)["code"] == [[jf.S_U, jf.U_X], [jf.S_X, jf.U_S]]
    assert isinstance(q.summary(), str) and "f64[" not in repr(q)


# --------------------------------------------------------------------------- throw=
# throw= as in simulate: None warns when an element failed, True raises with the outcome's
# message, False is silent; the outcome stays in .result in every mode.
_PAPER = jf.BeltOscillator.paper_example(D=0.04)
_W = jnp.linspace(0.05, 1.5, 12)


def _trajectory_data():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    ts = jnp.linspace(0.2, 4.0, 20)
    y0 = jnp.array([float(osc.steady_state()) + 0.3, 0.0])
    kw = dict(switch="smooth", eps=1e-3, dt=0.02)
    sol = jf.simulate(osc, y0, 4.0, saveat=jf.SaveAt(ts=ts), throw=False, **kw)
    return osc, ts, np.asarray(sol.ys[:, 0]), y0, kw


def _fit_trajectory(max_steps, throw):
    osc, ts, xi, y0, kw = _trajectory_data()
    # start off the truth in D only: one free parameter, a few Gauss-Newton steps
    return jf.fit_trajectory(
        osc.replace(D=0.035), ts, xi, y0=y0, params=("D",), max_steps=max_steps, throw=throw, **kw
    )


THROW_CASES = {
    # name: (failing call, successful call, the failure's item, its RESULTS-like enumeration)
    "limit_cycle": (
        lambda throw: jf.limit_cycle(_PAPER, 0.25, max_time=1.0, throw=throw),  # no return in 1
        lambda throw: jf.limit_cycle(_PAPER, 0.25, throw=throw),
        jf.RESULTS.no_return,
    ),
    "stick_slip_cycle": (
        lambda throw: jf.stick_slip_cycle(_PAPER.replace(D=0.02), max_time=1.0, throw=throw),
        lambda throw: jf.stick_slip_cycle(_PAPER.replace(D=0.02), throw=throw),
        jf.RESULTS.no_return,
    ),
    "fit_friction": (
        lambda throw: jf.fit_friction(
            "exponential", _W, _PAPER.law(_W) + 0.01 * jnp.sin(7 * _W), max_steps=2, throw=throw
        ),
        lambda throw: jf.fit_friction("exponential", _W, _PAPER.law(_W), throw=throw),
        jf.FIT_RESULTS.nonlinear_max_steps_reached,
    ),
    "fit_trajectory": (
        lambda throw: _fit_trajectory(1, throw),
        lambda throw: _fit_trajectory(50, throw),
        jf.FIT_RESULTS.nonlinear_max_steps_reached,
    ),
}


@pytest.mark.parametrize("name", list(THROW_CASES))
def test_throw_modes(name):
    fail, succeed, item = THROW_CASES[name]
    enum = item._enumeration
    message = enum[item].rstrip(".")
    with pytest.warns(RuntimeWarning, match=rf"^{name}: 1 \w+\(s\) failed .*{enum.name_of(item)}"):
        got = fail(None)
    assert got.result == item
    with pytest.raises(RuntimeError, match=re.escape(message[:40])):
        fail(True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fail(False).result == item
        # a successful call is silent in every mode
        for throw in (None, True, False):
            ok = succeed(throw)
            assert bool(np.all(np.asarray(ok.result == enum.successful)))


def test_throw_decayed_stick_slip_is_an_outcome():
    # above the Hopf border the exit orbit decays to steady sliding: the cycle does not exist,
    # which is an answer, not a failure
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ss = jf.stick_slip_cycle(_PAPER.replace(D=0.2), throw=True)
    assert ss.result == jf.RESULTS.decayed and not bool(ss.exists)


def test_throw_must_be_a_bool():
    with pytest.raises(TypeError, match="throw must be True, False or None"):
        jf.limit_cycle(_PAPER, 0.25, throw="yes")
