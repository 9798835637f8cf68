"""Machine description shared by the benchmark scripts (not a benchmark itself)."""

from __future__ import annotations

import importlib.metadata
import math
import os
import platform
import subprocess
import time


def cpu_model(default: str | None = None) -> str:
    """The CPU model from /proc/cpuinfo (`default`, else `platform.processor()`, if unreadable)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() if default is None else default


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages (empty if the OS does not report them)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def git_commit(path: str | None = None) -> dict:
    """Commit hash, branch and whether the checkout has uncommitted changes other than
    benchmark outputs (a result from a dirty tree cannot be reproduced from the hash alone)."""
    where = path or os.path.dirname(os.path.abspath(__file__))

    def git(*args):
        try:
            p = subprocess.run(
                ["git", *args], cwd=where, capture_output=True, text=True, timeout=20
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return p.stdout.strip() if p.returncode == 0 else None

    status = git("status", "--porcelain", "--untracked-files=no")
    if status is not None:
        # the results of earlier runs (and the tables made from them) are outputs: a run of
        # one script after another, before they are committed, is still reproducible
        outputs = ("benchmarks/results/", "benchmarks/README.md", "README.md")
        status = "\n".join(
            line
            for line in status.splitlines()
            if not line.split(maxsplit=1)[-1].startswith(outputs)
        )
    return {
        "commit": git("rev-parse", "HEAD"),
        "branch": git("rev-parse", "--abbrev-ref", "HEAD"),
        "dirty": None if status is None else bool(status),
    }


def versions(*names: str) -> dict:
    """Python and the installed versions of the named distributions (None if absent)."""
    out = {"python": platform.python_version()}
    for n in names:
        try:
            out[n] = importlib.metadata.version(n)
        except importlib.metadata.PackageNotFoundError:
            out[n] = None
    return out


def machine() -> dict:
    """CPU model, core counts, memory and platform of this machine."""
    mem = None
    try:
        with open("/proc/meminfo") as f:
            mem = f.readline().split(":", 1)[1].strip()
    except OSError:
        pass
    return {
        "cpu_model": cpu_model("?"),
        "nproc": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "mem_total": mem,
        "platform": platform.platform(),
    }


def vm_hwm_mb() -> float:
    """Peak resident set of this process image (VmHWM of /proc/self/status, MB). Unlike
    `ru_maxrss`, which Linux carries over `execve` from the forking parent, it starts afresh
    in a child process."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def speed_probe(repeat: int = 5) -> dict:
    """Seconds, best of `repeat`, of a fixed JAX workload (a jitted loop of 200 elementwise
    `exp`/`sin` steps over 2^16 float32 values), called once and twice at once from two
    threads. The same code on the same machine: larger values at another time mean that the
    shared host ran slower then, which puts the absolute timings of a run in context (ratios
    within a run do not need it). JAX is imported here, in the process that records the run."""
    import threading

    import jax
    import jax.numpy as jnp

    @jax.jit
    def kernel(x):
        return jax.lax.fori_loop(0, 200, lambda i, x: jnp.exp(-x) * jnp.sin(x) + 0.5, x)

    x = jnp.linspace(0.0, 1.0, 1 << 16, dtype=jnp.float32)
    kernel(x).block_until_ready()

    def once():
        kernel(x).block_until_ready()

    def twice():
        threads = [threading.Thread(target=once) for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    out = {}
    for name, fn in (("one_call_s", once), ("two_calls_at_once_s", twice)):
        best = math.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
        out[name] = best
    return out


def run_record(*dist_names: str) -> dict:
    """What every result JSON starts with: commit, machine, versions, load, the speed probe and
    time at start. Call `finish_record` on it at the end."""
    return {
        "git": git_commit(),
        "machine": machine(),
        "versions": versions(*dist_names),
        "loadavg_start": load_average(),
        "speed_probe_start": speed_probe(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def finish_record(rec: dict) -> dict:
    """Add load, the speed probe and time at the end to a `run_record`."""
    rec["loadavg_end"] = load_average()
    rec["speed_probe_end"] = speed_probe()
    rec["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return rec


def ratio(numerator: dict, denominator: dict, key: str, **extra) -> dict:
    """A ratio stored with the two measurements it divides: `numerator[key] /
    denominator[key]`, both dicts kept whole (name, settings, states, seconds, ...). The
    value is None if either side is missing, failed or not finite."""
    a, b = numerator.get(key), denominator.get(key)
    ok = (
        a is not None
        and b is not None
        and all(m.get("valid", True) for m in (numerator, denominator))
        and math.isfinite(a)
        and math.isfinite(b)
        and b != 0
    )
    return {
        "value": a / b if ok else None,
        "of": key,
        "numerator": numerator,
        "denominator": denominator,
        **extra,
    }
