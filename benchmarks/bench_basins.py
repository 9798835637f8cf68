"""Basins of attraction: jaxfric's exact fast path against the exact brute-force reference and
against the peers' kind of brute force (diffrax vmap over diffeqsolve, Tsit5 + PID controller,
tanh-regularised switch, fixed long horizon, then thresholding of the final state).

Cases
1. 512 x 512 grid of the paper example at D = 0.04 (subcritical: steady sliding inside an
   unstable cycle, stick-slip outside).
2. 5000 uniform samples of the paper example at D = 0.037 (closer to the Hopf border: slower
   creeping near the unstable cycle) -> basin fractions with standard errors.

The exact brute-force reference (`method="brute"`) and the diffrax baseline run on random
subsets of the same states (sizes printed and stored); the diffrax cost is extrapolated per
state. Timings: compile/warm-up once, then min over repeats of the labelling (the attractor
search is reported separately).

    python benchmarks/bench_basins.py            # default sizes
    python benchmarks/bench_basins.py --quick    # small subsets (CI)
    python benchmarks/bench_basins.py --big      # also 4096 x 4096 (time, peak RSS)
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time

import jax


jax.config.update("jax_enable_x64", True)

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np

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


def time_labels(fn, repeat):
    fn()  # compile + warm up
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def case_grid(n, n_ref, n_peer, repeat, rng, t1, eps):
    osc = jf.BeltOscillator.paper_example(D=0.04)
    t0 = time.perf_counter()
    att = jf.find_attractors(osc)
    t_att = time.perf_counter() - t0
    g = jf.basin_grid(osc, (n, n))
    bm, t_fast = time_labels(lambda: jf.basins(osc, g, attractors=att), repeat)
    X, Vv = np.meshgrid(g[0], g[1], indexing="ij")
    allstates = np.stack([X.ravel(), Vv.ravel()], -1)
    sub = rng.choice(allstates.shape[0], size=min(n_ref, allstates.shape[0]), replace=False)
    t0 = time.perf_counter()
    att_b = jf.find_attractors(osc, method="brute")
    ref = jf.basins(osc, allstates[sub], method="brute", attractors=att_b)
    t_ref = time.perf_counter() - t0
    fast_sub = bm.labels.ravel()[sub]
    agree_ref = float(np.mean(ref.labels == fast_sub))
    psub = sub[:n_peer]
    plab, t_peer, steps = peers_baseline(osc, allstates[psub], t1=t1, eps=eps)
    agree_peer = float(np.mean(plab == bm.labels.ravel()[psub]))
    per_state_peer = t_peer / len(psub)
    return {
        "case": f"paper example D=0.04, {n}x{n} grid",
        "n_states": n * n,
        "fast_seconds": t_fast,
        "fast_seconds_per_state": t_fast / (n * n),
        "attractor_search_seconds_incl_compile": t_att,
        "fractions": {jf.label_name(k): v for k, v in bm.fractions.items()},
        "reference_subset": len(sub),
        "reference_seconds_incl_compile": t_ref,
        "reference_label_agreement": agree_ref,
        "reference_mismatches": int(np.sum(ref.labels != fast_sub)),
        "reference_unresolved": int(np.sum(ref.labels == jf.UNRESOLVED)),
        "peer_subset": len(psub),
        "peer_seconds": t_peer,
        "peer_max_steps": steps,
        "peer_horizon": t1,
        "peer_eps": eps,
        "peer_seconds_extrapolated_full": per_state_peer * n * n,
        "speedup_vs_peer": per_state_peer * n * n / t_fast,
        "peer_label_agreement_with_exact": agree_peer,
        "min_disturbance_exact": bm.min_disturbance_exact,
        "lane_iterations": bm.info["lane_iterations"],
    }


def case_samples(n, n_ref, n_peer, repeat, rng, t1, eps):
    osc = jf.BeltOscillator.paper_example(D=0.037)
    att = jf.find_attractors(osc)
    xg, vg = jf.basin_grid(osc, (2, 2))
    s = jf.UniformSamples(n=n, x_range=(xg[0], xg[-1]), v_range=(vg[0], vg[-1]), seed=1)
    bm, t_fast = time_labels(lambda: jf.basins(osc, s, attractors=att), repeat)
    states = bm.states
    sub = rng.choice(n, size=min(n_ref, n), replace=False)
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
    }


def case_big(n):
    osc = jf.BeltOscillator.paper_example(D=0.04)
    att = jf.find_attractors(osc)
    g = jf.basin_grid(osc, (n, n))
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    bm = jf.basins(osc, g, attractors=att, progress=sys.stderr.isatty())
    el = time.perf_counter() - t0
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "case": f"paper example D=0.04, {n}x{n} grid",
        "n_states": n * n,
        "seconds_incl_compile": el,
        "seconds_per_state": el / (n * n),
        "peak_rss_MB_before": rss0,
        "peak_rss_MB_after": rss1,
        "chunk_size": bm.info["chunk_size"],
        "fractions": {jf.label_name(k): v for k, v in bm.fractions.items()},
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--big", action="store_true", help="also 4096 x 4096 (bounded memory)")
    ap.add_argument("--big-only", action="store_true")
    ap.add_argument("--n", type=int, default=512)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    env = {
        "jax": jax.__version__,
        "diffrax": diffrax.__version__,
        "devices": [str(d) for d in jax.devices()],
        "dtype": "float64",
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
    }
    print(env)
    res = {"env": env}
    if not args.big_only:
        if args.quick:
            kw = dict(n_ref=1024, n_peer=32, repeat=1, t1=600.0, eps=1e-3)
            n = min(args.n, 256)
        else:
            kw = dict(n_ref=8192, n_peer=128, repeat=2, t1=600.0, eps=1e-3)
            n = args.n
        r1 = case_grid(n, rng=rng, **kw)
        print(json.dumps(r1, indent=1))
        r2 = case_samples(5000, rng=rng, **kw)
        print(json.dumps(r2, indent=1))
        res["grid"] = r1
        res["samples"] = r2
        name = "basins_quick.json" if args.quick else "basins.json"
        os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
        with open(os.path.join(HERE, "results", name), "w") as f:
            json.dump(res, f, indent=1)
    if args.big or args.big_only:
        r3 = case_big(4096)
        print(json.dumps(r3, indent=1))
        with open(os.path.join(HERE, "results", "basins_big.json"), "w") as f:
            json.dump({"env": env, "big": r3}, f, indent=1)


if __name__ == "__main__":
    main()
