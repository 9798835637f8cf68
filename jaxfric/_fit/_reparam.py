r"""Bounds by reparameterisation: the map from an unconstrained vector to the parameters.

Each fitted parameter is $\theta_j = \theta^0_j + s_j u_j$ (no bounds),
$\ell_j + s_j\,\mathrm{softplus}(u_j)$ (lower bound), $h_j - s_j\,\mathrm{softplus}(u_j)$
(upper bound) or $\ell_j + (h_j - \ell_j)\,\sigma(u_j)$ (both), with $s_j$ the distance of the
start from its bound (or its magnitude), so that bounds hold by construction and all $u_j$ are
of order one. The kinds are integer codes, traced, so one compiled fit serves every choice of
bounds. Used by both fits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._friction import (
    AbstractFrictionLaw,
    Cubic,
    ExponentialDecay,
    PoppStelter,
    RationalDecay,
    Stribeck,
)


__all__ = ["DEFAULT_BOUNDS", "Reparameterisation", "law_with", "reparameterisation", "to_natural"]

FREE, LOWER, UPPER, INTERVAL = 0, 1, 2, 3

# Bounds every law needs for its constructor (or for physical sense); users may tighten them.
DEFAULT_BOUNDS: dict[type, dict[str, tuple[float | None, float | None]]] = {
    ExponentialDecay: {"alpha": (0.0, None)},
    RationalDecay: {"alpha": (0.0, None)},
    PoppStelter: {"vm": (0.0, None)},
    Stribeck: {"v_s": (0.0, None), "delta": (0.0, None)},
    Cubic: {},
}


class Reparameterisation(eqx.Module):
    """The arrays of the map `u -> theta` (NumPy, float64), one entry per fitted parameter:
    `kinds` (codes FREE, LOWER, UPPER, INTERVAL), `lo`, `hi` (0 where absent), `scale` and
    `ref` (the start, the origin of free parameters)."""

    kinds: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    scale: np.ndarray
    ref: np.ndarray

    def to_unconstrained(self, x: np.ndarray) -> np.ndarray:
        """Inverse of `to_natural` (NumPy); values are nudged inside open bounds."""
        u = np.zeros(len(self.kinds))
        lo, hi, scale = self.lo, self.hi, self.scale
        for i, kind in enumerate(self.kinds):
            if kind == FREE:
                u[i] = (x[i] - self.ref[i]) / scale[i]
            elif kind == LOWER:
                u[i] = _softplus_inv(max((x[i] - lo[i]) / scale[i], 1e-3))
            elif kind == UPPER:
                u[i] = _softplus_inv(max((hi[i] - x[i]) / scale[i], 1e-3))
            else:
                f = np.clip((x[i] - lo[i]) / (hi[i] - lo[i]), 1e-4, 1 - 1e-4)
                u[i] = np.log(f / (1 - f))
        return u

    def arrays(self, dtype) -> tuple[Array, Array, Array, Array, Array]:
        """`(kinds, lo, hi, scale, ref)` as JAX arrays (kinds int32, the rest `dtype`), the
        arguments of `to_natural`."""
        return (jnp.asarray(self.kinds, jnp.int32),) + tuple(
            jnp.asarray(a, dtype) for a in (self.lo, self.hi, self.scale, self.ref)
        )


def reparameterisation(
    names: Sequence[str],
    x0: np.ndarray,
    bounds: Mapping[str, tuple[float | None, float | None]],
) -> Reparameterisation:
    """The reparameterisation of the parameters `names` starting at `x0`, with `bounds`
    `{name: (lower, upper)}` (either side None or infinite for none)."""
    kinds, lo, hi, scale = [], [], [], []
    for i, k in enumerate(names):
        lb, ub = bounds.get(k, (None, None))
        lb = None if lb is None or not np.isfinite(lb) else float(lb)
        ub = None if ub is None or not np.isfinite(ub) else float(ub)
        if lb is not None and ub is not None and not lb < ub:
            raise ValueError(f"bounds[{k!r}]: need lower < upper, got ({lb}, {ub})")
        if lb is not None and ub is not None:
            kinds.append(INTERVAL)
            s = ub - lb
        elif lb is not None:
            kinds.append(LOWER)
            s = abs(x0[i] - lb)
        elif ub is not None:
            kinds.append(UPPER)
            s = abs(ub - x0[i])
        else:
            kinds.append(FREE)
            s = abs(x0[i])
        if not s > 0:
            s = max(abs(x0[i]), 1.0)
        lo.append(0.0 if lb is None else lb)
        hi.append(0.0 if ub is None else ub)
        scale.append(s)
    return Reparameterisation(
        kinds=np.array(kinds, dtype=np.int32),
        lo=np.array(lo, dtype=float),
        hi=np.array(hi, dtype=float),
        scale=np.array(scale, dtype=float),
        ref=np.array(x0, dtype=float),
    )


def to_natural(u: Array, kinds: Array, lo: Array, hi: Array, scale: Array, ref: Array) -> Array:
    """Map the unconstrained vector `u` to natural parameter values (jittable).

    All branches are evaluated with finite `lo`/`hi`, so gradients stay finite.
    """
    sp = scale * jax.nn.softplus(u)
    return jnp.select(
        [kinds == FREE, kinds == LOWER, kinds == UPPER],
        [ref + scale * u, lo + sp, hi - sp],
        lo + (hi - lo) * jax.nn.sigmoid(u),
    )


def _softplus_inv(y):
    y = np.maximum(y, 1e-12)
    return np.where(y > 30.0, y, np.log(np.expm1(np.minimum(y, 30.0))))


def law_with(law: AbstractFrictionLaw, names: Sequence[str], theta: Array) -> AbstractFrictionLaw:
    """A copy of `law` with the parameters `names` set to the entries of `theta`."""
    return law.replace(**{n: theta[i] for i, n in enumerate(names)})
