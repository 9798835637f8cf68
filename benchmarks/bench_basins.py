"""Basins of attraction: jaxfric's exact fast path against the exact brute-force reference and
against the peers' kind of brute force (diffrax vmap over diffeqsolve, Tsit5 + PID controller,
tanh-regularised switch, fixed long horizon, then thresholding of the final state).

Cases
1. 512 x 512 grid of the paper example at D = 0.04 (subcritical: steady sliding inside an
   unstable cycle, stick-slip outside).
2. 5000 uniform samples of the paper example at D = 0.037 (closer to the Hopf border: slower
   creeping near the unstable cycle) -> basin fractions with standard errors.

The exact brute-force reference (`method="brute"`) labels every state of both cases (a random
subset with --quick); the diffrax baseline runs on a random subset of the same states (size
stored) and its cost is extrapolated per state. Timings: compile/warm-up once, then min (and
median) over repeats of the labelling; the attractor search is reported separately.

Also: a grid-size scaling series (time per state, lane steps per state), the 512 x 512 map on
two host devices (a subprocess with `--xla_force_host_platform_device_count=2`), and the
4096 x 4096 map in a subprocess (time, peak RSS from `resource.getrusage`; 1024 x 1024 in the
same kind of subprocess for comparison; 2048 x 2048 plus extrapolation if 4096 x 4096 exceeds
the time limit). The machine (CPU model, cores, load averages at start and end) and the
versions are stored with the results.

    python benchmarks/bench_basins.py            # everything -> results/basins.json
    python benchmarks/bench_basins.py --quick    # small subsets -> results/basins_quick.json
    python benchmarks/bench_basins.py --big-only # only the large-grid subprocess runs
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time

import jax


jax.config.update("jax_enable_x64", True)

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from _machine import cpu_model

import jaxfric as jf


HERE = os.path.dirname(os.path.abspath(__file__))


def peers_baseline(osc, states, *, t1, eps, rtol=1e-6, atol=1e-8, fp_tol=0.02):
    """diffrax vmap(diffeqsolve): Tsit5, PID, sign(w) -> tanh(w / eps), horizon t1; label by
    thresholding the final state: near (xi_S, 0) -> steady sliding, else stick-slip (or the
    stable sliding cycle when one exists and the final amplitude is near it)."""
    xs = float(osc.steady_state())

    def f(t, y, args):
        xi, v = y
        w = osc.V0 - v
        mu = osc.law(jnp.abs(w))
        return (v, -2 * osc.D * v - xi + jnp.tanh(w / eps) * mu)

    term = diffrax.ODETerm(f)

    @eqx.filter_jit
    def solve(y0):
        def one(y):
            sol = diffrax.diffeqsolve(
                term,
                diffrax.Tsit5(),
                0.0,
                t1,
                0.05,
                (y[0], y[1]),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                max_steps=2_000_000,
                saveat=diffrax.SaveAt(t1=True),
                throw=False,
            )
            return sol.ys[0][-1], sol.ys[1][-1], sol.stats["num_steps"]

        return jax.vmap(one)(y0)

    y0 = jnp.asarray(states)
    solve(y0[:2])  # compile
    t0 = time.perf_counter()
    xi, v, steps = jax.block_until_ready(solve(y0))
    el = time.perf_counter() - t0
    r = np.hypot(np.asarray(xi) - xs, np.asarray(v))
    lab = np.where(r < fp_tol, jf.STEADY_SLIDING, jf.STICK_SLIP)
    return lab, el, int(np.max(np.asarray(steps)))


def time_labels(fn, repeat, stats=None):
    fn()  # compile + warm up
    walls, cpus = [], []
    out = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    if stats is not None:
        stats.update(wall_all=walls, wall_median=float(np.median(walls)), cpu_min=min(cpus))
    return out, min(walls)


def machine():
    return {
        "cpu_model": cpu_model(),
        "nproc": os.cpu_count(),
        "os": platform.platform(),
    }


def case_grid(n, n_ref, n_peer, repeat, rng, t1, eps, peer_batches=()):
    osc = jf.BeltOscillator.paper_example(D=0.04)
    t0 = time.perf_counter()
    att = jf.find_attractors(osc)
    t_att = time.perf_counter() - t0
    g = jf.basin_grid(osc, (n, n))
    st = {}
    bm, t_fast = time_labels(lambda: jf.basins(osc, g, attractors=att), repeat, st)
    X, Vv = np.meshgrid(g[0], g[1], indexing="ij")
    allstates = np.stack([X.ravel(), Vv.ravel()], -1)
    if n_ref is None or n_ref >= allstates.shape[0]:
        sub = rng.permutation(allstates.shape[0])  # every state (random order for the peer)
    else:
        sub = rng.choice(allstates.shape[0], size=n_ref, replace=False)
    t0 = time.perf_counter()
    att_b = jf.find_attractors(osc, method="brute")
    t_att_b = time.perf_counter() - t0
    t0 = time.perf_counter()
    if len(sub) == allstates.shape[0]:
        ref = jf.basins(osc, g, method="brute", attractors=att_b)
        ref_labels = ref.labels.ravel()[sub]
    else:
        ref = jf.basins(osc, allstates[sub], method="brute", attractors=att_b)
        ref_labels = ref.labels
    t_ref = time.perf_counter() - t0
    fast_sub = bm.labels.ravel()[sub]
    agree_ref = float(np.mean(ref_labels == fast_sub))
    # the peer's cost per state falls with the batch (vmap amortises its loop), so it is timed
    # on growing batches and the largest batch is extrapolated
    peer_series = []
    for m in peer_batches:
        if m < n_peer:
            _, t_m, _ = peers_baseline(osc, allstates[sub[:m]], t1=t1, eps=eps)
            peer_series.append({"states": m, "seconds": t_m, "seconds_per_state": t_m / m})
    psub = sub[:n_peer]
    plab, t_peer, steps = peers_baseline(osc, allstates[psub], t1=t1, eps=eps)
    agree_peer = float(np.mean(plab == bm.labels.ravel()[psub]))
    per_state_peer = t_peer / len(psub)
    peer_series.append(
        {"states": len(psub), "seconds": t_peer, "seconds_per_state": per_state_peer}
    )
    return {
        "case": f"paper example D=0.04, {n}x{n} grid",
        "n_states": n * n,
        "fast_seconds": t_fast,
        "fast_seconds_per_state": t_fast / (n * n),
        "fast_wall_all": st["wall_all"],
        "fast_wall_median": st["wall_median"],
        "fast_cpu_seconds_min": st["cpu_min"],
        "chunk_size": bm.info["chunk_size"],
        "attractor_search_seconds_incl_compile": t_att,
        "fractions": {jf.label_name(k): v for k, v in bm.fractions.items()},
        "reference_subset": len(sub),
        "reference_attractor_search_seconds_incl_compile": t_att_b,
        "reference_seconds_incl_compile": t_ref,
        "reference_lane_steps": ref.info["lane_iterations"],
        "reference_label_agreement": agree_ref,
        "reference_mismatches": int(np.sum(ref_labels != fast_sub)),
        "reference_unresolved": int(np.sum(ref_labels == jf.UNRESOLVED)),
        "peer_subset": len(psub),
        "peer_seconds": t_peer,
        "peer_batch_series": peer_series,
        "peer_max_steps": steps,
        "peer_horizon": t1,
        "peer_eps": eps,
        "peer_seconds_extrapolated_full": per_state_peer * n * n,
        "speedup_vs_peer": per_state_peer * n * n / t_fast,
        "peer_label_agreement_with_exact": agree_peer,
        "min_disturbance_exact": bm.min_disturbance_exact,
        "lane_steps": bm.info["lane_iterations"],
        "speedup_vs_reference": t_ref / len(sub) * n * n / t_fast,
    }


def case_samples(n, n_ref, n_peer, repeat, rng, t1, eps, peer_batches=()):
    osc = jf.BeltOscillator.paper_example(D=0.037)
    att = jf.find_attractors(osc)
    xg, vg = jf.basin_grid(osc, (2, 2))
    s = jf.UniformSamples(n=n, x_range=(xg[0], xg[-1]), v_range=(vg[0], vg[-1]), seed=1)
    st = {}
    bm, t_fast = time_labels(lambda: jf.basins(osc, s, attractors=att), repeat, st)
    states = bm.states
    sub = rng.permutation(n) if n_ref is None else rng.choice(n, size=min(n_ref, n), replace=False)
    t0 = time.perf_counter()
    ref = jf.basins(osc, states[sub], method="brute")
    t_ref = time.perf_counter() - t0
    psub = sub[:n_peer]
    plab, t_peer, steps = peers_baseline(osc, states[psub], t1=t1, eps=eps)
    per_state_peer = t_peer / len(psub)
    fr, se = bm.fractions, bm.fraction_stderr
    return {
        "case": f"paper example D=0.037, {n} uniform samples",
        "n_states": n,
        "fast_seconds": t_fast,
        "fast_seconds_per_state": t_fast / n,
        "fast_wall_all": st["wall_all"],
        "fast_wall_median": st["wall_median"],
        "fast_cpu_seconds_min": st["cpu_min"],
        "fractions": {jf.label_name(k): [fr[k], se[k]] for k in fr},
        "unstable_cycle_amplitude": [c.section_amplitude for c in att.cycles],
        "reference_subset": len(sub),
        "reference_seconds_incl_compile": t_ref,
        "reference_label_agreement": float(np.mean(ref.labels == bm.labels[sub])),
        "reference_mismatches": int(np.sum(ref.labels != bm.labels[sub])),
        "peer_subset": len(psub),
        "peer_seconds": t_peer,
        "peer_max_steps": steps,
        "peer_seconds_extrapolated_full": per_state_peer * n,
        "speedup_vs_peer": per_state_peer * n / t_fast,
        "peer_label_agreement_with_exact": float(np.mean(plab == bm.labels[psub])),
        "speedup_vs_reference": t_ref / len(sub) * n / t_fast,
    }


def case_scaling(sizes, repeat):
    """Time per state as the grid grows (same oscillator and attractors, default chunking)."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    att = jf.find_attractors(osc)
    out = []
    for n in sizes:
        g = jf.basin_grid(osc, (n, n))
        st = {}
        bm, t = time_labels(lambda: jf.basins(osc, g, attractors=att), repeat, st)
        r = {
            "n": n,
            "n_states": n * n,
            "seconds": t,
            "seconds_median": st["wall_median"],
            "us_per_state": t / (n * n) * 1e6,
            "cpu_us_per_state": st["cpu_min"] / (n * n) * 1e6,
            "lane_steps_per_state": bm.info["lane_iterations"] * min(4096, n * n) / (n * n),
            "chunks": bm.info["n_chunks"],
            "load_after": os.getloadavg(),
        }
        print(json.dumps(r))
        out.append(r)
    return out


def vm_hwm_mb():
    """Peak resident set of this process image (VmHWM of /proc/self/status, MB): unlike
    `ru_maxrss`, which Linux carries over `execve` from the forking parent, it starts afresh."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def case_big(n):
    """Run in a subprocess: the n x n map from scratch, time and peak RSS of this process."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    rss_start = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    hwm_start = vm_hwm_mb()
    t0 = time.perf_counter()
    att = jf.find_attractors(osc)
    t_att = time.perf_counter() - t0
    g = jf.basin_grid(osc, (n, n))
    jf.basins(osc, jf.basin_grid(osc, (512, 512)), attractors=att)  # compile (one chunk shape)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    hwm0 = vm_hwm_mb()
    t0 = time.perf_counter()
    bm = jf.basins(osc, g, attractors=att, progress=sys.stderr.isatty())
    el = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    hwm1 = vm_hwm_mb()
    return {
        "case": f"paper example D=0.04, {n}x{n} grid (subprocess)",
        "n_states": n * n,
        "devices": bm.info["devices"],
        "seconds_after_compile": el,
        "us_per_state": el / (n * n) * 1e6,
        "attractor_search_seconds_incl_compile": t_att,
        "peak_rss_MB_at_start": rss_start,
        "peak_rss_MB_after_compile": rss0,
        "peak_rss_MB_end": rss1,
        "rss_note": "ru_maxrss (getrusage) includes the parent's peak, inherited over execve; "
        "VmHWM is this process image's own peak",
        "vm_hwm_MB_after_imports": hwm_start,
        "vm_hwm_MB_after_compile": hwm0,
        "vm_hwm_MB_end": hwm1,
        "labels_MB": bm.labels.nbytes / 2**20,
        "chunk_size": bm.info["chunk_size"],
        "n_chunks": bm.info["n_chunks"],
        "lane_steps_per_state": bm.info["lane_iterations"] * 4096 / (n * n),
        "fractions": {jf.label_name(k): v for k, v in bm.fractions.items()},
        "load_end": os.getloadavg(),
    }


def run_child(args, timeout, env_extra=None):
    env = dict(os.environ)
    env.update(env_extra or {})
    t0 = time.perf_counter()
    try:
        p = subprocess.run(
            [sys.executable, os.path.abspath(__file__), *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return None, time.perf_counter() - t0
    if p.returncode != 0:
        print(p.stderr[-3000:], file=sys.stderr)
        return None, time.perf_counter() - t0
    return json.loads(p.stdout.strip().splitlines()[-1]), time.perf_counter() - t0


def case_two_devices(n, repeat):
    """Run in a subprocess started with two host devices: the n x n map sharded over both."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    att = jf.find_attractors(osc)
    g = jf.basin_grid(osc, (n, n))
    st = {}
    bm, t = time_labels(lambda: jf.basins(osc, g, attractors=att), repeat, st)
    return {
        "case": f"paper example D=0.04, {n}x{n} grid, 2 host devices (subprocess)",
        "n_states": n * n,
        "devices": bm.info["devices"],
        "seconds": t,
        "seconds_median": st["wall_median"],
        "us_per_state": t / (n * n) * 1e6,
        "labels_sha256": __import__("hashlib").sha256(bm.labels.tobytes()).hexdigest(),
        "load_end": os.getloadavg(),
    }


def peer_scaling(sizes, t1, eps):
    """The diffrax baseline on growing batches of the 512 x 512 grid's states (random order, seed
    0 as in the main run); a fit t(m) = a + b m (vmap: every batch step costs a fixed overhead
    plus a per-state part) extrapolates it to the whole grid."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    g = jf.basin_grid(osc, (512, 512))
    X, Vv = np.meshgrid(g[0], g[1], indexing="ij")
    allstates = np.stack([X.ravel(), Vv.ravel()], -1)
    sub = np.random.default_rng(0).permutation(allstates.shape[0])
    rows = []
    for m in sizes:
        _, t_m, steps = peers_baseline(osc, allstates[sub[:m]], t1=t1, eps=eps)
        rows.append({"states": m, "seconds": t_m, "seconds_per_state": t_m / m, "max_steps": steps})
        print(json.dumps(rows[-1]))
    m = np.array([r["states"] for r in rows], float)
    t = np.array([r["seconds"] for r in rows])
    b, a = np.polyfit(m, t, 1)
    return {
        "rows": rows,
        "fit_overhead_seconds": float(a),
        "fit_seconds_per_state": float(b),
        "fit_max_rel_residual": float(np.max(np.abs(a + b * m - t) / t)),
        "extrapolated_seconds_512x512": float(a + b * 512 * 512),
        "loadavg_end": os.getloadavg(),
    }


def big_runs(big_n, timeout):
    out = {}
    r, _ = run_child(["--child-big", "1024"], timeout)
    out["rss_reference_1024"] = r
    print(json.dumps(r))
    r, wall = run_child(["--child-big", str(big_n)], timeout)
    if r is not None:
        out["big"] = r
    else:
        out["big_timeout_seconds"] = timeout
        out["big_failed_n"] = big_n
        r2, _ = run_child(["--child-big", str(big_n // 2)], timeout)
        out["big_half"] = r2
        if r2 is not None:
            out["big_extrapolated_seconds"] = r2["us_per_state"] * 1e-6 * big_n * big_n
    print(json.dumps(out.get("big", out.get("big_half"))))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--big-only", action="store_true", help="only the large-grid subprocesses")
    ap.add_argument("--no-big", action="store_true", help="skip the large-grid subprocesses")
    ap.add_argument("--big-n", type=int, default=4096)
    ap.add_argument("--big-timeout", type=float, default=600.0)
    ap.add_argument("--n", type=int, default=512)
    ap.add_argument("--n-peer", type=int, default=2048, help="states for the diffrax baseline")
    ap.add_argument(
        "--peer-scaling",
        default=None,
        help="only: diffrax baseline on batches of these sizes (comma separated) of the 512 x 512 "
        "grid, fit and extrapolation, merged into results/basins.json",
    )
    ap.add_argument("--child-big", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-2dev", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_big is not None:
        print(json.dumps(case_big(args.child_big)))
        return
    if args.child_2dev is not None:
        print(json.dumps(case_two_devices(args.child_2dev, repeat=3)))
        return
    if args.peer_scaling is not None:
        path = os.path.join(HERE, "results", "basins.json")
        with open(path) as f:
            res = json.load(f)
        ps = {"loadavg_start": os.getloadavg()}
        ps.update(peer_scaling([int(s) for s in args.peer_scaling.split(",")], 600.0, 1e-3))
        t_fast = res["grid"]["fast_seconds"]
        ps["speedup_vs_peer_fit"] = ps["extrapolated_seconds_512x512"] / t_fast
        res["peer_scaling"] = ps
        with open(path, "w") as f:
            json.dump(res, f, indent=1)
        print(json.dumps(ps, indent=1))
        return
    rng = np.random.default_rng(0)
    import jaxlib

    env = {
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "diffrax": diffrax.__version__,
        "equinox": eqx.__version__,
        "numpy": np.__version__,
        "devices": [str(d) for d in jax.devices()],
        "dtype": "float64",
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        "machine": machine(),
        "loadavg_start": os.getloadavg(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    print(env)
    res = {"env": env}
    name = "basins_quick.json" if args.quick else "basins.json"
    path = os.path.join(HERE, "results", name)
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)

    keep = {}
    if args.no_big and not args.quick and os.path.exists(path):
        with open(path) as f:
            old = json.load(f)
        big_keys = ("rss_reference_1024", "big", "big_half", "big_extrapolated_seconds")
        keep = {k: old[k] for k in big_keys if k in old}
        if keep:
            keep["big_runs_from"] = {k: old["env"].get(k) for k in ("started_utc", "loadavg_start")}

    def save():
        res.update(keep)
        res["env"]["loadavg_end"] = os.getloadavg()
        with open(path, "w") as f:
            json.dump(res, f, indent=1)

    if not args.big_only:
        if args.quick:
            kw = dict(n_ref=1024, n_peer=32, repeat=1, t1=600.0, eps=1e-3)
            n = min(args.n, 256)
        else:
            kw = dict(n_ref=None, n_peer=args.n_peer, repeat=3, t1=600.0, eps=1e-3)
            n = args.n
        r1 = case_grid(n, rng=rng, peer_batches=(128, 512), **kw)
        print(json.dumps(r1, indent=1))
        res["grid"] = r1
        save()
        r2 = case_samples(5000, rng=rng, **kw)
        print(json.dumps(r2, indent=1))
        res["samples"] = r2
        save()
        if not args.quick:
            res["scaling"] = case_scaling([128, 256, 512, 1024], repeat=2)
            save()
            r, _ = run_child(
                ["--child-2dev", str(n)],
                args.big_timeout,
                {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"},
            )
            if r is not None:
                import hashlib

                own = jf.basins(
                    jf.BeltOscillator.paper_example(D=0.04),
                    jf.basin_grid(jf.BeltOscillator.paper_example(D=0.04), (n, n)),
                ).labels
                r["labels_identical_to_one_device"] = (
                    r.pop("labels_sha256") == hashlib.sha256(own.tobytes()).hexdigest()
                )
                r["speedup_vs_one_device"] = res["grid"]["fast_seconds"] / r["seconds"]
            res["two_devices"] = r
            print(json.dumps(r))
            save()
    if not args.quick and not args.no_big:
        if args.big_only and os.path.exists(path):
            with open(path) as f:
                res = {**json.load(f), **{k: v for k, v in res.items() if k != "env"}}
        res.update(big_runs(args.big_n, args.big_timeout))
        save()


if __name__ == "__main__":
    main()
