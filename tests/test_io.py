"""Result files: xarray Datasets of every result kind, netCDF round trips with units and
provenance attributes, strict JSON, umask, and the zarr checkpoint store of `jaxfric.basins`
(read by plain `xarray.open_zarr`; an interrupted and resumed map equals an uninterrupted one).
"""

import json
import math
import os

import jax
import numpy as np
import pytest
import xarray as xr

import jaxfric as jf
from jaxfric import _io


@pytest.fixture(scope="module")
def belt():
    law = jf.ExponentialDecay(mu_inf=0.5, dmu=0.5, alpha=2.0)
    osc = jf.BeltOscillator(D=0.05, V0=1.5, law=law)
    return osc, jf.find_attractors(osc)


GRID = (np.linspace(-2.0, 2.0, 10), np.linspace(0.0, 2.0, 8))


def test_basin_map_netcdf_round_trip_with_units_and_provenance(belt, tmp_path):
    osc, att = belt
    bm = jf.basins(osc, GRID, attractors=att)
    ds = jf.to_dataset(bm, command=["jaxfric", "basins", "--preset", "belt"])
    path = jf.save_result(ds, tmp_path / "map.nc")
    with xr.open_dataset(path, engine="h5netcdf") as back:
        np.testing.assert_array_equal(back["labels"].values, bm.labels)
        assert back["labels"].dims == ("xi", "xi_dot")
        np.testing.assert_array_equal(back["xi_dot"].values, GRID[1])
        assert back["xi"].attrs["units"] == "1" and back["fraction"].attrs["units"] == "1"
        assert back.attrs["command"] == "jaxfric basins --preset belt"
        assert back.attrs["jaxfric_version"] == jf.__version__
        assert back.attrs["format"] == _io.FORMAT
        for key in ("created", "platform", "parameters"):
            assert back.attrs[key]
        p = json.loads(back.attrs["parameters"])
        assert p == {
            "D": 0.05,
            "V0": 1.5,
            "law": "ExponentialDecay",
            "law_parameters": {"mu_inf": 0.5, "dmu": 0.5, "alpha": 2.0},
        }
        # fractions: label counts over the grid
        for code, f in zip(back["label"].values, back["fraction"].values):
            assert f == np.mean(bm.labels == code)
        assert list(back["labels"].attrs["flag_values"]) == list(back["label"].values)
    with pytest.raises(FileExistsError):
        jf.save_result(ds, path)


def test_sampled_map_has_states_and_binomial_standard_errors(belt, tmp_path):
    osc, att = belt
    s = jf.UniformSamples(n=60, x_range=(-2, 2), v_range=(0, 2), key=jax.random.key(1))
    bm = jf.basins(osc, s, attractors=att)
    back = jf.open_result(jf.save_result(jf.to_dataset(bm), tmp_path / "s.nc"))
    assert back["labels"].dims == ("sample",)
    np.testing.assert_array_equal(back["xi"].values, s.states(0, 60)[:, 0])
    for code in (jf.STEADY_SLIDING, jf.STICK_SLIP):
        p = float(np.mean(bm.labels == code))
        se = float(back["fraction_stderr"].sel(label=code))
        assert se == pytest.approx(math.sqrt(p * (1 - p) / 60), rel=1e-12)


def test_stability_map_and_fit_datasets():
    law = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)
    osc = jf.BeltOscillator(D=0.04, V0=0.5, law=law)
    D = np.linspace(0.0, 0.1, 5)
    a = np.linspace(1.0, 4.0, 3)
    ds = jf.to_dataset(jf.stability_map(osc, ("D", D), ("alpha", a)), osc=osc)
    assert ds["extended_damping"].dims == ("alpha", "D")
    # f = 2 D - alpha dmu exp(-alpha V0) (closed form of the exponential law)
    f = 2 * D[None, :] - a[:, None] * 0.15 * np.exp(-a[:, None] * 0.5)
    np.testing.assert_allclose(ds["extended_damping"].values, f, rtol=1e-12, atol=1e-15)
    w = np.linspace(0.0, 2.0, 20)
    mu = 0.25 + 0.15 * np.exp(-2.0 * w) + 0.001 * np.cos(5 * w)
    fit = jf.fit_friction("exponential", w, mu)
    fd = jf.to_dataset(fit, w=w, mu=mu)
    assert list(fd["parameter"].values) == ["mu_inf", "dmu", "alpha"]
    np.testing.assert_allclose(fd["residual"].values, np.asarray(fit.residuals))
    np.testing.assert_allclose(fd["ci95_high"] - fd["value"], fd["value"] - fd["ci95_low"])
    assert fd.attrs["n_points"] == 20 and fd["w"].attrs["units"] == "m/s"
    with pytest.raises(TypeError, match="no Dataset form"):
        jf.to_dataset(osc)


def test_strict_json_has_null_for_missing_values(tmp_path):
    data = {
        "a": float("nan"),
        "b": [np.inf, 1.0, np.float32(2.5)],
        "c": np.array([1, 2]),
        "d": np.bool_(True),
    }
    text = _io.dumps_json(data)
    assert json.loads(text) == {"a": None, "b": [None, 1.0, 2.5], "c": [1, 2], "d": True}
    old = os.umask(0o027)
    try:
        p = _io.write_json(data, tmp_path / "x.json")
        assert os.stat(p).st_mode & 0o777 == 0o640
    finally:
        os.umask(old)


def test_checkpoint_is_a_zarr_store_read_by_plain_xarray(belt, tmp_path):
    osc, att = belt
    ck = tmp_path / "ck.zarr"
    bm = jf.basins(osc, GRID, attractors=att, chunk_size=16, checkpoint=ck)
    ds = xr.open_zarr(ck, consolidated=False)
    assert ds["labels"].dims == ("state",)
    # the store's chunks are the computation's chunks; dask reads them lazily
    assert ds["labels"].encoding["chunks"] == (16,)
    np.testing.assert_array_equal(ds["labels"].values.reshape(bm.labels.shape), bm.labels)
    assert ds.attrs["n_chunks"] == 5 and ds.attrs["format"].startswith("jaxfric-basins-checkpoint")
    assert os.stat(ck / "labels" / "c" / "0").st_mode & 0o777 == 0o666 & ~_umask()
    back = jf.open_result(ck)
    np.testing.assert_array_equal(back["labels"].values, bm.labels.ravel())


def _umask():
    m = os.umask(0)
    os.umask(m)
    return m


def test_interrupted_and_resumed_map_equals_an_uninterrupted_one(belt, tmp_path):
    osc, att = belt
    whole = jf.basins(osc, GRID, attractors=att)
    ck = tmp_path / "ck"

    class Killed(Exception):
        pass

    def kill_after_two(i, labels):
        if i == 2:
            raise Killed  # the process dies after writing chunk 2

    with pytest.raises(Killed):
        jf.basins(osc, GRID, attractors=att, chunk_size=16, checkpoint=ck, on_chunk=kill_after_two)
    part = xr.open_zarr(ck, consolidated=False)["labels"].values
    assert np.all(part[:48] != -128) and np.all(part[48:] == -128)  # chunks 0-2 only
    again = jf.basins(osc, GRID, attractors=att, chunk_size=16, checkpoint=ck)
    assert again.info["chunks_loaded"] == [0, 1, 2]
    assert again.info["chunks_computed"] == [3, 4]
    np.testing.assert_array_equal(again.labels, whole.labels)
    # a damaged chunk is recomputed, not trusted
    (ck / "labels" / "c" / "1").write_bytes(b"garbage")
    third = jf.basins(osc, GRID, attractors=att, chunk_size=16, checkpoint=ck)
    assert third.info["chunks_computed"] == [1]
    np.testing.assert_array_equal(third.labels, whole.labels)


def test_a_non_checkpoint_folder_is_refused(belt, tmp_path):
    osc, att = belt
    d = tmp_path / "old"
    d.mkdir()
    (d / "chunk_000000.npy").write_bytes(b"x")
    with pytest.raises(ValueError, match="not a jaxfric checkpoint store"):
        jf.basins(osc, GRID, attractors=att, checkpoint=d)


def test_open_result_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        jf.open_result(tmp_path / "nope.nc")


def test_save_basins_sidecar_is_strict_json(belt, tmp_path):
    osc, att = belt
    bm = jf.basins(osc, GRID, attractors=att)
    p = jf.save_basins(bm, tmp_path / "map")
    text = (tmp_path / "map.json").read_text()
    meta = json.loads(text, parse_constant=lambda c: pytest.fail(f"invalid JSON constant {c}"))
    # a grid has no standard error: null
    assert meta["labels"][str(jf.STICK_SLIP)]["stderr"] is None
    assert jf.load_basins(p).fractions[jf.STICK_SLIP] == bm.fractions[jf.STICK_SLIP]
