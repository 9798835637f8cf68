"""Independent chunks of one compiled kernel run at once, one host thread per core, on a CPU.

XLA:CPU parallelises a loop by splitting each of its fused operations over the cores, with a
synchronisation after each one; a loop of many small fused steps (the exact switch, the basin
labeller) then keeps the second core mostly waiting. Two executions of the same executable on
two chunks, from two threads, each keep one core busy instead (XLA runs without the GIL). The
chunks' lanes are independent, so every result is the same as one chunk after the other.

`JAXFRIC_THREADS=<n>` sets the number of threads (1: one chunk after the other).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor


_POOL: list = []  # the one pool of this process, created on first use
_LOCK = threading.Lock()
_LOCAL = threading.local()  # `inside` is set on the pool's own threads


def host_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def workers(devices) -> int:
    """Threads for the chunks of a kernel on `devices`: the host's cores (at most 8) for one
    CPU device, else 1 (a GPU, or several devices that a chunk is sharded over)."""
    if len(devices) != 1 or devices[0].platform != "cpu":
        return 1
    env = os.environ.get("JAXFRIC_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ValueError(f"JAXFRIC_THREADS must be a positive integer, got {env!r}") from None
        if n < 1:
            raise ValueError(f"JAXFRIC_THREADS must be a positive integer, got {env!r}")
        return n
    return max(1, min(8, host_cores()))


def _pool(n: int) -> ThreadPoolExecutor:
    with _LOCK:
        if not _POOL or _POOL[0][0] < n:

            def mark():
                _LOCAL.inside = True

            _POOL[:] = [
                (n, ThreadPoolExecutor(n, thread_name_prefix="jaxfric-chunk", initializer=mark))
            ]
        return _POOL[0][1]


def _trace_context():
    """JAX's settings that change how a function is traced, as this thread sees them (None
    where this JAX version does not say)."""
    try:
        from jax._src import config

        return config.trace_context()
    except Exception:  # pragma: no cover - another JAX version
        return None


def map_chunks(fn, items, n_workers: int) -> list:
    """`[fn(x) for x in items]`, with up to `n_workers` of them running at once (in order of
    `items`; the first error is raised). One after the other on one of the pool's own threads
    (a kernel called from a chunk), with one worker or item, or when the calling thread has
    JAX settings of its own (a `jax.default_device` or `jax.enable_x64` block: they are
    thread-local, and a pool thread would trace without them)."""
    items = list(items)
    if n_workers <= 1 or len(items) <= 1 or getattr(_LOCAL, "inside", False):
        return [fn(x) for x in items]
    pool = _pool(n_workers)
    mine = _trace_context()
    if mine is None or pool.submit(_trace_context).result() != mine:
        return [fn(x) for x in items]
    futures = [pool.submit(fn, x) for x in items]
    try:
        return [f.result() for f in futures]
    finally:
        for f in futures:  # after an error: what has not started does not start
            f.cancel()
