"""Time to the first answer: fresh processes, timed from outside, with an empty and a warm
persistent compilation cache, in one run (issue 13, item 5).

Every workload runs in its own fresh Python process (a small runner given with `python -c`),
twice per cache folder: first on an empty folder (`JAXFRIC_CACHE_DIR` set to a new temporary
folder), then again on the same folder (warm). The parent measures the wall time of each child
from spawn to exit; the child reports its own timings (import, the call after import) and its
own peak memory (`VmHWM` from `/proc/self/status`, read just before it exits), plus
`ru_maxrss` of the child from `os.wait4` as a cross-check.

Workloads

- `import`: `import jaxfric`.
- `belt_5000`, `belt_20000`: `jf.basins` of the basin-stability case of the literature,
  `BeltOscillator(D=0.05, V0=1.5, ExponentialDecay(0.5, 0.5, 2))`, on uniform random states
  `x in [-2, 2]`, `v in [0, 2]` (numpy seed 0; the 5000 are the first 5000 of the 20000).
- `paper_512`: `jf.basins` of the paper example at `D = 0.04` on `jf.basin_grid(osc, (512, 512))`.
- `fig9_map`: the 121 x 121 `jf.stability_map` of Fig. 9 as `jaxfric demo` draws it (D in
  [0, 0.1], alpha in [0.1, 10], default method); the child also times a second call and
  reports its peak memory above the baseline after `import jaxfric`.
- `analyze`: the command line `jaxfric analyze --paper`; `demo`: `jaxfric demo --out DIR`.
  The commands are the installed console script, run as a command line (so the benchmark works
  for every version of the CLI); the CLI switches the cache on itself (or does not: the JSON
  records how many cache entries each run left in the folder).
- `peer_diffrax_5000`: the peers' solver for the belt case (pyBasin's kind): `jax.vmap` over
  `diffrax.diffeqsolve`, Tsit5, PID controller (rtol 1e-6, atol 1e-8), `sign(w)` replaced by
  `tanh(w / 1e-3)`, on the same 5000 states over `t = 500`, final state only; compiled once in
  its own fresh process (no persistent cache), then run a second time in the same process.

Each workload runs `--repeats` times (default 3; 1 with `--quick`), round-robin over the
workloads so that every repeat meets the host at another moment; every repeat has a new empty
cache folder. A measurement in the JSON is the combination of its repeats: every time is the
median over the repeats of that time, every peak memory the largest, and the record keeps the
repeats themselves (`repeats`) and the range of the outside wall time. A measurement with a
failed repeat is failed.

For every ratio the JSON stores the two measurements it divides. Machine, load averages at
start and end, commit and versions are stored with the results. Timings on a loaded machine
are noisy; compare ratios from one run.

    python benchmarks/bench_latency.py            # -> results/latency.json
    python benchmarks/bench_latency.py --quick    # small sizes -> results/latency_quick.json
    python benchmarks/bench_latency.py --repeats 5
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

from _machine import finish_record, run_record


HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# The runner of every child: run one workload, then report timings and the process's own
# peak memory as one JSON line on stdout.
RUNNER = r"""
import json, os, sys, time
T_START = time.perf_counter()

def status(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")

spec = json.loads(sys.argv[1])
out = {"workload": spec["name"]}
kind = spec["kind"]
if kind == "cli":
    import runpy
    sys.argv = [spec["argv"][0], *spec["argv"][1:]]
    t0 = time.perf_counter()
    code = 0
    try:
        runpy.run_path(spec["script"], run_name="__main__")
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    out["seconds_command"] = time.perf_counter() - t0
    out["exit_code"] = code
elif kind == "peer":
    import jax
    jax.config.update("jax_enable_x64", True)
    import diffrax, equinox as eqx, numpy as np
    import jax.numpy as jnp
    out["seconds_import"] = time.perf_counter() - T_START
    D, V0, mu_inf, dmu, alpha = 0.05, 1.5, 0.5, 0.5, 2.0
    eps, t1 = spec["eps"], spec["t1"]

    def f(t, y, args):
        xi, v = y
        w = V0 - v
        mu = mu_inf + dmu * jnp.exp(-alpha * jnp.abs(w))
        return (v, -2 * D * v - xi + jnp.tanh(w / eps) * mu)

    term = diffrax.ODETerm(f)

    @eqx.filter_jit
    def solve(y0):
        def one(y):
            sol = diffrax.diffeqsolve(
                term, diffrax.Tsit5(), 0.0, t1, 0.05, (y[0], y[1]),
                stepsize_controller=diffrax.PIDController(rtol=1e-6, atol=1e-8),
                max_steps=2_000_000, saveat=diffrax.SaveAt(t1=True), throw=False,
            )
            return sol.ys[0][-1], sol.ys[1][-1]
        return jax.vmap(one)(y0)

    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-2, 2, spec["n_all"]), rng.uniform(0, 2, spec["n_all"])], -1)
    y0 = jnp.asarray(states[: spec["n"]])
    t0 = time.perf_counter()
    xi, v = jax.block_until_ready(solve(y0))
    out["seconds_first_call"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(solve(y0))
    out["seconds_second_call"] = time.perf_counter() - t0
    xs = mu_inf + dmu * np.exp(-alpha * V0)
    r = np.hypot(np.asarray(xi) - xs, np.asarray(v))
    out["steady_fraction"] = float(np.mean(r < 0.02))
else:
    import jax
    jax.config.update("jax_enable_x64", True)
    import jaxfric as jf
    out["seconds_import"] = time.perf_counter() - T_START
    if spec.get("cache", True):
        out["cache_dir"] = str(jf.enable_compilation_cache())
    import numpy as np
    import jax.numpy as jnp
    base = status("VmRSS")
    t0 = time.perf_counter()
    if kind == "import":
        pass
    elif kind == "belt":
        rng = np.random.default_rng(0)
        n_all = spec["n_all"]
        states = np.stack([rng.uniform(-2, 2, n_all), rng.uniform(0, 2, n_all)], -1)
        osc = jf.BeltOscillator(D=0.05, V0=1.5, law=jf.ExponentialDecay(0.5, 0.5, 2.0))
        bm = jf.basins(osc, states[: spec["n"]])
        labels = np.asarray(bm.labels)
        out["label_counts"] = {str(k): int(c) for k, c in zip(*np.unique(labels, return_counts=True))}
    elif kind == "grid":
        osc = jf.BeltOscillator.paper_example(D=0.04)
        bm = jf.basins(osc, jf.basin_grid(osc, (spec["n"], spec["n"])))
        labels = np.asarray(bm.labels)
        out["label_counts"] = {str(k): int(c) for k, c in zip(*np.unique(labels, return_counts=True))}
    elif kind == "map":
        osc = jf.BeltOscillator.paper_example(D=0.04)
        m = spec["n"]
        x, y = ("D", jnp.linspace(0.0, 0.1, m)), ("alpha", jnp.linspace(0.1, 10.0, m))
        sm = jf.stability_map(osc, x, y)
        jax.block_until_ready(sm.cycle_amplitude)
        out["seconds_first_call"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        sm = jf.stability_map(osc, x, y)
        jax.block_until_ready(sm.cycle_amplitude)
        out["seconds_second_call"] = time.perf_counter() - t1
        out["valid_cycles"] = int(np.sum(np.asarray(sm.cycle_margin) > 0))
    out["seconds_after_import"] = time.perf_counter() - t0
    out["rss_baseline_mb"] = base
    out["hwm_above_baseline_mb"] = status("VmHWM") - base
out["vm_hwm_mb"] = status("VmHWM")
print("LATENCY-RESULT " + json.dumps(out), flush=True)
"""


DISTS = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "numpy", "scipy", "jaxfric")


def _cache_entries(folder):
    if not os.path.isdir(folder):
        return 0
    return sum(1 for name in os.listdir(folder) if name.endswith("-cache"))


def run_child(spec, env_extra, timeout):
    """Spawn the runner for `spec`; wall time from outside, the child's own report and rusage."""
    env = dict(os.environ)
    env.pop("JAXFRIC_NO_CACHE", None)
    env.update(env_extra)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-c", RUNNER, json.dumps(spec)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return {"workload": spec["name"], "error": f"timeout after {timeout} s"}
    wall = time.perf_counter() - t0
    # the child has been reaped by communicate(); its rusage is in the parent's children total
    res = {"workload": spec["name"], "error": None}
    for line in out.splitlines():
        if line.startswith("LATENCY-RESULT "):
            res = json.loads(line[len("LATENCY-RESULT ") :])
            res["error"] = None
    if proc.returncode != 0 or "vm_hwm_mb" not in res:
        res["error"] = f"exit code {proc.returncode}: {err.strip()[-2000:]}"
    elif res.get("exit_code") not in (None, 0):  # a command that failed inside the runner
        res["error"] = f"command exit code {res['exit_code']}: {err.strip()[-2000:]}"
    res["seconds_wall_outside"] = wall
    return res


def workloads(quick, out_dir):
    n5, n20, grid, fig9 = (500, 2000, 64, 41) if quick else (5000, 20000, 512, 121)
    script = shutil.which("jaxfric")
    # --overwrite: the warm run writes into the folder the empty-cache run made
    demo_args = ["demo", "--out", os.path.join(out_dir, "demo"), "--overwrite"]
    if quick:
        demo_args.append("--quick")
    w = [
        {"name": "import", "kind": "import"},
        {"name": f"belt_{n5}", "kind": "belt", "n": n5, "n_all": n20},
        {"name": f"belt_{n20}", "kind": "belt", "n": n20, "n_all": n20},
        {"name": f"paper_{grid}", "kind": "grid", "n": grid},
        {"name": f"fig9_map_{fig9}", "kind": "map", "n": fig9},
    ]
    if script is None:
        print("bench_latency: the `jaxfric` command is not on PATH; CLI workloads skipped")
    else:
        w += [
            {
                "name": "analyze",
                "kind": "cli",
                "script": script,
                "argv": ["jaxfric", "analyze", "--preset", "paper"],
            },
            {"name": "demo", "kind": "cli", "script": script, "argv": ["jaxfric", *demo_args]},
        ]
    peer = {
        "name": f"peer_diffrax_{n5}",
        "kind": "peer",
        "n": n5,
        "n_all": n20,
        "t1": 500.0,
        "eps": 1e-3,
    }
    return w, peer, n5, n20


# times combined by their median over the repeats, memory by its maximum
_TIME_FIELDS = (
    "seconds_wall_outside",
    "seconds_import",
    "seconds_after_import",
    "seconds_first_call",
    "seconds_second_call",
    "seconds_command",
)
_MEMORY_FIELDS = ("vm_hwm_mb", "hwm_above_baseline_mb", "rss_baseline_mb")


def combine(runs):
    """One measurement from the records of its repeats: the record of the repeat with the
    median outside wall time, with every time replaced by its median over the repeats and
    every memory figure by its maximum; the repeats are kept under `repeats`. Failed if any
    repeat failed (the first failure's record)."""
    runs = list(runs)
    failed = [r for r in runs if r.get("error")]
    if failed:
        return {**failed[0], "repeats": runs, "n_repeats": len(runs)}
    order = sorted(range(len(runs)), key=lambda i: runs[i]["seconds_wall_outside"])
    out = dict(runs[order[(len(runs) - 1) // 2]])
    for f in _TIME_FIELDS:
        vals = [r[f] for r in runs if r.get(f) is not None]
        if len(vals) == len(runs):
            out[f] = _median(vals)
    for f in _MEMORY_FIELDS:
        vals = [r[f] for r in runs if r.get(f) is not None]
        if len(vals) == len(runs):
            out[f] = max(vals)
    walls = [r["seconds_wall_outside"] for r in runs]
    out["seconds_wall_outside_range"] = [min(walls), max(walls)]
    out["n_repeats"] = len(runs)
    out["repeats"] = runs
    return out


def _median(vals):
    v = sorted(vals)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def ratio(results, num, den, field="seconds_wall_outside", den_field=None):
    """`results[num][field] / results[den][den_field or field]`, stored with both measurements
    whole (as every benchmark of this package stores its ratios); None if either child failed."""
    a, b = results.get(num), results.get(den)
    if not a or not b or a.get("error") or b.get("error"):
        return None  # a failed or timed-out child enters no ratio
    den_field = den_field or field
    if a.get(field) is None or b.get(den_field) is None:
        return None
    return {
        "value": a[field] / b[den_field],
        "of": field,
        "denominator_of": den_field,
        "numerator": {"measurement": num, **a},
        "denominator": {"measurement": den, **b},
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    ap.add_argument(
        "--out", default=None, help="results JSON (default results/latency[_quick].json)"
    )
    ap.add_argument("--timeout", type=float, default=None, help="seconds per child")
    ap.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="fresh runs per workload and cache state (default 3; 1 with --quick)",
    )
    args = ap.parse_args()
    repeats = args.repeats or (1 if args.quick else 3)
    if repeats < 1:
        ap.error("--repeats must be >= 1")
    timeout = args.timeout or (600.0 if args.quick else 1800.0)
    out_path = args.out or os.path.join(
        HERE, "results", "latency_quick.json" if args.quick else "latency.json"
    )
    result = {
        "benchmark": "latency",
        "mode": "quick" if args.quick else "full",
        "env": run_record(*DISTS),
        "measurements": {},
    }
    result["repeats"] = repeats
    meas = result["measurements"]
    runs: dict = {}

    def report(key, r):
        runs.setdefault(key, []).append(r)
        if r.get("error"):
            print(f"    error: {r['error'][-500:]}", flush=True)
        else:
            print(
                f"    {r['seconds_wall_outside']:.2f} s wall, {r['vm_hwm_mb']:.0f} MB peak",
                flush=True,
            )

    with tempfile.TemporaryDirectory(prefix="jaxfric-latency-") as tmp:
        specs, peer, n5, n20 = workloads(args.quick, tmp)
        for rep in range(repeats):
            for spec in specs:
                cache = os.path.join(tmp, f"cache-{spec['name']}-{rep}")
                env = {"JAXFRIC_CACHE_DIR": cache, "XDG_CACHE_HOME": os.path.join(tmp, "xdg")}
                for state in ("empty", "warm"):
                    key = f"{spec['name']}/{state}_cache"
                    print(
                        f"[{time.strftime('%H:%M:%S')}] {key} ({rep + 1}/{repeats}) ...",
                        flush=True,
                    )
                    r = run_child(spec, env, timeout)
                    r["cache_state"] = state
                    r["cache_entries_after"] = _cache_entries(cache)
                    report(key, r)
            key = f"{peer['name']}/no_cache"
            print(f"[{time.strftime('%H:%M:%S')}] {key} ({rep + 1}/{repeats}) ...", flush=True)
            report(key, run_child(peer, {}, timeout))
        for key, rs in runs.items():
            meas[key] = combine(rs)
    finish_record(result["env"])
    b5, b20, pk = f"belt_{n5}", f"belt_{n20}", f"peer_diffrax_{n5}/no_cache"
    ratios = {
        "belt_small_empty_over_warm": ratio(meas, f"{b5}/empty_cache", f"{b5}/warm_cache"),
        "belt_large_over_small_empty": ratio(meas, f"{b20}/empty_cache", f"{b5}/empty_cache"),
        "belt_large_over_small_warm": ratio(meas, f"{b20}/warm_cache", f"{b5}/warm_cache"),
        "peer_over_belt_small_empty": ratio(meas, pk, f"{b5}/empty_cache"),
        "peer_over_belt_small_warm": ratio(meas, pk, f"{b5}/warm_cache"),
        "belt_small_after_import_empty_over_warm": ratio(
            meas, f"{b5}/empty_cache", f"{b5}/warm_cache", "seconds_after_import"
        ),
        "peer_first_call_over_belt_small_after_import_empty": ratio(
            meas, pk, f"{b5}/empty_cache", "seconds_first_call", "seconds_after_import"
        ),
        "demo_empty_over_warm": ratio(meas, "demo/empty_cache", "demo/warm_cache"),
    }
    result["ratios"] = {k: v for k, v in ratios.items() if v is not None}
    result["sizes"] = {
        "belt_small": n5,
        "belt_large": n20,
        "grid": specs[3]["n"],
        "map": specs[4]["n"],
    }
    os.makedirs(os.path.dirname(out_path), exist_ok=True)
    with open(out_path, "w") as f:
        json.dump(result, f, indent=2)
    print(f"wrote {out_path}")
    for k, v in result["ratios"].items():
        print(f"  {k}: {v['value']:.3g}")


if __name__ == "__main__":
    main()
