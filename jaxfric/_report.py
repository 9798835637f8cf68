"""Readable reprs, text summaries and plain-data dicts shared by every result Module.

`ResultModule` gives a result type `repr` with values (not `f64[]`), `summary()` (text) and
`to_dict()` (JSON-ready data: arrays as nested lists, non-finite floats as `None`, enumeration
items by name, friction laws as `{"law": name, **parameters}`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import equinox as eqx
import jax
import numpy as np

from ._enum import is_item
from ._friction import AbstractFrictionLaw


__all__ = ["ResultModule", "summary_text", "to_data", "values_repr"]


def _float(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _item_names(x) -> Any:
    enum = x._enumeration
    if isinstance(x._value, jax.core.Tracer):
        return "traced"
    if hasattr(enum, "name_of"):
        return enum.name_of(x)
    return enum[x]


def to_data(x: Any) -> Any:
    """`x` as plain Python data (JSON-ready with `json.dumps(allow_nan=False)`): arrays as
    numbers / bools or nested lists (NaN and inf as `None`), enumeration items by name, friction
    laws as `{"law": name, **parameters}`, Modules as dicts of their fields, tuples as lists."""
    if is_item(x):
        return _item_names(x)
    if isinstance(x, AbstractFrictionLaw):
        return {"law": type(x).__name__, **{k: to_data(v) for k, v in x.parameters().items()}}
    if isinstance(x, eqx.Module):
        return {f.name: to_data(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, tuple | list):
        return [to_data(v) for v in x]
    if isinstance(x, dict):
        return {str(k): to_data(v) for k, v in x.items()}
    if x is None or isinstance(x, str | bool | int):
        return x
    if isinstance(x, float):
        return _float(x)
    if isinstance(x, jax.core.Tracer):
        return "traced"
    if isinstance(x, np.ndarray | jax.Array | np.generic):
        a = np.asarray(x)
        if a.dtype.kind == "f":
            out = np.where(np.isfinite(a), a, np.nan).astype(object)
            out[~np.isfinite(a)] = None
            return out.tolist()
        if a.dtype.kind == "c":
            return to_data(np.stack([a.real, a.imag], -1))
        return a.tolist()
    return repr(x)


def _fmt(v: Any) -> str:
    """A value as it appears in a repr or a summary."""
    if is_item(v):
        names = _item_names(v)
        if isinstance(names, str):
            return f"{v._enumeration.__name__}.{names}"
        text = np.array2string(
            np.asarray(names, dtype=object), separator=", ", threshold=20, edgeitems=3
        )
        return " ".join(text.split())
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, eqx.Module) or v is None or isinstance(v, str | bool | int):
        return repr(v)
    if isinstance(v, tuple | list):
        body = ", ".join(_fmt(e) for e in v)
        return f"({body}{',' if len(v) == 1 else ''})" if isinstance(v, tuple) else f"[{body}]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k!r}: {_fmt(e)}" for k, e in v.items()) + "}"
    if isinstance(v, jax.core.Tracer):
        return f"traced{list(v.shape)}"
    if isinstance(v, np.ndarray | jax.Array | np.generic):
        a = np.asarray(v)
        if a.ndim == 0 and a.dtype.kind == "f":
            return f"{a.item():.6g}"
        text = np.array2string(a, precision=6, separator=", ", threshold=20, edgeitems=3)
        return " ".join(text.split())  # one line
    return repr(v)


def values_repr(module: eqx.Module) -> str:
    """`ClassName(field=value, ...)` with the values of the arrays (long ones abbreviated as
    NumPy prints them) and enumeration items by name."""
    body = ", ".join(
        f"{f.name}={_fmt(getattr(module, f.name))}" for f in dataclasses.fields(module)
    )
    return f"{type(module).__name__}({body})"


def summary_text(module: eqx.Module, title: str | None = None) -> str:
    """A readable multi-line summary: a title line and one `field: value` line per field
    (nested result Modules indented)."""
    lines = [title or type(module).__name__]
    for f in dataclasses.fields(module):
        v = getattr(module, f.name)
        if isinstance(v, ResultModule):
            sub = v.summary().splitlines()
            lines.append(f"  {f.name}: {sub[0]}")
            lines.extend("    " + s for s in sub[1:])
        else:
            text = _fmt(v).replace("\n", "\n" + " " * (len(f.name) + 4))
            lines.append(f"  {f.name}: {text}")
    return "\n".join(lines)


class ResultModule(eqx.Module):
    """Base of the result types: a repr with values, `summary()` text, `to_dict()` data."""

    def __repr__(self) -> str:
        return values_repr(self)

    def summary(self) -> str:
        """A readable text summary of the result."""
        return summary_text(self)

    def to_dict(self) -> dict:
        """The result as plain JSON-ready data (see the module docstring)."""
        return to_data(self)
