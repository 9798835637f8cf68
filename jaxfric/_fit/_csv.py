r"""Reading a measured friction curve $\mu(w)$ from a CSV file with units."""

from __future__ import annotations

import csv
import math
import os
import re

import numpy as np


__all__ = ["load_friction_csv"]


_UNIT_FACTORS = {"m/s": 1.0, "mm/s": 1e-3}
_V_NAMES = ("v", "w", "speed", "velocity", "vrel", "v_rel", "sliding_speed", "relative_speed")
_MU_NAMES = ("mu", "cof", "friction", "friction_coefficient", "coefficient", "mu_mean")


def _split_header(name: str) -> tuple[str, str | None]:
    """`"v [mm/s]"` -> `("v", "mm/s")`; `"mu"` -> `("mu", None)`."""
    m = re.match(r"^\s*(.*?)\s*(?:\[\s*([^\]]*?)\s*\]|\(\s*([^)]*?)\s*\))\s*$", name)
    if m:
        return m.group(1), (m.group(2) if m.group(2) is not None else m.group(3))
    return name.strip(), None


def _norm_unit(u: str) -> str:
    u2 = u.strip().lower().replace(" ", "").replace("·", "").replace("^-1", "/s")
    aliases = {"m/s": "m/s", "ms-1": "m/s", "mps": "m/s", "mm/s": "mm/s", "mms-1": "mm/s"}
    return aliases.get(u2.replace("m/s/s", "m/s"), u2)


def load_friction_csv(
    path: str | os.PathLike,
    *,
    w_column: str | None = None,
    mu_column: str | None = None,
    units: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Read a measured friction curve $\mu(w)$ from a CSV file with a header row.

    Columns are found by name: the speed column is `w_column` or the first column named like
    `v`, `w`, `speed`, `velocity` (case-insensitive), the friction column `mu_column` or one
    named `mu`, `cof`, `friction`, `coefficient`. The speed unit is written in the header,
    `v [mm/s]` or `v (m/s)`, or given by `units`; `m/s` and `mm/s` are understood, and speeds
    are returned in m/s. Lines starting with `#` are comments; the delimiter (comma, semicolon,
    tab) is detected.

    **Arguments:**

    - `path`: the CSV file.
    - `w_column`, `mu_column`: column names (with or without the bracketed unit).
    - `units`: `"m/s"` or `"mm/s"`: the speed unit when the header does not state it (if both
      are given they must agree).

    **Returns:** `(w, mu)`: float64 NumPy arrays, speeds in m/s, in file order.

    **Raises:** `ValueError` for a missing file or column, no unit, an unknown unit,
    non-numeric or non-finite values (naming the line), negative speeds, or fewer than 2 rows.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    with open(path, newline="", encoding="utf-8-sig") as f:
        raw = f.read()
    lines = [(i + 1, ln) for i, ln in enumerate(raw.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: the file is empty (need a header row and data rows)")
    try:
        dialect = csv.Sniffer().sniff(lines[0][1], delimiters=",;\t")
        delim = dialect.delimiter
    except csv.Error:
        delim = ","
    rows = list(csv.reader([ln for _, ln in lines], delimiter=delim))
    header = [h.strip() for h in rows[0]]
    parsed = [_split_header(h) for h in header]
    keys = [p[0].lower() for p in parsed]

    def find(col, candidates, what):
        if col is not None:
            want = _split_header(col)[0].lower()
            if want in keys:
                return keys.index(want)
            raise ValueError(f"{path}: no column {col!r} ({what}); the header has columns {header}")
        for cand in candidates:
            if cand in keys:
                return keys.index(cand)
        for i, k in enumerate(keys):
            if any(k.startswith(c) for c in candidates):
                return i
        raise ValueError(
            f"{path}: no {what} column found; the header has columns {header}; name one "
            f"{' / '.join(candidates[:4])} or pass the column name"
        )

    iw = find(w_column, _V_NAMES, "velocity")
    imu = find(mu_column, _MU_NAMES, "friction coefficient")
    if iw == imu:
        raise ValueError(f"{path}: velocity and friction columns are the same ({header[iw]!r})")
    head_unit = parsed[iw][1]
    if head_unit is not None:
        head_unit = _norm_unit(head_unit)
        if head_unit not in _UNIT_FACTORS:
            raise ValueError(
                f"{path}: unknown speed unit {parsed[iw][1]!r} in column {header[iw]!r}; "
                "use m/s or mm/s"
            )
    flag_unit = None
    if units is not None:
        flag_unit = _norm_unit(units)
        if flag_unit not in _UNIT_FACTORS:
            raise ValueError(f"units must be 'm/s' or 'mm/s', got {units!r}")
    if head_unit and flag_unit and head_unit != flag_unit:
        raise ValueError(
            f"{path}: column {header[iw]!r} states {head_unit} but units={units!r} was given"
        )
    unit = head_unit or flag_unit
    if unit is None:
        raise ValueError(
            f"{path}: the speed unit is not stated; write it in the header (e.g. 'v [mm/s]') "
            "or pass units='m/s' / 'mm/s' (--units)"
        )
    w_list, mu_list = [], []
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        if len(row) <= max(iw, imu):
            raise ValueError(
                f"{path}, line {lineno}: expected {len(header)} columns, got {len(row)}"
            )
        vals = []
        for idx in (iw, imu):
            s = row[idx].strip()
            try:
                x = float(s)
            except ValueError:
                raise ValueError(
                    f"{path}, line {lineno}: non-numeric value {s!r} in column {header[idx]!r}"
                ) from None
            if not math.isfinite(x):
                raise ValueError(
                    f"{path}, line {lineno}: non-finite value {s!r} in column {header[idx]!r}"
                )
            vals.append(x)
        if vals[0] < 0:
            raise ValueError(
                f"{path}, line {lineno}: negative speed {vals[0]:g} in column {header[iw]!r}; "
                "relative sliding speeds must be >= 0"
            )
        w_list.append(vals[0])
        mu_list.append(vals[1])
    if len(w_list) < 2:
        raise ValueError(f"{path}: need at least 2 data rows, got {len(w_list)}")
    return np.asarray(w_list) * _UNIT_FACTORS[unit], np.asarray(mu_list)
