"""Saving and loading basin maps: one `.npz` (arrays + the JSON metadata as a string) and a
human-readable `.json` sidecar with the same metadata (strict JSON: missing values are null).
The self-describing netCDF form is `jaxfric.to_dataset` + `jaxfric.save_result`."""

from __future__ import annotations

import io
import json
import os

import numpy as np

from ._codes import label_name
from ._runner import _atomic_write_bytes, BasinMap


_FORMAT = "jaxfric-basin-map/1"


def _metadata(bm: BasinMap) -> dict:
    att = bm.attractors
    fr = bm.fractions
    se = bm.fraction_stderr
    return {
        "format": _FORMAT,
        "kind": bm.kind,
        "coordinates": bm.coordinates,
        "method": bm.method,
        "parameters": bm.parameters,
        "labels": {str(k): {"name": label_name(k), "fraction": fr[k], "stderr": se[k]} for k in fr},
        "attractors": {
            "steady_state": att.steady_state.tolist(),
            "steady_stable": bool(att.steady_stable),
            "cycles": [
                {
                    "section_amplitude": c.section_amplitude,
                    "period": c.period,
                    "multiplier": c.multiplier,
                    "stable": bool(c.stable),
                    "label": int(c.label),
                    "velocity_amplitude": c.velocity_amplitude,
                }
                for c in att.cycles
            ],
            "stick_slip": {
                "exists": bool(att.stick_slip.exists),
                "period": att.stick_slip.period,
                "stick_time": att.stick_slip.stick_time,
                "fate": int(att.stick_slip.fate),
            },
            "a_stick": att.a_stick,
        },
        "min_disturbance": bm.min_disturbance,
        "min_disturbance_exact": bm.min_disturbance_exact,
        "info": {k: v for k, v in bm.info.items()},
    }


def _strict(obj):
    """`obj` with NaN/inf as None and numpy scalars/arrays as plain Python (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    if isinstance(obj, (bool, np.bool_, str, type(None))):
        return bool(obj) if isinstance(obj, np.bool_) else obj
    a = np.asarray(obj)
    if a.ndim > 0:
        return _strict(a.tolist())
    if a.dtype.kind in "iu":
        return int(a)
    if a.dtype.kind == "b":
        return bool(a)
    x = float(a)
    return x if np.isfinite(x) else None


def save_basins(bm: BasinMap, path) -> str:
    """Write `bm` to `path` (`.npz` added if missing) plus a `.json` sidecar; atomic writes.

    The npz holds `labels`, the coordinates (`xg`, `vg` for a grid, `states` otherwise; always
    dimensionless), the orbits of the attractors (`cycle_<k>`, `stick_slip_orbit`) and
    `metadata` (the JSON text). **Returns:** the npz path.
    """
    path = os.fspath(path)
    if not path.endswith(".npz"):
        path = path + ".npz"
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    meta = json.dumps(_strict(_metadata(bm)), indent=1, allow_nan=False)
    arrays = {"labels": bm.labels, "metadata": np.array(meta)}
    if bm.kind == "grid":
        arrays["xg"], arrays["vg"] = bm.xg, bm.vg
    else:
        arrays["states"] = bm.states
    for k, c in enumerate(bm.attractors.cycles):
        arrays[f"cycle_{k}"] = c.orbit
    arrays["stick_slip_orbit"] = bm.attractors.stick_slip.orbit
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    _atomic_write_bytes(path, buf.getvalue())
    _atomic_write_bytes(path[:-4] + ".json", meta.encode())
    return path


class LoadedBasinMap:
    """A basin map read back by [`jaxfric.load_basins`][]: `labels`, `xg`, `vg`, `states`,
    `metadata` (dict), `cycle_orbits`, `stick_slip_orbit`, and `fractions` (dict)."""

    def __init__(self, arrays, meta):
        self.labels = arrays["labels"]
        self.kind = meta["kind"]
        self.xg = arrays.get("xg")
        self.vg = arrays.get("vg")
        self.states = arrays.get("states")
        self.metadata = meta
        n = len([k for k in arrays if k.startswith("cycle_")])
        self.cycle_orbits = [arrays[f"cycle_{k}"] for k in range(n)]
        self.stick_slip_orbit = arrays.get("stick_slip_orbit")

    @property
    def fractions(self) -> dict:
        """`{label: fraction of the initial states}` as stored in the metadata."""
        return {int(k): v["fraction"] for k, v in self.metadata["labels"].items()}


def load_basins(path) -> LoadedBasinMap:
    """Read a basin map written by [`jaxfric.save_basins`][]."""
    path = os.fspath(path)
    if not os.path.exists(path) and os.path.exists(path + ".npz"):
        path = path + ".npz"
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("metadata")))
    if meta.get("format") != _FORMAT:
        raise ValueError(f"{path!r} is not a jaxfric basin map (format {meta.get('format')!r})")
    return LoadedBasinMap(arrays, meta)
