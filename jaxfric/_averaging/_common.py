"""Shared by the averaging modules: input checks, parameters by name, batched oscillators and
the bounded-memory evaluation of many parameter points.

An oscillator is *batched* when `D`, `V0` or a scalar friction-law field is an array: its
batch shape is the broadcast of those shapes (a [`jaxfric.Tabulated`][] law's `w` and `mu` are
one curve, never a batch). Every analysis of this package evaluates a batch point by point,
with the same per-point function `jax.vmap` would apply, but over fixed-size chunks in a host
loop: the chunk size depends on the cost of one point, never on the number of points, so the
memory of a call is bounded, and one compiled chunk kernel serves every grid size.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot, _threads
from .._checks import is_concrete
from .._friction import _float_array, Cubic, ExponentialDecay, RationalDecay, Tabulated
from .._oscillator import (
    _is_curve as _is_curve,
    batch_shape as batch_shape,
    BeltOscillator,
    require_single as require_single,
)


METHODS = ("quadrature", "sliding", "closed", "series")


# ----------------------------------------------------------------------------- checks
def check_osc(osc, name="osc"):
    if not isinstance(osc, BeltOscillator):
        raise TypeError(f"{name} must be a jaxfric.BeltOscillator, got {type(osc).__name__}")


def check_method(method, osc, n_terms):
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    law = osc.law
    if method == "closed" and not isinstance(law, (ExponentialDecay, RationalDecay, Cubic)):
        raise ValueError(
            f"method='closed': a closed form exists for ExponentialDecay, RationalDecay and "
            f"Cubic laws only, not {type(law).__name__}; use method='quadrature'"
        )
    if method == "series":
        if not isinstance(law, ExponentialDecay):
            raise ValueError(
                f"method='series' (eq. 18) is for ExponentialDecay laws only, not "
                f"{type(law).__name__}"
            )
        if n_terms is None or int(n_terms) < 1:
            raise ValueError(f"method='series' needs n_terms >= 1, got {n_terms!r}")


def check_nodes(n_nodes):
    if int(n_nodes) != n_nodes or n_nodes < 8:
        raise ValueError(f"n_nodes must be an integer >= 8, got {n_nodes!r}")


def check_values(values, name):
    v = jnp.asarray(values)
    if v.ndim != 1 or v.shape[0] < 1:
        raise ValueError(f"{name} must be a non-empty 1-D array of values, got shape {v.shape}")
    return _float_array(v)


def check_scalar(x, name, function):
    """Raise a clear error for a batch where `function` takes one value only."""
    if np.ndim(x) != 0:
        raise ValueError(
            f"{function}: {name} must be a scalar, got shape {np.shape(x)}; call it once per "
            "value (or use jax.vmap)"
        )


def dtype_of(osc):
    return jnp.result_type(osc.D, osc.V0, *jax.tree.leaves(osc.law))


# ----------------------------------------------------------------------------- batches


# Elements of the widest intermediate array of one chunk (8 MiB of float64): a chunk holds
# `_BUDGET // cost` points, rounded down to a power of two.
_BUDGET = 1 << 20
_MAX_CHUNK = 1 << 14


def flatten(osc: BeltOscillator, shape: tuple[int, ...]) -> BeltOscillator:
    """`osc` with every parameter broadcast to `shape` and flattened to one leading axis.

    A tabulated curve is repeated along that axis, so every leaf can be mapped over axis 0.
    Built leaf by leaf (no constructor checks: they do not apply to a batch).
    """
    n = math.prod(shape)

    def one(leaf):
        if _is_curve(leaf):
            return jax.tree.map(lambda c: jnp.broadcast_to(c, (n, *jnp.shape(c))), leaf)
        return jnp.reshape(jnp.broadcast_to(leaf, shape), (n,))

    return jax.tree.map(one, osc, is_leaf=_is_curve)


def chunk_size(n: int, cost: int) -> int:
    """Points per chunk for `n` points of `cost` elements each: a power of two, at most
    `_BUDGET // cost` and no larger than `n` needs."""
    cap = max(1, min(_MAX_CHUNK, _BUDGET // max(int(cost), 1)))
    cap = 1 << (cap.bit_length() - 1)
    need = 1 << max(int(n) - 1, 0).bit_length()
    return max(1, min(cap, need))


def _chunk_body(fn, statics, shared, batched):
    return jax.vmap(lambda b: fn(b, shared, *statics))(batched)


_chunk_kernel = eqx.filter_jit(_chunk_body)


def _group_body(fn, statics, shared, stacked):
    """`_chunk_body` of every chunk of `stacked` (chunks on the leading axis), one after the
    other inside one kernel."""
    return jax.lax.map(lambda part: _chunk_body(fn, statics, shared, part), stacked)


_group_kernel = eqx.filter_jit(_group_body)


def _run_chunk(fn, statics, shared, batched, grouped=False):
    """`_chunk_kernel(fn, statics, shared, batched)` (with `grouped`, `_group_kernel` of
    chunks stacked on the leading axis of `batched`), from an executable kept on disk (`_aot`)
    where `fn` is a module-level function and `statics` plain values, so that a new process
    neither traces nor lowers it."""
    body, kernel = (_group_body, _group_kernel) if grouped else (_chunk_body, _chunk_kernel)
    fname = _aot.function_name(fn)
    kind = "averaging.map_groups" if grouped else "averaging.map_points"
    name = None if fname is None else _aot.plain_name(kind, fname, statics)
    return _aot.call(
        name,
        lambda s, b: body(fn, statics, s, b),
        lambda s, b: kernel(fn, statics, s, b),
        shared,
        batched,
    )


# A map of at least `_GROUP_FROM` chunks runs them `_GROUP` to a call (`_group_body`): a small
# chunk (Newton's polish of a large map gets 16 points, the chunk size whose values it must
# equal) costs about as much to dispatch as to compute. The chunks' values are the same either
# way (a test compares them bit for bit).
_GROUP = 64
_GROUP_FROM = 2 * _GROUP


def map_points(fn, batched, shared=None, statics=(), *, cost=1, size=None):
    """`jax.vmap(lambda b: fn(b, shared, *statics))(batched)`, evaluated in fixed-size chunks.

    `batched` is a pytree whose leaves share a leading axis of `n` points; `fn` must be a
    module-level function (so the jitted chunk kernel is reused across calls) and `statics`
    hashable. The last chunk is padded by repeating the last point; a map of many chunks runs
    them `_GROUP` to a call (the same values). Returns the outputs with leading axis `n`.
    `size` (points per chunk) overrides the size `chunk_size(n, cost)`.
    """
    leaves = jax.tree.leaves(batched)
    n = int(leaves[0].shape[0])
    size = chunk_size(n, cost) if size is None else int(size)
    n_chunks = -(-n // size)
    # Concrete inputs are cut into chunks on the host: slicing a JAX array with a new offset
    # would dispatch (and compile) one slice operation per chunk and leaf.
    concrete = all(is_concrete(x) for x in leaves)
    shared_concrete = all(is_concrete(x) for x in jax.tree.leaves(shared))
    group = _GROUP if concrete and shared_concrete and n_chunks >= _GROUP_FROM else 1
    if group > 1:
        n_chunks = -(-n_chunks // group)  # the calls: groups of `group` chunks
    pad = n_chunks * group * size - n
    xp = np if concrete else jnp
    if concrete:
        batched = jax.tree.map(np.asarray, batched)
    if pad:
        batched = jax.tree.map(
            lambda x: xp.concatenate([x, xp.broadcast_to(x[-1:], (pad, *x.shape[1:]))]),
            batched,
        )

    def run(i):
        if group > 1:
            part = jax.tree.map(
                lambda x: x[i * group * size : (i + 1) * group * size].reshape(
                    group, size, *x.shape[1:]
                ),
                batched,
            )
            out = _run_chunk(fn, statics, shared, part, grouped=True)
            return jax.tree.map(lambda x: np.asarray(x).reshape(-1, *x.shape[2:]), out)
        part = jax.tree.map(lambda x: x[i * size : (i + 1) * size], batched)
        return _run_chunk(fn, statics, shared, part)

    if concrete and n_chunks > 1 and shared_concrete:
        # the chunks at once, one per host thread on a CPU (`_threads`; each thread waits for
        # its chunk, so at most one chunk per thread is in flight)
        n_thr = _threads.workers(jax.devices()[:1])
        outs = _threads.map_chunks(lambda i: jax.block_until_ready(run(i)), range(n_chunks), n_thr)
    else:
        outs = [run(i) for i in range(n_chunks)]
    if concrete and (n_chunks > 1 or pad):
        # joined and cut on the host, then one transfer per leaf (`jnp.asarray` of a numpy
        # array, or a slice of a JAX array, compiles one kernel per new shape)
        return jax.tree.map(
            lambda *xs: jax.device_put(np.concatenate([np.asarray(x) for x in xs])[:n]), *outs
        )
    if n_chunks == 1:
        out = outs[0]
    else:
        out = jax.tree.map(lambda *xs: jnp.concatenate(xs), *outs)
    return jax.tree.map(lambda x: x[:n], out) if pad else out


def unflatten(tree, shape: tuple[int, ...]):
    """Reshape the leading axis of every leaf of `tree` back to `shape`."""
    return jax.tree.map(lambda x: jnp.reshape(x, (*shape, *x.shape[1:])), tree)


# ----------------------------------------------------------------------------- parameters by name
def replace(osc: BeltOscillator, name: str, value) -> BeltOscillator:
    """`osc` with one parameter replaced (scales dropped); works under tracing and for batches."""
    if name in ("D", "V0"):
        return eqx.tree_at(
            lambda o: (o.D, o.V0, o.scales),
            osc,
            (
                _float_array(value) if name == "D" else osc.D,
                _float_array(value) if name == "V0" else osc.V0,
                None,
            ),
            is_leaf=lambda x: x is None,
        )
    return eqx.tree_at(
        lambda o: (getattr(o.law, name), o.scales),
        osc,
        (_float_array(value), None),
        is_leaf=lambda x: x is None,
    )


def parameter_names(osc: BeltOscillator) -> tuple[str, ...]:
    return ("D", "V0", *osc.law.parameter_names)


def check_name(osc, name, *, scalar=True):
    names = parameter_names(osc)
    if name not in names:
        raise ValueError(f"unknown parameter {name!r}; allowed are {list(names)}")
    if scalar and isinstance(osc.law, Tabulated) and name in osc.law.parameter_names:
        raise ValueError(
            f"parameter {name!r} of a Tabulated law is a whole curve, not a scalar; vary 'D' "
            "or 'V0' instead"
        )
