"""Basins of attraction: jaxfric's exact fast path against the exact brute-force reference and
against the peers' kind of brute force, every comparison on the same states, in one run.

Peers
- diffrax `jax.vmap(diffeqsolve)`, Tsit5 + PID controller, `sign(w) -> tanh(w/eps)`, a fixed
  long horizon, then thresholding of the final state (what pyBasin's JAX solver does); compiled
  and warmed by a first call on the very states it is then timed on.
- pyBasin itself (GPL: imported only when installed, never vendored, never a dependency) on its
  friction case 1, `BeltOscillator(D=0.05, V0=1.5, ExponentialDecay(0.5, 0.5, 2))` over
  x in [-2, 2], v in [0, 2]: first call and warm calls on the same states, labels compared
  state by state. Without pyBasin the case runs with the diffrax peer at pyBasin's settings.

Cases
1. 512 x 512 grid of the paper example at D = 0.04 (steady sliding inside an unstable cycle,
   stick-slip outside): the map's time; brute-force reference on every state (two calls: the
   first compiles); the diffrax peer and jaxfric on the same random subset of the grid.
2. 5000 uniform samples of the paper example at D = 0.037 (closer to the Hopf border).
3. The pyBasin friction case (above).
4. Grid-size scaling, the 512 x 512 map on two host devices (subprocess), and the 1024^2 and
   4096^2 maps in fresh subprocesses with their own peak memory (VmHWM).

Timings: a first call (compile + run, reported) and then min / median over repeats at the same
shape. A ratio is formed only between measurements on the same states, and is stored with both.

    python benchmarks/bench_basins.py            # everything -> results/basins.json
    python benchmarks/bench_basins.py --quick    # small sizes -> results/basins_quick.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time

import jax


jax.config.update("jax_enable_x64", True)

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from _machine import finish_record, load_average, ratio, run_record, vm_hwm_mb

import jaxfric as jf
from jaxfric._basins._codes import label_name  # until the labels are an enumeration


HERE = os.path.dirname(os.path.abspath(__file__))
DISTS = ("jax", "jaxlib", "diffrax", "equinox", "numpy", "pybasin")


def belt_case():
    """pyBasin's friction case 1 in jaxfric's terms."""
    return jf.BeltOscillator(D=0.05, V0=1.5, law=jf.ExponentialDecay(0.5, 0.5, 2))


# ====================================================================== timing
def timed(fn, repeat):
    """First call (compile + run) and `repeat` further calls at the same shape."""
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    walls, cpus = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return out, {
        "first_call_seconds": first,
        "seconds": min(walls),
        "seconds_median": float(np.median(walls)),
        "wall_all": walls,
        "cpu_seconds_min": min(cpus),
        "repeat": repeat,
    }


def measurement(name, states, t, **extra):
    """One timing record; `states` says which states it ran on."""
    return {"name": name, "states": states, **t, **extra}


# ====================================================================== peers
def diffrax_peer(osc, *, t1, eps, rtol=1e-6, atol=1e-8, fp_tol=0.02, dt0=0.05):
    """diffrax vmap(diffeqsolve): Tsit5, PID, sign(w) -> tanh(w/eps), horizon t1; label by
    thresholding the final state: near (xi_S, 0) -> steady sliding, else stick-slip."""
    xs = float(osc.steady_state())

    def f(t, y, args):
        xi, v = y
        w = osc.V0 - v
        return (v, -2 * osc.D * v - xi + jnp.tanh(w / eps) * osc.law(jnp.abs(w)))

    term = diffrax.ODETerm(f)

    @eqx.filter_jit
    def solve(y0):
        def one(y):
            sol = diffrax.diffeqsolve(
                term,
                diffrax.Tsit5(),
                0.0,
                t1,
                dt0,
                (y[0], y[1]),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                max_steps=2_000_000,
                saveat=diffrax.SaveAt(t1=True),
                throw=False,
            )
            return (
                sol.ys[0][-1],
                sol.ys[1][-1],
                sol.stats["num_steps"],
                sol.result == diffrax.RESULTS.successful,
            )

        return jax.vmap(one)(y0)

    def label(states):
        xi, v, steps, ok = jax.block_until_ready(solve(jnp.asarray(states)))
        r = np.hypot(np.asarray(xi) - xs, np.asarray(v))
        lab = np.where(r < fp_tol, jf.STEADY_SLIDING, jf.STICK_SLIP)
        return lab, int(np.max(np.asarray(steps))), bool(np.all(np.asarray(ok)))

    settings = (
        f"vmap(diffeqsolve) Tsit5, PIDController(rtol={rtol}, atol={atol}), tanh(w/{eps}), "
        f"dt0={dt0}, t1={t1}, final-state threshold {fp_tol}"
    )
    return label, settings


def run_peer(osc, states, repeat, **kw):
    label, settings = diffrax_peer(osc, **kw)
    (lab, steps, ok), t = timed(lambda: label(states), repeat)
    return lab, measurement(
        "diffrax tanh peer",
        f"{len(states)} states",
        t,
        settings=settings,
        max_steps=steps,
        all_success=ok,
        valid=ok,
        warmed_at_timed_shape=True,
    )


def pybasin_peer(states, repeat):
    """pyBasin on the belt case at the states given, if it is installed: its JAX solver and
    KNN classifier with its own settings for this case. Returns (labels or None, record)."""
    try:
        import pybasin  # noqa: F401  (GPL: optional, import only)
    except ImportError as e:
        return None, {"available": False, "reason": f"not installed ({e})"}
    rec = {"available": True, "version": _dist_version("pybasin")}
    try:
        import torch
        from pybasin.basin_stability_estimator import BasinStabilityEstimator
        from pybasin.feature_extractors.jax_feature_extractor import JaxFeatureExtractor
        from pybasin.jax_ode_system import JaxODESystem
        from pybasin.predictors.knn_classifier import KNNClassifier
        from pybasin.sampler import Sampler
        from pybasin.solvers import JaxSolver
        from sklearn.neighbors import KNeighborsClassifier

        osc = belt_case()
        D, V0 = float(osc.D), float(osc.V0)
        mu_inf, dmu, alpha = 0.5, 0.5, 2.0

        class Belt(JaxODESystem):
            # the tanh-regularised belt oscillator, written here from the model equations
            def ode(self, t, y):
                w = V0 - y[1]
                mu = mu_inf + dmu * jnp.exp(-alpha * jnp.abs(w))
                return jnp.array([y[1], -y[0] - 2 * D * y[1] + jnp.tanh(50.0 * w) * mu])

            def get_str(self):
                return "jaxfric belt case (tanh 50 w)"

        fixed = torch.as_tensor(np.asarray(states), dtype=torch.float64)

        class Fixed(Sampler):
            # the benchmark's own states, so that labels compare state by state
            def __init__(self):
                super().__init__(min_limits=[-2.0, 0.0], max_limits=[2.0, 2.0], device="cpu")

            def sample(self, n):
                return fixed[:n]

        params = {}

        def make():
            return BasinStabilityEstimator(
                n=len(states),
                ode_system=Belt(params),
                sampler=Fixed(),
                solver=JaxSolver(
                    time_span=(0, 500),
                    n_steps=500,
                    device="cpu",
                    rtol=1e-8,
                    atol=1e-6,
                    use_cache=False,
                ),
                feature_extractor=JaxFeatureExtractor(time_steady=400.0, normalize=False),
                cluster_classifier=KNNClassifier(
                    classifier=KNeighborsClassifier(n_neighbors=1),
                    template_y0=[[0.1, 0.1], [2.0, 2.0]],
                    labels=["FP", "LC"],
                    ode_params=params,
                ),
            )

        holder = {}

        def run():
            bse = make()
            bse.estimate_bs()
            holder["bse"] = bse
            return bse

        bse, t = timed(run, repeat)
        lab = _pybasin_labels(holder["bse"])
        rec.update(measurement("pyBasin", f"{len(states)} states", t, valid=lab is not None))
        return lab, rec
    except Exception as e:  # an API this adapter does not know: recorded, enters no ratio
        rec.update(failed=repr(e)[:2000], valid=False)
        return None, rec


def _pybasin_labels(bse):
    """pyBasin's per-state labels mapped to jaxfric codes (FP -> steady sliding, LC -> stick-
    slip), or None if this version does not expose them."""
    for path in (("solution", "labels"), ("labels",), ("y_pred",)):
        obj = bse
        try:
            for p in path:
                obj = getattr(obj, p)
        except AttributeError:
            continue
        lab = np.asarray(obj)
        return np.where(lab == "FP", jf.STEADY_SLIDING, jf.STICK_SLIP)
    return None


def _dist_version(name):
    import importlib.metadata

    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


# ====================================================================== cases
def grid_states(g):
    X, V = np.meshgrid(g[0], g[1], indexing="ij")
    return np.stack([X.ravel(), V.ravel()], -1)


def compare_labels(a, b):
    return {
        "states": int(len(a)),
        "equal": int(np.sum(a == b)),
        "agreement": float(np.mean(a == b)),
        "mismatches": int(np.sum(a != b)),
    }


def case_grid(n, cfg, rng):
    osc = jf.BeltOscillator.paper_example(D=0.04)
    t0 = time.perf_counter()
    att = jf.find_attractors(osc)
    t_att = time.perf_counter() - t0
    g = jf.basin_grid(osc, (n, n))
    bm, t_map = timed(lambda: jf.basins(osc, g, attractors=att), cfg["repeat"])
    allstates = grid_states(g)
    labels = bm.labels.ravel()
    out = {
        "case": f"paper example D=0.04, {n}x{n} grid",
        "n_states": n * n,
        "attractor_search_seconds_incl_compile": t_att,
        "fast_map": measurement("jaxfric fast, whole grid", f"all {n * n}", t_map),
        "chunk_size": bm.info["chunk_size"],
        "lane_steps": bm.info["lane_iterations"],
        "fractions": {label_name(k): v for k, v in bm.fractions.items()},
        "min_disturbance_exact": bm.min_disturbance_exact,
    }

    # exact brute-force reference: every state (a random subset in quick mode), two calls
    att_b = jf.find_attractors(osc, method="brute")
    if cfg["n_ref"] is None:
        sub = np.arange(n * n)
        ref_fn = lambda: jf.basins(osc, g, method="brute", attractors=att_b)
        fast_on_sub = out["fast_map"]
    else:
        sub = rng.choice(n * n, size=cfg["n_ref"], replace=False)
        ref_fn = lambda: jf.basins(osc, allstates[sub], method="brute", attractors=att_b)
        _, t_fs = timed(lambda: jf.basins(osc, allstates[sub], attractors=att), cfg["repeat"])
        fast_on_sub = measurement("jaxfric fast, reference states", f"{len(sub)} of the grid", t_fs)
    ref, t_ref = timed(ref_fn, 1)
    ref_labels = ref.labels.ravel()
    out["reference"] = measurement("jaxfric brute", fast_on_sub["states"], t_ref)
    out["reference_labels"] = compare_labels(ref_labels, labels[sub])
    out["reference_labels"]["unresolved"] = int(np.sum(ref_labels == jf.UNRESOLVED))
    out["speedup_vs_reference"] = ratio(out["reference"], fast_on_sub, "seconds")

    # the diffrax peer and jaxfric on the same random subset
    psub = rng.permutation(n * n)[: cfg["n_peer"]]
    plab, peer = run_peer(osc, allstates[psub], cfg["peer_repeat"], t1=cfg["peer_t1"], eps=1e-3)
    _, t_fp = timed(lambda: jf.basins(osc, allstates[psub], attractors=att), cfg["repeat"])
    fast_p = measurement("jaxfric fast, peer states", f"{len(psub)} of the grid", t_fp)
    out["peer"] = peer
    out["fast_on_peer_states"] = fast_p
    out["peer_labels_vs_exact"] = compare_labels(plab, labels[psub])
    out["speedup_vs_peer"] = ratio(peer, fast_p, "seconds")
    return out


def case_samples(n, cfg, rng):
    osc = jf.BeltOscillator.paper_example(D=0.037)
    att = jf.find_attractors(osc)
    xg, vg = jf.basin_grid(osc, (2, 2))
    s = jf.UniformSamples(
        n=n, x_range=(xg[0], xg[-1]), v_range=(vg[0], vg[-1]), key=jax.random.key(1)
    )
    bm, t_fast = timed(lambda: jf.basins(osc, s, attractors=att), cfg["repeat"])
    states = bm.states
    fast = measurement("jaxfric fast", f"all {n} samples", t_fast)
    if cfg["n_ref"] is None:
        sub, fast_ref = np.arange(n), fast
    else:
        sub = rng.choice(n, size=min(cfg["n_ref"], n), replace=False)
        _, t_fs = timed(lambda: jf.basins(osc, states[sub], attractors=att), cfg["repeat"])
        fast_ref = measurement("jaxfric fast, reference states", f"{len(sub)} samples", t_fs)
    ref, t_ref = timed(lambda: jf.basins(osc, states[sub], method="brute"), 1)
    out = {
        "case": f"paper example D=0.037, {n} uniform samples",
        "n_states": n,
        "fast": fast,
        "fractions": {
            label_name(k): [bm.fractions[k], bm.fraction_stderr[k]] for k in bm.fractions
        },
        "unstable_cycle_amplitude": [c.section_amplitude for c in att.cycles],
        "reference": measurement(
            "jaxfric brute (attractor search included)", fast_ref["states"], t_ref
        ),
        "reference_labels": compare_labels(ref.labels, bm.labels[sub]),
    }
    out["speedup_vs_reference"] = ratio(out["reference"], fast_ref, "seconds")
    psub = (
        sub[: cfg["n_peer"]] if len(sub) >= cfg["n_peer"] else rng.permutation(n)[: cfg["n_peer"]]
    )
    plab, peer = run_peer(osc, states[psub], cfg["peer_repeat"], t1=cfg["peer_t1"], eps=1e-3)
    _, t_fp = timed(lambda: jf.basins(osc, states[psub], attractors=att), cfg["repeat"])
    out["peer"] = peer
    out["fast_on_peer_states"] = measurement(
        "jaxfric fast, peer states", f"{len(psub)} samples", t_fp
    )
    out["peer_labels_vs_exact"] = compare_labels(plab, bm.labels[psub])
    out["speedup_vs_peer"] = ratio(peer, out["fast_on_peer_states"], "seconds")
    return out


def case_pybasin(n, cfg):
    """pyBasin's friction case 1: jaxfric (first call incl. attractor search, then warm),
    the exact brute reference, pyBasin if installed, and diffrax at pyBasin's settings."""
    osc = belt_case()
    rng = np.random.default_rng(0)
    states = np.stack([rng.uniform(-2.0, 2.0, n), rng.uniform(0.0, 2.0, n)], -1)
    t0 = time.perf_counter()
    att = jf.find_attractors(osc)
    t_att = time.perf_counter() - t0
    bm, t_fast = timed(lambda: jf.basins(osc, states, attractors=att), cfg["repeat"])
    fast = measurement("jaxfric fast", f"{n} states", t_fast)
    fast["first_call_seconds_incl_attractor_search"] = t_fast["first_call_seconds"] + t_att
    ref, t_ref = timed(lambda: jf.basins(osc, states, method="brute"), 1)
    out = {
        "case": "pyBasin friction case 1: BeltOscillator(D=0.05, V0=1.5, ExponentialDecay(0.5, 0.5, 2)), "
        f"x in [-2, 2], v in [0, 2], {n} uniform states (numpy seed 0)",
        "n_states": n,
        "fast": fast,
        "attractor_search_seconds_incl_compile": t_att,
        "fractions": {label_name(k): v for k, v in bm.fractions.items()},
        "reference": measurement("jaxfric brute", f"{n} states", t_ref),
        "reference_labels": compare_labels(ref.labels, bm.labels),
    }
    plab, peer = run_peer(osc, states, cfg["peer_repeat"], t1=500.0, eps=0.02, rtol=1e-8, atol=1e-6)
    peer["name"] = "diffrax tanh peer at pyBasin's settings"
    out["diffrax_peer"] = peer
    out["diffrax_peer_labels_vs_exact"] = compare_labels(plab, bm.labels)
    out["speedup_vs_diffrax_peer"] = ratio(peer, fast, "seconds")
    lab, py = pybasin_peer(states, cfg["peer_repeat"])
    out["pybasin"] = py
    if lab is not None and len(lab) == n:
        out["pybasin_labels_vs_exact"] = compare_labels(lab, bm.labels)
        out["speedup_vs_pybasin"] = ratio(py, fast, "seconds")
    return out


def case_scaling(sizes, repeat):
    """Time per state as the grid grows (same oscillator and attractors, default chunking)."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    att = jf.find_attractors(osc)
    out = []
    for n in sizes:
        g = jf.basin_grid(osc, (n, n))
        bm, t = timed(lambda: jf.basins(osc, g, attractors=att), repeat)
        r = measurement(
            f"{n}x{n}",
            f"all {n * n}",
            t,
            n=n,
            us_per_state=t["seconds"] / (n * n) * 1e6,
            cpu_us_per_state=t["cpu_seconds_min"] / (n * n) * 1e6,
            lane_steps_per_state=bm.info["lane_iterations"] * min(4096, n * n) / (n * n),
            chunks=bm.info["n_chunks"],
            load_after=load_average(),
        )
        print(json.dumps(r), flush=True)
        out.append(r)
    return out


def case_big(n):
    """Run in a subprocess: the n x n map from scratch; time and this process's own peak."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    hwm_start = vm_hwm_mb()
    t0 = time.perf_counter()
    att = jf.find_attractors(osc)
    t_att = time.perf_counter() - t0
    g = jf.basin_grid(osc, (n, n))
    jf.basins(osc, jf.basin_grid(osc, (512, 512)), attractors=att)  # compile (one chunk shape)
    hwm0 = vm_hwm_mb()
    t0 = time.perf_counter()
    bm = jf.basins(osc, g, attractors=att, progress=sys.stderr.isatty())
    el = time.perf_counter() - t0
    return {
        "case": f"paper example D=0.04, {n}x{n} grid (subprocess)",
        "n_states": n * n,
        "devices": bm.info["devices"],
        "seconds_after_compile": el,
        "us_per_state": el / (n * n) * 1e6,
        "attractor_search_seconds_incl_compile": t_att,
        "vm_hwm_MB_after_imports": hwm_start,
        "vm_hwm_MB_after_compile": hwm0,
        "vm_hwm_MB": vm_hwm_mb(),
        "labels_MB": bm.labels.nbytes / 2**20,
        "chunk_size": bm.info["chunk_size"],
        "n_chunks": bm.info["n_chunks"],
        "lane_steps_per_state": bm.info["lane_iterations"] * 4096 / (n * n),
        "fractions": {label_name(k): v for k, v in bm.fractions.items()},
        "load_end": load_average(),
    }


def case_two_devices(n, repeat):
    """Run in a subprocess started with two host devices: the n x n map sharded over both."""
    osc = jf.BeltOscillator.paper_example(D=0.04)
    att = jf.find_attractors(osc)
    g = jf.basin_grid(osc, (n, n))
    bm, t = timed(lambda: jf.basins(osc, g, attractors=att), repeat)
    return measurement(
        f"{n}x{n}, 2 host devices",
        f"all {n * n}",
        t,
        devices=bm.info["devices"],
        us_per_state=t["seconds"] / (n * n) * 1e6,
        labels_sha256=hashlib.sha256(bm.labels.tobytes()).hexdigest(),
        load_end=load_average(),
    )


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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-big", action="store_true", help="skip the large-grid subprocesses")
    ap.add_argument("--big-n", type=int, default=4096)
    ap.add_argument("--big-timeout", type=float, default=900.0)
    ap.add_argument("--n", type=int, default=512)
    ap.add_argument("--child-big", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--child-2dev", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_big is not None:
        print(json.dumps(case_big(args.child_big)))
        return
    if args.child_2dev is not None:
        print(json.dumps(case_two_devices(args.child_2dev, repeat=3)))
        return
    rng = np.random.default_rng(0)
    env = run_record(*DISTS)
    env["devices"] = [str(d) for d in jax.devices()]
    env["dtype"] = "float64"
    print(json.dumps(env), flush=True)
    if args.quick:
        cfg = dict(n_ref=1024, n_peer=256, repeat=1, peer_repeat=1, peer_t1=600.0, n_py=256)
        n = min(args.n, 128)
    else:
        cfg = dict(n_ref=None, n_peer=2048, repeat=3, peer_repeat=2, peer_t1=600.0, n_py=2000)
        n = args.n
    res = {"env": env, "mode": "quick" if args.quick else "full", "config": cfg}
    name = "basins_quick.json" if args.quick else "basins.json"
    path = os.path.join(HERE, "results", name)
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)

    def save():
        finish_record(env)
        with open(path, "w") as f:
            json.dump(res, f, indent=1, default=float)

    t_start = time.perf_counter()
    for key, fn in (
        ("grid", lambda: case_grid(n, cfg, rng)),
        ("samples", lambda: case_samples(5000 if not args.quick else 1000, cfg, rng)),
        ("pybasin_case", lambda: case_pybasin(cfg["n_py"], cfg)),
    ):
        res[key] = fn()
        print(json.dumps(res[key], default=float), flush=True)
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
            own = jf.basins(
                jf.BeltOscillator.paper_example(D=0.04),
                jf.basin_grid(jf.BeltOscillator.paper_example(D=0.04), (n, n)),
            ).labels
            r["labels_identical_to_one_device"] = (
                r.pop("labels_sha256") == hashlib.sha256(own.tobytes()).hexdigest()
            )
            # the ratio keeps a copy of the measurement (not the dict that will hold it)
            r["speedup_vs_one_device"] = ratio(res["grid"]["fast_map"], dict(r), "seconds")
        res["two_devices"] = r
        save()
        if not args.no_big:
            for key, m in (("big_1024", 1024), ("big", args.big_n)):
                r, wall = run_child(["--child-big", str(m)], args.big_timeout)
                res[key] = r if r is not None else {"failed_or_timeout_seconds": wall, "n": m}
                print(json.dumps(res[key]), flush=True)
                save()
    res["total_seconds"] = time.perf_counter() - t_start
    save()
    print("wrote", path)


if __name__ == "__main__":
    main()
