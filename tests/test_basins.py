"""Basins of attraction: labels against independent references, path agreement, chunking,
checkpoint/resume, output format (float64)."""

import json
import os

import jax
import numpy as np
import pytest

import jaxfric as jf
from jaxfric._basins._codes import label_name


@pytest.fixture(scope="module")
def paper04():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    return osc, jf.find_attractors(osc)


@pytest.fixture(scope="module")
def cubic_super():
    # K1 = 2D + mu'(V0) = 0.1 - 0.15 < 0, K3 = k3 > 0: supercritical, a stable sliding cycle
    law = jf.Cubic(mu0=0.4, k1=-0.9, k2=0.0, k3=1.0)
    osc = jf.BeltOscillator(D=0.05, V0=0.5, law=law)
    return osc, jf.find_attractors(osc)


def _section_states(osc, amps):
    xs = float(osc.steady_state())
    return np.stack([xs + np.asarray(amps), np.zeros(len(amps))], -1)


def test_paper_d004_inside_steady_outside_stick_slip(paper04):
    osc, att = paper04
    # independent reference: the orbits engineer's shooting (Dopri8, Newton) for the cycle
    (cyc,) = [
        c for c in jf.find_limit_cycles(osc, amplitude_range=(0.02, 0.5)) if not c.touches_stick
    ]
    A_ref = float(cyc.section_amplitude)
    assert not bool(cyc.stable)
    # averaging (THEORY eq. 18, closed form with I1) puts it near 0.24 too
    assert 0.2 < A_ref < 0.3
    r = np.linspace(0.02, 0.9, 12)
    th = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    xs = float(osc.steady_state())
    inside = np.stack(
        [
            xs + 0.6 * A_ref * np.outer(r, np.cos(th)).ravel(),
            0.6 * A_ref * np.outer(r, np.sin(th)).ravel(),
        ],
        -1,
    )
    bm = jf.basins(osc, inside, attractors=att)
    assert np.all(bm.labels == jf.STEADY_SLIDING)
    # outside the unstable cycle but below the stick line, and above the stick line
    outside = np.stack([xs + 1.3 * A_ref * np.cos(th), 1.3 * A_ref * np.sin(th)], -1)
    above = np.stack([np.linspace(-1.0, 1.0, 9), np.full(9, float(osc.V0) + 0.2)], -1)
    bm2 = jf.basins(osc, np.concatenate([outside, above]), attractors=att)
    assert np.all(bm2.labels == jf.STICK_SLIP)
    assert att.stick_slip.exists


def test_paper_d004_boundary_on_section_at_shooting_amplitude(paper04):
    osc, att = paper04
    (cyc,) = [
        c for c in jf.find_limit_cycles(osc, amplitude_range=(0.02, 0.5)) if not c.touches_stick
    ]
    A_ref = float(cyc.section_amplitude)
    amps = np.linspace(0.05, 0.45, 201)  # resolution 0.002
    bm = jf.basins(osc, _section_states(osc, amps), attractors=att)
    lab = bm.labels
    assert set(np.unique(lab)) == {jf.STEADY_SLIDING, jf.STICK_SLIP}
    k = int(np.argmax(lab != jf.STEADY_SLIDING))
    assert np.all(lab[:k] == jf.STEADY_SLIDING) and np.all(lab[k:] == jf.STICK_SLIP)
    assert amps[k - 1] <= A_ref <= amps[k]
    # the cycle found by the basin code's own return map agrees with shooting to RK4 accuracy
    assert abs(att.cycles[0].section_amplitude - A_ref) < 1e-6


def test_paper_d003_everything_stick_slip():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    assert not bool(osc.linear_stability().stable)
    bm = jf.basins(osc, jf.basin_grid(osc, (24, 24)))
    assert np.all(bm.labels == jf.STICK_SLIP)
    assert bm.fractions == {jf.STICK_SLIP: 1.0}
    assert bm.attractors.stick_slip.exists
    # the stick-slip period of the orbits engineer's stick_slip_cycle (independent code)
    ss = jf.stick_slip_cycle(osc)
    assert bool(ss.exists)
    assert abs(float(ss.period) - bm.attractors.stick_slip.period) < 1e-3


def test_supercritical_cubic_inside_goes_to_stable_cycle(cubic_super):
    osc, att = cubic_super
    st = osc.linear_stability()
    assert float(st.extended_damping) < 0  # unstable steady state
    cycles = [
        c for c in jf.find_limit_cycles(osc, amplitude_range=(0.02, 0.45)) if not c.touches_stick
    ]
    assert len(cycles) == 1 and bool(cycles[0].stable)
    A_ref = float(cycles[0].section_amplitude)
    (mine,) = att.cycles
    assert mine.stable and mine.label == jf.SLIDING_CYCLE
    assert abs(mine.section_amplitude - A_ref) < 1e-6
    xs = float(osc.steady_state())
    th = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    r = np.array([0.05, 0.3, 0.6, 0.9, 1.2, 1.5])[:, None]
    pts = np.stack([(xs + A_ref * r * np.cos(th)).ravel(), (A_ref * r * np.sin(th)).ravel()], -1)
    bm = jf.basins(osc, pts, attractors=att)
    assert np.all(bm.labels == jf.SLIDING_CYCLE)


@pytest.mark.parametrize("case", ["paper04", "cubic_super"])
def test_fast_equals_brute_force_on_grid(case, request):
    osc, att = request.getfixturevalue(case)
    g = jf.basin_grid(osc, (20, 20))
    fast = jf.basins(osc, g, method="fast", attractors=att)
    brute = jf.basins(osc, g, method="brute")
    assert np.array_equal(fast.labels, brute.labels)
    assert not np.any(fast.labels == jf.UNRESOLVED)
    assert sum(fast.fractions.values()) == pytest.approx(1.0, abs=1e-12)
    if case == "paper04":
        assert set(np.unique(fast.labels)) == {jf.STEADY_SLIDING, jf.STICK_SLIP}


def test_fractions_samples_and_stderr(paper04):
    osc, att = paper04
    s = jf.UniformSamples(n=400, x_range=(0.0, 0.55), v_range=(-0.3, 0.3), key=jax.random.key(3))
    bm = jf.basins(osc, s, attractors=att)
    fr = bm.fractions
    assert sum(fr.values()) == pytest.approx(1.0, abs=1e-12)
    p = fr[jf.STEADY_SLIDING]
    assert 0 < p < 1
    assert bm.fraction_stderr[jf.STEADY_SLIDING] == pytest.approx(np.sqrt(p * (1 - p) / 400))
    # the sample set does not depend on the chunking
    bm2 = jf.basins(osc, s, attractors=att, chunk_size=70)
    assert np.array_equal(bm.states, bm2.states) and np.array_equal(bm.labels, bm2.labels)
    # reference for the steady fraction: a state goes to steady sliding iff it lies inside the
    # unstable cycle orbit (planar flow); point-in-polygon against the traced cycle
    from matplotlib.path import Path

    inside = Path(att.cycles[0].orbit).contains_points(bm.states)
    assert np.array_equal(inside, bm.labels == jf.STEADY_SLIDING)


def test_chunked_and_resumed_identical(paper04, tmp_path):
    osc, att = paper04
    g = jf.basin_grid(osc, (20, 20))
    whole = jf.basins(osc, g, attractors=att)
    chunked = jf.basins(osc, g, attractors=att, chunk_size=70)
    assert np.array_equal(whole.labels, chunked.labels)
    ck = tmp_path / "ck"
    first = jf.basins(osc, g, attractors=att, chunk_size=70, checkpoint=ck)
    assert first.info["chunks_computed"] == list(range(6)) and first.info["chunks_loaded"] == []
    # delete two chunks of the zarr store: a resumed run recomputes exactly those
    os.remove(ck / "labels" / "c" / "2")
    os.remove(ck / "labels" / "c" / "5")
    again = jf.basins(osc, g, attractors=att, chunk_size=70, checkpoint=ck)
    assert again.info["chunks_computed"] == [2, 5]
    assert again.info["chunks_loaded"] == [0, 1, 3, 4]
    assert np.array_equal(again.labels, whole.labels)
    manifest = json.loads((ck / "zarr.json").read_text())["attributes"]
    assert manifest["n_chunks"] == 6
    # other parameters, grid or chunking -> clear error
    with pytest.raises(ValueError, match="different basin computation"):
        jf.basins(osc.replace(D=0.041), g, chunk_size=70, checkpoint=ck)
    with pytest.raises(ValueError, match="chunk_size"):
        jf.basins(osc, g, attractors=att, chunk_size=71, checkpoint=ck)


def test_physical_coordinates_same_labels(paper04):
    osc, att = paper04
    xg, vg = jf.basin_grid(osc, (12, 12))
    sc = osc.scales
    nd = jf.basins(osc, (xg, vg), attractors=att)
    ph = jf.basins(
        osc, (xg * float(sc.L), vg * float(sc.velocity)), coordinates="physical", attractors=att
    )
    np.testing.assert_allclose(ph.xg, xg, rtol=1e-14)
    assert np.array_equal(nd.labels, ph.labels)


def test_save_load_roundtrip(paper04, tmp_path):
    osc, att = paper04
    bm = jf.basins(osc, jf.basin_grid(osc, (12, 12)), attractors=att)
    p = jf.save_basins(bm, tmp_path / "map")
    assert p.endswith(".npz") and os.path.exists(tmp_path / "map.json")
    back = jf.load_basins(p)
    assert np.array_equal(back.labels, bm.labels)
    assert np.array_equal(back.xg, bm.xg) and np.array_equal(back.vg, bm.vg)
    assert back.metadata["parameters"]["D"] == pytest.approx(0.04)
    assert back.fractions == pytest.approx(bm.fractions)
    assert len(back.cycle_orbits) == 1


def test_label_codes_and_names():
    assert jf.UNRESOLVED == -1
    codes = {jf.STEADY_SLIDING, jf.STICK_SLIP, jf.DIVERGED, jf.SLIDING_CYCLE, jf.UNRESOLVED}
    assert len(codes) == 5
    assert label_name(jf.SLIDING_CYCLE + 1) == "sliding cycle 1"


def test_bad_inputs(paper04):
    osc, att = paper04
    g = jf.basin_grid(osc, (4, 4))
    with pytest.raises(ValueError, match="method"):
        jf.basins(osc, g, method="magic")
    with pytest.raises(ValueError, match="dt"):
        jf.basins(osc, g, dt=-1.0)
    with pytest.raises(ValueError, match="chunk_size"):
        jf.basins(osc, g, chunk_size=0)
    with pytest.raises(ValueError, match="grid_or_samples"):
        jf.basins(osc, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="coordinates"):
        jf.basins(osc, g, coordinates="polar")
    with pytest.raises(ValueError, match="x_range"):
        jf.UniformSamples(n=10, x_range=(1.0, 0.0), v_range=(0.0, 1.0))
    no_scales = jf.BeltOscillator(D=0.04, V0=0.5, law=jf.ExponentialDecay(0.25, 0.15, 3.6))
    with pytest.raises(ValueError, match="physical"):
        jf.basins(no_scales, g, coordinates="physical")


def test_pieces_on_threads_identical(paper04, monkeypatch):
    """A chunk labelled in pieces at once on host threads gives the labels of one piece."""
    from jaxfric._basins import _runner

    osc, att = paper04
    g = jf.basin_grid(osc, (23, 19))
    monkeypatch.setenv("JAXFRIC_THREADS", "1")
    whole = jf.basins(osc, g, attractors=att)
    monkeypatch.setattr(_runner, "_PIECE_MIN", 16)
    for threads in ("2", "3"):
        monkeypatch.setenv("JAXFRIC_THREADS", threads)
        got = jf.basins(osc, g, attractors=att, chunk_size=200)
        assert np.array_equal(got.labels, whole.labels)
    # smaller padded pieces (more of them per chunk, each mostly padding)
    monkeypatch.setattr(_runner, "PIECE", 64)
    got = jf.basins(osc, g, attractors=att, chunk_size=200)
    assert np.array_equal(got.labels, whole.labels)
