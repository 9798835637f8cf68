"""Readable reprs and plain-data dicts of the fit results."""

from __future__ import annotations

import dataclasses
from typing import Any

import equinox as eqx
import jax
import numpy as np

from .._friction import AbstractFrictionLaw
from ._statistics import FIT_RESULTS, result_name


__all__ = ["to_data", "values_repr"]


def to_data(x: Any) -> Any:
    """`x` as plain Python data (JSON-friendly): arrays as floats / bools / ints or nested
    lists, outcome codes by name, friction laws as `{"law": name, **parameters}`, Modules as
    dicts of their fields, tuples as lists."""
    if isinstance(x, FIT_RESULTS):
        codes = np.asarray(jax.tree.leaves(x)[0])
        if codes.ndim == 0:
            return result_name(x)
        names = [result_name(jax.tree.map(lambda _: c, x)) for c in codes.reshape(-1)]
        return np.asarray(names, dtype=object).reshape(codes.shape).tolist()
    if isinstance(x, AbstractFrictionLaw):
        return {"law": type(x).__name__, **{k: to_data(v) for k, v in x.parameters().items()}}
    if isinstance(x, eqx.Module):
        return {f.name: to_data(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, tuple | list):
        return [to_data(v) for v in x]
    if isinstance(x, dict):
        return {k: to_data(v) for k, v in x.items()}
    if x is None or isinstance(x, str | bool | int | float):
        return x
    return np.asarray(x).tolist()


def values_repr(module: eqx.Module) -> str:
    """`ClassName(field=value, ...)` with the values of the arrays (NumPy's print options
    abbreviate long ones) and outcome codes by name."""

    def fmt(v):
        if isinstance(v, FIT_RESULTS):
            return (
                f"FIT_RESULTS.{to_data(v)}"
                if np.ndim(jax.tree.leaves(v)[0]) == 0
                else repr(np.asarray(to_data(v), dtype=object))
            )
        if isinstance(v, eqx.Module) or v is None or isinstance(v, str | bool | int | float):
            return repr(v)
        if isinstance(v, tuple):
            return "(" + ", ".join(fmt(e) for e in v) + ("," if len(v) == 1 else "") + ")"
        a = np.asarray(v)
        return (
            f"{a.item():.6g}"
            if a.ndim == 0 and a.dtype.kind == "f"
            else np.array2string(a, precision=6, separator=", ", threshold=20, edgeitems=3)
        )

    body = ", ".join(f"{f.name}={fmt(getattr(module, f.name))}" for f in dataclasses.fields(module))
    return f"{type(module).__name__}({body})"
