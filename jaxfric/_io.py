"""Results as self-describing xarray Datasets, saved as netCDF (h5netcdf) or read back.

`to_dataset(obj)` turns a basin map, basin sweep, numerical bifurcation diagram, stability map
or friction fit into an `xarray.Dataset` with units on every variable and the provenance as
attributes: the full parameter set (`parameters`, JSON text, plus flat `D`, `V0`, `law` and
`law_<field>`), the jaxfric version, the command line, the date (UTC) and the platform.
`save_result` writes it atomically with the user's umask; `open_result` reads it back.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import shlex
import sys
import tempfile

import jax
import numpy as np

from ._basins import DIVERGED, label_name, SLIDING_CYCLE, STEADY_SLIDING, STICK_SLIP, UNRESOLVED


FORMAT = "jaxfric-result/1"


def _version() -> str:
    try:
        return importlib.metadata.version("jaxfric")
    except importlib.metadata.PackageNotFoundError:  # running from a source tree
        return "0.0.0+unknown"


def _f(x) -> float:
    return float(np.asarray(x))


def oscillator_parameters(osc) -> dict:
    """The full parameter set of `osc` (dimensionless, and physical when it has scales)."""
    law = osc.law
    out = {
        "D": _f(osc.D),
        "V0": _f(osc.V0),
        "law": type(law).__name__,
        "law_parameters": {k: _f(v) for k, v in law.parameters().items()},
    }
    sc = getattr(osc, "scales", None)
    if sc is not None:
        out["physical"] = {k: _f(v) for k, v in sc.to_dict().items()}
    return out


def provenance(*, command=None, spec=None, osc=None, kind: str) -> dict:
    """Attributes every result carries (netCDF attributes must be numbers or strings)."""
    if command is None:
        command = sys.argv
    if not isinstance(command, str):
        command = shlex.join(str(a) for a in command)
    attrs = {
        "format": FORMAT,
        "kind": kind,
        "jaxfric_version": _version(),
        "command": command,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "platform": f"{platform.platform()}; python {platform.python_version()}",
    }
    attrs["platform"] += f"; jax {jax.__version__} ({jax.default_backend()})"
    if osc is not None:
        p = oscillator_parameters(osc)
        attrs["parameters"] = json.dumps(p, allow_nan=False, default=_none_for_nan)
        attrs["D"], attrs["V0"], attrs["law"] = p["D"], p["V0"], p["law"]
        for k, v in p["law_parameters"].items():
            attrs[f"law_{k}"] = v
        for k, v in p.get("physical", {}).items():
            attrs[f"physical_{k}"] = v
    if spec is not None:
        attrs["spec"] = json.dumps(spec, allow_nan=False)
    return attrs


def _none_for_nan(x):
    return None


def _label_vars(codes):
    codes = [int(c) for c in codes]
    return codes, [label_name(c) for c in codes]


def _flag_attrs(codes, names) -> dict:
    return {
        "flag_values": np.asarray(codes, np.int8),
        "flag_meanings": " ".join(n.replace(" ", "_").replace("-", "_") for n in names),
        "long_name": "basin label (attractor reached)",
        "units": "1",
    }


def basin_map_dataset(bm, **prov):
    """Dataset of a [`jaxfric.BasinMap`][]: labels on (`xi`, `xi_dot`) for a grid or on
    `sample` with the states, fractions with standard errors, attractors."""
    import xarray as xr

    n_cyc = len(bm.attractors.stable_cycles)
    all_codes = [STEADY_SLIDING, STICK_SLIP] + [SLIDING_CYCLE + k for k in range(n_cyc)]
    all_codes += [DIVERGED, UNRESOLVED]
    codes, names = _label_vars(all_codes)
    phys = bm.coordinates == "physical"
    xu, vu = ("m", "m/s") if phys else ("1", "1")
    xl = "position x" if phys else "dimensionless position xi"
    vl = "velocity x'" if phys else "dimensionless velocity xi'"
    fa = _flag_attrs(codes, names)
    if bm.kind == "grid":
        ds = xr.Dataset(
            {"labels": (("xi", "xi_dot"), np.asarray(bm.labels, np.int8), fa)},
            coords={
                "xi": ("xi", np.asarray(bm.xg, float), {"units": xu, "long_name": xl}),
                "xi_dot": ("xi_dot", np.asarray(bm.vg, float), {"units": vu, "long_name": vl}),
            },
        )
    else:
        st = np.asarray(bm.states, float)
        ds = xr.Dataset(
            {
                "labels": (("sample",), np.asarray(bm.labels, np.int8).ravel(), fa),
                "xi": (("sample",), st[:, 0], {"units": xu, "long_name": xl}),
                "xi_dot": (("sample",), st[:, 1], {"units": vu, "long_name": vl}),
            },
            coords={"sample": np.arange(st.shape[0])},
        )
    fr, se = bm.fractions, bm.fraction_stderr
    ds["fraction"] = (
        ("label",),
        np.array([fr.get(c, 0.0) for c in codes], float),
        {"units": "1", "long_name": "fraction of the initial states"},
    )
    ds["fraction_stderr"] = (
        ("label",),
        np.array([se.get(c, np.nan) for c in codes], float),
        {"units": "1", "long_name": "standard error of the fraction (NaN for a grid)"},
    )
    ds = ds.assign_coords(label=("label", np.asarray(codes, np.int8)))
    ds["label_name"] = (("label",), np.array(names, dtype=object))
    ds["min_disturbance"] = ((), _f(bm.min_disturbance), {"units": "1"})
    ds["min_disturbance_exact"] = ((), _f(bm.min_disturbance_exact), {"units": "1"})
    att = bm.attractors
    ds["steady_state"] = (("state_component",), np.asarray(att.steady_state, float), {"units": "1"})
    cyc = att.cycles
    ds["cycle_section_amplitude"] = (
        ("cycle",),
        np.array([_f(c.section_amplitude) for c in cyc], float),
        {"units": "1"},
    )
    ds["cycle_period"] = (("cycle",), np.array([_f(c.period) for c in cyc], float), {"units": "1"})
    ds["cycle_multiplier"] = (("cycle",), np.array([_f(c.multiplier) for c in cyc], float))
    ds["cycle_stable"] = (("cycle",), np.array([bool(c.stable) for c in cyc], np.int8))
    attrs = provenance(osc=bm.osc, kind="basin_map", **prov)
    attrs.update(
        method=bm.method,
        state_coordinates=bm.coordinates,
        stick_slip_exists=int(bool(att.stick_slip.exists)),
        stick_slip_period=_f(att.stick_slip.period),
        n_states=int(np.asarray(bm.labels).size),
        dt=_f(bm.info.get("dt", np.nan)),
        max_time=_f(bm.info.get("max_time", bm.info.get("t_max", np.nan))),
    )
    ds.attrs.update(attrs)
    return ds


def basin_sweep_dataset(sw, osc=None, **prov):
    """Dataset of a [`jaxfric.BasinSweep`][]: fractions and standard errors on (parameter,
    `label`), the minimal disturbances and the averaged amplitude on the parameter."""
    import xarray as xr

    codes, names = _label_vars(sw.label_codes)
    p = sw.name
    ds = xr.Dataset(
        {
            "fraction": ((p, "label"), np.asarray(sw.fractions, float), {"units": "1"}),
            "fraction_stderr": ((p, "label"), np.asarray(sw.stderr, float), {"units": "1"}),
            "min_disturbance": ((p,), np.asarray(sw.min_disturbance, float), {"units": "1"}),
            "min_disturbance_exact": (
                (p,),
                np.asarray(sw.min_disturbance_exact, float),
                {"units": "1"},
            ),
            "averaged_amplitude": ((p,), np.asarray(sw.averaged_amplitude, float), {"units": "1"}),
            "label_name": (("label",), np.array(names, dtype=object)),
        },
        coords={
            p: (p, np.asarray(sw.values, float), {"units": "1"}),
            "label": ("label", np.asarray(codes, np.int8)),
        },
    )
    ds.attrs.update(provenance(osc=osc, kind="basin_sweep", **prov))
    ds.attrs.update(parameter=p, hopf_border=_f(sw.hopf_border))
    return ds


def bifurcation_dataset(bd, osc=None, **prov):
    """Dataset of a [`jaxfric.NumericalBifurcationDiagram`][]: the sliding-cycle branches on
    `point` (with `branch` index), the stick-slip cycle and K1 on the parameter grid."""
    import xarray as xr

    p = bd.parameter_name
    keys = (
        "section_amplitude",
        "velocity_amplitude",
        "velocity_max",
        "period",
        "multiplier",
        "stable",
        "touches_stick",
    )
    cols = {k: [] for k in ("branch", "parameter") + keys}
    for i, b in enumerate(bd.branches):
        par = np.atleast_1d(np.asarray(b.parameter, float))
        cols["branch"].append(np.full(par.shape, i, np.int32))
        cols["parameter"].append(par)
        for k in keys:
            cols[k].append(np.atleast_1d(np.asarray(getattr(b, k))))
    cat = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in cols.items()}
    data = {
        "branch": (("point",), cat["branch"].astype(np.int32)),
        f"branch_{p}": (("point",), cat["parameter"].astype(float), {"units": "1"}),
    }
    for k in keys:
        dtype = np.int8 if k in ("stable", "touches_stick") else float
        data[k] = (("point",), cat[k].astype(dtype), {"units": "1"})
    nb = len(bd.branches)
    data["hopf"] = (("branch_index",), np.array([_f(b.hopf) for b in bd.branches]).reshape(nb))
    data["grazing"] = (
        ("branch_index",),
        np.array([_f(b.grazing) for b in bd.branches]).reshape(nb),
    )
    data["stop_reason"] = (
        ("branch_index",),
        np.array([str(b.stop_reason) for b in bd.branches], dtype=object),
    )
    ss = bd.stick_slip.cycles
    grid = np.asarray(bd.parameter_grid, float)
    for name in ("exists", "period", "slip_time", "stick_time", "amplitude"):
        v = np.asarray(getattr(ss, name))
        data[f"stick_slip_{name}"] = (
            (p,),
            v.astype(np.int8) if name == "exists" else v.astype(float),
            {"units": "1"},
        )
    data["extended_damping"] = ((p,), np.asarray(bd.extended_damping, float), {"units": "1"})
    data["V0"] = ((p,), np.broadcast_to(np.asarray(bd.V0, float), grid.shape), {"units": "1"})
    ds = xr.Dataset(data, coords={p: (p, grid, {"units": "1"})})
    ds.attrs.update(provenance(osc=osc, kind="bifurcation", **prov))
    ds.attrs.update(
        parameter=p,
        linear_border=_f(bd.linear_border),
        folds=json.dumps([[_f(x) for x in b.folds] for b in bd.branches]),
        fold_amplitudes=json.dumps([[_f(x) for x in b.fold_amplitudes] for b in bd.branches]),
    )
    return ds


def stability_map_dataset(smap, osc=None, **prov):
    """Dataset of a [`jaxfric.StabilityMap`][] on (`y_name`, `x_name`)."""
    import xarray as xr

    x, y = smap.x_name, smap.y_name
    dims = (y, x)
    ds = xr.Dataset(
        {
            "extended_damping": (dims, np.asarray(smap.extended_damping, float), {"units": "1"}),
            "cycle_amplitude": (dims, np.asarray(smap.cycle_amplitude, float), {"units": "1"}),
            "cycle_stable": (dims, np.asarray(smap.cycle_stable).astype(np.int8)),
            "V0": (dims, np.broadcast_to(np.asarray(smap.V0, float), _dims_shape(smap))),
        },
        coords={
            x: (x, np.asarray(smap.x, float), {"units": "1"}),
            y: (y, np.asarray(smap.y, float), {"units": "1"}),
        },
    )
    ds.attrs.update(provenance(osc=osc, kind="stability_map", **prov))
    return ds


def _dims_shape(smap):
    return (np.asarray(smap.y).size, np.asarray(smap.x).size)


def fit_dataset(fit, w=None, mu=None, *, speed_unit="m/s", **prov):
    """Dataset of a [`jaxfric.FitResult`][]: values, standard errors, 95 % intervals and
    correlations on `parameter`; the data and residuals on `point` when `w`, `mu` are given."""
    import xarray as xr

    names = list(fit.names)
    ci = np.asarray(fit.ci95, float).reshape(len(names), 2)
    ds = xr.Dataset(
        {
            "value": (("parameter",), np.asarray(fit.values, float)),
            "stderr": (("parameter",), np.asarray(fit.stderr, float)),
            "ci95_low": (("parameter",), ci[:, 0]),
            "ci95_high": (("parameter",), ci[:, 1]),
            "correlation": (
                ("parameter", "parameter_2"),
                np.asarray(fit.correlation, float).reshape(len(names), len(names)),
            ),
        },
        coords={
            "parameter": ("parameter", np.array(names, dtype=object)),
            "parameter_2": ("parameter_2", np.array(names, dtype=object)),
        },
    )
    if w is not None and mu is not None:
        ds["w"] = (("point",), np.asarray(w, float), {"units": "m/s", "long_name": "slip speed"})
        ds["mu"] = (("point",), np.asarray(mu, float), {"units": "1", "long_name": "friction"})
        ds["residual"] = (("point",), np.asarray(fit.residuals, float), {"units": "1"})
    attrs = provenance(kind="fit", **prov)
    law = fit.law
    attrs.update(
        law=type(law).__name__,
        law_units="m/s (speeds)",
        fixed=" ".join(fit.fixed),
        rss=_f(fit.rss),
        sigma=_f(fit.sigma),
        r_squared=_f(fit.r_squared),
        aic=_f(fit.aic),
        bic=_f(fit.bic),
        dof=int(np.asarray(fit.dof)),
        n_points=int(np.asarray(fit.n_points)),
        condition_number=_f(fit.condition_number),
        success=int(bool(np.all(np.asarray(fit.success)))),
    )
    for k, v in law.parameters().items():
        attrs[f"law_{k}"] = _f(v)
    ds.attrs.update(attrs)
    return ds


def to_dataset(obj, **kwargs):
    """The `xarray.Dataset` of a jaxfric result (basin map, sweep, bifurcation diagram,
    stability map or fit); keyword arguments go to the specific converter (`osc`, `command`,
    `spec`, and `w`, `mu` for a fit)."""
    kind = type(obj).__name__
    table = {
        "BasinMap": basin_map_dataset,
        "BasinSweep": basin_sweep_dataset,
        "NumericalBifurcationDiagram": bifurcation_dataset,
        "StabilityMap": stability_map_dataset,
        "FitResult": fit_dataset,
    }
    if kind not in table:
        raise TypeError(f"to_dataset: no Dataset form for a {kind}; allowed: {sorted(table)}")
    return table[kind](obj, **kwargs)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def save_result(ds, path, *, overwrite: bool = False) -> str:
    """Write `ds` to the netCDF file `path` (engine h5netcdf) atomically; the file gets the
    permissions of the user's umask. **Returns:** the path."""
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists (pass overwrite=True to replace it)")
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_", suffix=".nc")
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="h5netcdf", invalid_netcdf=False)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def open_result(path):
    """Read a result written by jaxfric (netCDF file or zarr store) into memory as an
    `xarray.Dataset`; the JSON attributes `parameters` and `spec` stay text (use
    `json.loads`)."""
    import xarray as xr

    path = os.fspath(path)
    if not os.path.exists(path):
        raise ValueError(f"open_result: no such file or store: {path}")
    if os.path.isdir(path):
        with xr.open_zarr(path, consolidated=False) as ds:
            return ds.load()
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


def write_json(data, path, *, overwrite: bool = False) -> str:
    """Strict JSON (NaN and inf become null) written atomically with the user's umask."""
    text = dumps_json(data)
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists")
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp_", suffix=".json")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def strict(obj):
    """`obj` with NaN/inf replaced by None and numpy/jax scalars and arrays made plain."""
    if isinstance(obj, dict):
        return {str(k): strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (str, type(None))):
        return obj
    try:
        a = np.asarray(obj)
    except Exception:
        return str(obj)
    if a.dtype == object:
        return str(obj)
    if a.ndim > 0:
        return strict(a.tolist())
    if a.dtype.kind == "b":
        return bool(a)
    if a.dtype.kind in "iu":
        return int(a)
    if a.dtype.kind == "f":
        x = float(a)
        return x if np.isfinite(x) else None
    return str(obj)


def dumps_json(data, indent=1) -> str:
    return json.dumps(strict(data), indent=indent, allow_nan=False)
