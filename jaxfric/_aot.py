"""Whole compiled kernels kept on disk, so that a new process skips tracing and lowering too.

JAX's persistent compilation cache (see `_cache`) keys an executable by the lowered program:
a new process still traces and lowers every kernel to find its entry, which is most of the
time of a warm first call. For the few kernels of the first answers (the basin labeller, on
which the attractor search runs too) jaxfric also keeps the serialised executable under a key
computed without tracing: the kernel's name and compiler options, the source of the whole
jaxfric package, the JAX and jaxlib versions, the JAX settings that change a program, the
devices, and the structure (pickled, static values included), shapes and dtypes of the
arguments. Editing any jaxfric source file, or changing JAX, gives new keys.

Kept on disk only while the persistent cache is on (entries go to
``<cache folder>/jaxfric-aot``), for arguments that are all arrays on the default device,
outside tracing; without the cache such a kernel is compiled once per process (with its
compiler options, see `QUICK_COMPILE` and `BATCH_COMPILE`). Under tracing, and when an entry
cannot be read, the kernel is compiled as usual. Entries are written to a temporary file and
renamed into place, as the cache's.
"""

from __future__ import annotations

import hashlib
import logging
import os
import pathlib
import pickle
import threading
import time
import types

import jax
import numpy as np

from ._cache import write_atomic


_log = logging.getLogger("jaxfric")


_LOADED: dict = {}  # (name, treedef, avals, options) -> compiled executable, in this process
_LOCK = threading.Lock()
_KEY_LOCKS: dict = {}
_SOURCE: list = []  # the package's source hash, computed once
_SUFFIX = ".jaxfric-exe"

# Compiler options shared by both sets: XLA:CPU's copy insertion analyses the regions of a
# loop and of a conditional, and leaves out copies of loop state that the default inserts
# around them (the values are the same; it only removes buffer copies).
_REGION_COPIES = {"xla_cpu_copy_insertion_use_region_analysis": True}
# Compiler options of the latency-bound kernels (orbits of a few lanes, one averaging
# analysis): XLA:CPU's classic fusion emitters compile them faster, and their run time is
# loop overhead either way; the batch kernels keep the default emitters, which vectorise
# better. The values are the same (tests compare both compilations bit for bit). Both option
# sets are XLA:CPU options; they are not tested on other backends.
QUICK_COMPILE = types.MappingProxyType({"xla_cpu_use_fusion_emitters": False, **_REGION_COPIES})
# Compiler options of the batch kernels (`simulate`'s chunks, the basin labeller): XLA:CPU
# prefers 512-bit vectors where the CPU has them (AVX-512), which runs their elementwise steps
# faster with the same values (a test compiles both ways and compares them bit for bit).
BATCH_COMPILE = types.MappingProxyType({"xla_cpu_prefer_vector_width": 512, **_REGION_COPIES})


def _folder() -> pathlib.Path | None:
    if not jax.config.jax_enable_compilation_cache:
        return None
    d = jax.config.jax_compilation_cache_dir
    return pathlib.Path(d) / "jaxfric-aot" if d else None


def _source_hash() -> str:
    if not _SOURCE:
        root = pathlib.Path(__file__).resolve().parent
        h = hashlib.sha256()
        try:
            files = sorted(root.rglob("*.py"))
            for p in files:
                h.update(str(p.relative_to(root)).encode())
                h.update(p.read_bytes())
            digest = h.hexdigest() if files else None
        except OSError:
            digest = None
        if digest is None:  # the source cannot be read: keys of this process only, never reused
            digest = os.urandom(16).hex()
        _SOURCE.append(digest)
    return _SOURCE[0]


def _disk_key(name, treedef, avals, options=()) -> str:
    import jaxlib

    devices = jax.devices()
    parts = (
        name,
        options,
        _source_hash(),
        jax.__version__,
        jaxlib.__version__,
        hashlib.sha256(pickle.dumps(treedef)).hexdigest(),
        avals,
        bool(jax.config.jax_enable_x64),
        str(jax.config.jax_default_matmul_precision),
        os.environ.get("XLA_FLAGS", ""),
        tuple((d.platform, d.device_kind) for d in devices),
        len(devices),
        jax.process_count(),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _eligible(leaves) -> bool:
    dev = jax.devices()[0]
    for x in leaves:
        if isinstance(x, np.ndarray):
            continue
        if not isinstance(x, jax.Array) or isinstance(x, jax.core.Tracer):
            return False
        if x.devices() != {dev}:
            return False
    return True


def _aval(x) -> tuple:
    weak = bool(getattr(getattr(x, "aval", None), "weak_type", False))
    return (tuple(np.shape(x)), str(x.dtype), weak)


def _options(options) -> tuple:
    return tuple(sorted(dict(options or {}).items()))


def _compiled(name, fn, leaves, treedef, options=None):
    """The executable of `fn` for these arguments (compiled with the XLA `options`): from this
    process, from disk, or compiled (and then written)."""
    avals = tuple(_aval(x) for x in leaves)
    mem_key = (name, treedef, avals, _options(options))
    exe = _LOADED.get(mem_key)
    if exe is not None:
        return exe
    with _LOCK:  # one lock per kernel: a second thread waits for the first one's executable
        lock = _KEY_LOCKS.setdefault(mem_key, threading.Lock())
    with lock:
        exe = _LOADED.get(mem_key)
        if exe is None:
            exe = _load_or_compile(name, fn, leaves, treedef, avals, _options(options))
            _LOADED[mem_key] = exe
    return exe


def _load_or_compile(name, fn, leaves, treedef, avals, options=()):
    from jax.experimental import serialize_executable as se

    folder = _folder()
    path = (
        None if folder is None else folder / f"{_disk_key(name, treedef, avals, options)}{_SUFFIX}"
    )
    if path is not None and path.exists():
        try:
            payload, in_tree, out_tree = pickle.loads(path.read_bytes())
            exe = _FromDisk(se.deserialize_and_load(payload, in_tree, out_tree), path)
            _touch(path)
            return exe
        except Exception:  # unreadable or stale: compile it again
            pass

    def flat(*xs):
        return fn(*jax.tree.unflatten(treedef, xs))

    t0 = time.perf_counter()
    lowered = jax.jit(flat).lower(*leaves)
    t1 = time.perf_counter()
    hits = _cache_hits()  # (after tracing: eager operations there can hit the cache too)
    exe = lowered.compile(compiler_options=dict(options) or None)
    _log.debug(
        "kernel %s: traced in %.2f s, compiled in %.2f s", name, t1 - t0, time.perf_counter() - t1
    )
    # An executable that JAX read from its own cache is not written again: serialised a
    # second time it can lack compiled functions. Only fresh compilations are kept.
    if path is None or _cache_hits() != hits or not _builtin_tree(exe.out_tree):
        return exe  # (a pickled custom node does not unflatten either: in memory only)
    try:
        data = pickle.dumps(se.serialize(exe))
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        write_atomic(path, data)
        _prune(folder)
    except Exception:  # not serialisable, or the folder is not writable: just run it
        pass
    return exe


_MAX_BYTES = 512 << 20  # entries beyond this total are removed, least recently used first
_KEEP_BYTES = 384 << 20  # ... down to this total


def _touch(path):
    """Mark an entry as used now (its modification time orders the pruning)."""
    try:
        os.utime(path)
    except OSError:
        pass


def _prune(folder, max_bytes=None, keep_bytes=None):
    """Remove the least recently used entries while the folder holds more than `max_bytes`,
    down to `keep_bytes` (entries of older jaxfric sources or JAX versions are never read
    again). Another process may remove the same files: missing ones are skipped."""
    max_bytes = _MAX_BYTES if max_bytes is None else max_bytes
    keep_bytes = _KEEP_BYTES if keep_bytes is None else keep_bytes
    entries = []
    for p in folder.glob(f"*{_SUFFIX}"):
        try:
            st = p.stat()
        except OSError:
            continue
        entries.append((st.st_mtime, st.st_size, p))
    total = sum(e[1] for e in entries)
    if total <= max_bytes:
        return
    for _, size, p in sorted(entries, key=lambda e: e[0]):
        if total <= keep_bytes:
            break
        try:
            p.unlink()
        except OSError:
            continue
        total -= size


def _builtin_tree(treedef) -> bool:
    """Whether `treedef` has only tuples, lists, dicts and None as nodes."""
    probe = jax.tree.unflatten(treedef, [0] * treedef.num_leaves)

    def ok(x):
        if x is None or isinstance(x, int):
            return True
        if type(x) in (tuple, list):
            return all(ok(y) for y in x)
        if type(x) is dict:
            return all(ok(y) for y in x.values())
        return False

    return ok(probe)


def _plain(p) -> bool:
    """Whether the text of `p` says all of its value: None, a string, an integer, a boolean, a
    float (its repr is exact), or a tuple of those."""
    if p is None or type(p) in (str, int, bool, float):
        return True
    return type(p) is tuple and all(_plain(q) for q in p)


def plain_name(*parts) -> str | None:
    """A kernel name from its static settings, or None (use the plain path) unless they are
    all strings, integers, booleans, floats, None or tuples of those (whose text says all of
    their value)."""
    if not all(_plain(p) for p in parts):
        return None
    return "/".join(map(repr, parts))


def function_name(fn) -> str | None:
    """`module.qualname` of a plain function defined at module level of a jaxfric module (no
    closure, not a bound method, a partial or a lambda: its name and the package's source,
    which the keys cover, say all of it), else None."""
    if type(fn) is not types.FunctionType or fn.__closure__ or "<" in fn.__qualname__:
        return None
    if not str(fn.__module__).startswith(f"{__package__}."):
        return None
    return f"{fn.__module__}.{fn.__qualname__}"


class _FromDisk:
    """An executable read from disk: its first call is checked (run to completion); if it
    fails, the entry is removed and the caller compiles the kernel as usual."""

    def __init__(self, exe, path):
        self.exe, self.path, self.checked = exe, path, False

    def __call__(self, *leaves):
        if self.checked:
            return self.exe(*leaves)
        try:
            out = jax.block_until_ready(self.exe(*leaves))
        except Exception:
            try:
                self.path.unlink()
            except OSError:
                pass
            raise _Unusable from None
        self.checked = True
        return out


class _Unusable(Exception):
    pass


_HITS = threading.local()


def _count_hit(event, **kwargs):
    if event == "/jax/compilation_cache/cache_hits":
        _HITS.n = getattr(_HITS, "n", 0) + 1


def _cache_hits() -> int:
    """Persistent-cache hits of JAX on this thread so far."""
    if not _LISTENING:
        jax.monitoring.register_event_listener(_count_hit)
        _LISTENING.append(True)
    return getattr(_HITS, "n", 0)


_LISTENING: list = []


def prepare(name: str, fn, *args, options=None) -> bool:
    """Load or compile the executable of `fn(*args)` without running it (for a background
    thread); False where `call` would not use a kept executable."""
    leaves, treedef = jax.tree.flatten(args)
    if not _eligible(leaves):
        return False
    _compiled(name, fn, leaves, treedef, options)
    return True


def call(name: str, fn, jitted, *args, options=None):
    """`jitted(*args)`, with `jitted` the compiled form of `fn`. `name` names the kernel
    together with every closed-over setting of `fn` that its arguments do not carry. Outside
    tracing, a named kernel is compiled once per process with the XLA compiler `options` (and
    kept on disk while the persistent cache is on); under tracing, or without a name, `jitted`
    (compiled with the default options: nested jits take none) runs instead."""
    leaves, treedef = jax.tree.flatten(args)
    if name is None or not _eligible(leaves):
        return jitted(*args)
    try:
        return _compiled(name, fn, leaves, treedef, options)(*leaves)
    except _Unusable:
        with _LOCK:
            key = (name, treedef, tuple(_aval(x) for x in leaves), _options(options))
            _LOADED.pop(key, None)
        return jitted(*args)
