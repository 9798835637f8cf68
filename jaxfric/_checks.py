"""Input validation shared by all modules.

Python-side checks run only on concrete values; under `jit`/`vmap`/`grad` tracing they are
skipped (the jitted entry points report problems through result codes instead).
"""

from __future__ import annotations

import jax
import numpy as np


def is_concrete(x) -> bool:
    """True if `x` is a concrete value (not a JAX tracer)."""
    return not isinstance(x, jax.core.Tracer)


def _values(x):
    return np.asarray(x) if is_concrete(x) else None


def _fmt(a) -> str:
    a = np.asarray(a)
    return f"{a.item():g}" if a.size == 1 else f"array of shape {a.shape}"


def check_finite(x, name: str) -> None:
    """Raise `ValueError` if the concrete value `x` is not finite everywhere."""
    a = _values(x)
    if a is None:
        return
    if not np.issubdtype(a.dtype, np.number):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {_fmt(a)}")


def check_positive(x, name: str, *, allow_zero: bool = False) -> None:
    """Raise `ValueError` unless the concrete value `x` is finite and > 0 (>= 0 with `allow_zero`)."""
    a = _values(x)
    if a is None:
        return
    check_finite(a, name)
    ok = np.all(a >= 0) if allow_zero else np.all(a > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        bad = a.min() if a.size else a
        raise ValueError(f"{name} must be {bound}, got {_fmt(bad)}")


def check_range(x, name: str, lo=None, hi=None) -> None:
    """Raise `ValueError` unless `lo <= x <= hi` (either bound may be None)."""
    a = _values(x)
    if a is None:
        return
    check_finite(a, name)
    if (lo is not None and np.any(a < lo)) or (hi is not None and np.any(a > hi)):
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ValueError(f"{name} must lie in [{lo_s}, {hi_s}], got {_fmt(a)}")
