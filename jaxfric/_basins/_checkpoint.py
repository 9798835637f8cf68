"""Checkpoint store of [`jaxfric.basins`][]: one zarr group per computation.

The group holds a 1-D `labels` array over the state index (grid states in C order), chunked
exactly as the computation is chunked, with fill value -128 (never a label) for chunks not
labelled yet; the group attributes hold the manifest (format, hash of the inputs, the inputs,
number of chunks). A resumed or multi-process run fills the same store (every process writes
only its own chunks), and `xarray.open_zarr(folder)` reads it lazily.
"""

from __future__ import annotations

import json
import os

import numpy as np


FORMAT = "jaxfric-basins-checkpoint/2"
_FILL = -128
_OPEN: dict = {}


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def honour_umask(path) -> None:
    """Give a file made by `tempfile.mkstemp` (mode 0600) the permissions a plain `open` would."""
    os.chmod(path, 0o666 & ~_umask())


def prepare(folder, manifest: dict) -> None:
    """Create the store for `manifest`, or check that an existing one belongs to it."""
    import zarr

    folder = os.fspath(folder)
    _OPEN.pop(os.path.abspath(folder), None)
    n = int(manifest["inputs"]["n_states"])
    size = int(manifest["inputs"]["chunk_size"])
    if os.path.isdir(folder) and os.listdir(folder):
        if not os.path.exists(os.path.join(folder, "zarr.json")):
            raise ValueError(
                f"checkpoint {folder!r} is not empty and not a jaxfric checkpoint store "
                "(a zarr group); use another checkpoint directory"
            )
        g = zarr.open_group(folder, mode="r")
        old = dict(g.attrs)
        if old.get("format") != FORMAT or old.get("hash") != manifest["hash"]:
            diff = [
                k
                for k in manifest["inputs"]
                if old.get("inputs", {}).get(k) != manifest["inputs"][k]
            ]
            raise ValueError(
                f"checkpoint {folder!r} belongs to a different basin computation "
                f"(differs in: {', '.join(diff) or 'format'}); use another checkpoint "
                "directory or delete this one"
            )
        return
    g = zarr.open_group(folder, mode="a")
    g.create_array(
        "labels",
        shape=(n,),
        chunks=(size,),
        dtype="int8",
        fill_value=_FILL,
        dimension_names=["state"],
        attributes={"long_name": "basin label of each initial state (-128: not labelled yet)"},
        overwrite=True,
    )
    # the manifest last: a store with attributes is complete
    g.attrs.update(json.loads(json.dumps(manifest)))


def _labels(folder):
    import zarr

    key = os.path.abspath(folder)
    arr = _OPEN.get(key)
    if arr is None:
        arr = zarr.open_array(os.path.join(folder, "labels"), mode="r+")
        _OPEN[key] = arr
    return arr


def load_chunk(folder, i: int, size: int):
    """Labels of chunk `i` (`size` states) if it is complete in the store, else None."""
    if not os.path.exists(os.path.join(folder, "labels", "c", str(i))):
        return None
    try:
        arr = _labels(folder)
        a = i * arr.chunks[0]
        got = np.asarray(arr[a : a + size])
    except Exception:  # a damaged chunk is recomputed
        _OPEN.pop(os.path.abspath(folder), None)
        return None
    if got.shape != (size,) or np.any(got == _FILL):
        return None
    return got


def log_path(folder, process: int) -> str:
    """Text file listing the chunks process `process` labelled (inside the array's folder, so
    that zarr does not take it for a member of the group)."""
    return os.path.join(folder, "labels", f"computed_p{process}.log")


def save_chunk(folder, i: int, labels) -> None:
    """Write the labels of chunk `i` into the store."""
    arr = _labels(folder)
    a = i * arr.chunks[0]
    arr[a : a + len(labels)] = np.asarray(labels, np.int8)
