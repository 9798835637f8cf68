"""The batched integrator `jf.simulate`: throughput, accuracy, compile time, memory, devices.

All measurements are taken in ONE run on the same inputs: the paper example at D = 0.03
(steady sliding unstable, every trajectory ends in stick-slip) and initial states drawn
uniformly over the phase-plane box `xi in xi_S +- 1.5`, `xi' in [-1.5, 1.5]`, seed 0; every
subset below is a prefix of the same state array.

1. Throughput scan (horizon `t1_scan`, dt = 0.01, final state only): trajectory-steps per
   second, `N * (t1_scan / dt) / run_seconds` (nominal fixed-step count; event sub-steps of the
   exact switch are extra work it has to absorb), for N = 1e2 ... 1e6, float32 and float64,
   - `exact`:   jf.simulate(switch="exact")  (the default: Filippov, located events, analytic stick)
   - `smooth`:  jf.simulate(switch="smooth", eps)
   - `ceiling`: a plain structure-of-arrays `lax.scan` RK4 of the same smoothed model written
                here (no clocks, modes, statistics or checks): the speed ceiling.
   Both jaxfric and the ceiling process N in the same balanced chunks (<= 65536 lanes).
   Compile time = first call - best of the repeated calls. The N = 1e6 points run in a
   subprocess each, which also reports its peak RSS (`ru_maxrss`).
2. Accuracy and peers (horizon `t1_acc`, several stick phases per trajectory, float64):
   error of the final state against a tight reference (scipy DOP853, rtol 1e-12, event-driven
   with analytic stick phases; cross-checked against jf.simulate DP5 at dt = 1e-3) and cost per
   trajectory of
   - jaxfric exact (RK4 and DP5, dt = 0.01; float32 too), smooth, the ceiling;
   - jaxfric exact at coarser steps (RK4, DP5): for each peer setting, the cheapest jaxfric
     setting at least as accurate as the peer gives the "equal or better accuracy" speedup;
   - (b) diffrax `jax.vmap` over `diffeqsolve`, Tsit5 + PIDController, sign(w) -> tanh(w/eps),
     the loosest setting on all states, the tighter ones on a prefix subset, extrapolated per
     trajectory (the vmapped loop runs until its slowest lane is done);
   - (c) scipy `solve_ivp` with a terminal event on w = 0 and a Python stick/slip loop, one
     trajectory at a time, on a small subset, extrapolated per trajectory.
3. Devices: a subprocess with `XLA_FLAGS=--xla_force_host_platform_device_count=2` times
   jf.simulate with `devices=1` and `devices=2` on the same states.

The machine is shared: ratios are measured in one run, interleaved (best of repeats), and the
load average is recorded at start and end.

    python benchmarks/bench_integrator.py            # full run  -> results/integrator.json
    python benchmarks/bench_integrator.py --quick    # CI size   -> results/integrator_quick.json
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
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
import jax.lax as lax
import jax.numpy as jnp
import numpy as np
import scipy
from _machine import cpu_model
from scipy.integrate import solve_ivp

import jaxfric as jf


HERE = os.path.dirname(os.path.abspath(__file__))
D_PAPER = 0.03
DT = 0.01
EPS_SMOOTH = 0.01  # smoothed switch width: RK4 at dt = 0.01 is stable for eps >~ 0.003
CHUNK = 65536
SEED = 0
DTYPES = {"float32": jnp.float32, "float64": jnp.float64}


# ====================================================================== inputs
def make_osc():
    return jf.BeltOscillator.paper_example(D=D_PAPER)


def make_states(n):
    """The first n states of the common input set (float64 numpy, shape (n, 2))."""
    osc = make_osc()
    xs = float(osc.steady_state())
    rng = np.random.default_rng(SEED)
    # draw in blocks so that a prefix does not depend on the total size
    out = []
    left = n
    while left > 0:
        m = min(left, 1 << 16)
        u = rng.uniform(size=(1 << 16, 2))[:m]
        out.append(np.stack([xs - 1.5 + 3.0 * u[:, 0], -1.5 + 3.0 * u[:, 1]], -1))
        left -= m
    return np.concatenate(out, 0)


def chunk_for(n):
    """Balanced chunks of at most CHUNK lanes (no padding waste), used by every method."""
    k = -(-n // CHUNK)
    c = -(-n // k)
    return c + (c % 2)  # even, so that two devices split it


# ====================================================================== methods
def simulate_fn(osc, y0, t1, switch, *, solver="rk4", dt=DT, devices=None):
    chunk = chunk_for(y0.shape[0])
    kw = dict(dt=dt, switch=switch, eps=EPS_SMOOTH, solver=solver, chunk_size=chunk)
    if devices is not None:
        kw["devices"] = devices

    def run():
        sol = jf.simulate(osc, y0, t1, **kw)
        return jax.block_until_ready(sol)

    return run


def make_ceiling(osc, dtype, t1, dt=DT, eps=EPS_SMOOTH):
    """Plain SoA lax.scan RK4 of the smoothed model (cubic C^1 sign of width eps, as
    jf.smooth_sign), friction law written out here: mu(w) = mu_inf + dmu exp(-alpha w)."""
    law = osc.law
    D, V0 = (jnp.asarray(float(x), dtype) for x in (osc.D, osc.V0))
    mu_inf, dmu, alpha = (jnp.asarray(float(x), dtype) for x in (law.mu_inf, law.dmu, law.alpha))
    h = jnp.asarray(dt, dtype)
    n_steps = int(round(t1 / dt))

    def accel(x, v):
        w = V0 - v
        u = w / eps
        inside = jnp.abs(u) < 1
        ui = jnp.where(inside, u, 0.0)
        sgn = jnp.where(inside, 1.5 * ui - 0.5 * ui**3, jnp.sign(w))
        return -2 * D * v - x + sgn * (mu_inf + dmu * jnp.exp(-alpha * jnp.abs(w)))

    @jax.jit
    def run_chunk(x, v):
        def step(c, _):
            x, v = c
            k1x, k1v = v, accel(x, v)
            k2x = v + 0.5 * h * k1v
            k2v = accel(x + 0.5 * h * k1x, k2x)
            k3x = v + 0.5 * h * k2v
            k3v = accel(x + 0.5 * h * k2x, k3x)
            k4x = v + h * k3v
            k4v = accel(x + h * k3x, k4x)
            x = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            return (x, v), None

        (x, v), _ = lax.scan(step, (x, v), None, length=n_steps)
        return x, v

    def run_on(y0):
        chunk = chunk_for(y0.shape[0])
        outs = []
        for s in range(0, y0.shape[0], chunk):
            part = y0[s : s + chunk]
            m = part.shape[0]
            if m < chunk:
                part = jnp.concatenate([part, jnp.broadcast_to(part[:1], (chunk - m, 2))])
            x, v = run_chunk(part[:, 0], part[:, 1])
            outs.append(jnp.stack([x[:m], v[:m]], -1))
        return jax.block_until_ready(jnp.concatenate(outs) if len(outs) > 1 else outs[0])

    return run_on


def diffrax_fn(osc, t1, eps, rtol, atol, max_steps=1_000_000):
    """(b) the peers' way: vmap over diffeqsolve, Tsit5 + PID, tanh-regularised switch."""
    law = osc.law
    D, V0 = float(osc.D), float(osc.V0)

    def f(t, y, args):
        xi, v = y
        w = V0 - v
        return (v, -2 * D * v - xi + jnp.tanh(w / eps) * law(jnp.abs(w)))

    term = diffrax.ODETerm(f)

    @eqx.filter_jit
    def solve(y0):
        def one(y):
            sol = diffrax.diffeqsolve(
                term,
                diffrax.Tsit5(),
                0.0,
                t1,
                DT,
                (y[0], y[1]),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                max_steps=max_steps,
                saveat=diffrax.SaveAt(t1=True),
                throw=False,
            )
            return (
                jnp.stack([sol.ys[0][-1], sol.ys[1][-1]]),
                sol.stats["num_steps"],
                sol.result == diffrax.RESULTS.successful,
            )

        return jax.vmap(one)(y0)

    return lambda y0: jax.block_until_ready(solve(y0))


def scipy_event_driven(osc, y0, t1, *, method, rtol, atol):
    """(c) and the reference: solve_ivp on the smooth slip field with a terminal event on
    w = 0, the stick test there, analytic stick phases (xi' = V0 until xi + 2 D V0 = mu(0))."""
    D, V0 = float(osc.D), float(osc.V0)
    law = osc.law
    mu_inf, dmu, alpha = float(law.mu_inf), float(law.dmu), float(law.alpha)
    mu0 = mu_inf + dmu
    xi, v = float(y0[0]), float(y0[1])
    t = 0.0
    first_stick, n_sticks, nfev = math.inf, 0, 0

    def at_zero(xi):
        r = xi + 2 * D * V0
        return 0 if abs(r) <= mu0 else (1 if r > mu0 else -1)

    w = V0 - v
    mode = 1 if w > 0 else (-1 if w < 0 else at_zero(xi))
    if mode == 0:
        first_stick, n_sticks = 0.0, 1
    while t < t1:
        if mode == 0:
            v = V0
            t_exit = t + (mu0 - 2 * D * V0 - xi) / V0
            if t_exit >= t1:
                xi += V0 * (t1 - t)
                t = t1
                break
            xi, t, mode = mu0 - 2 * D * V0, t_exit, 1
            continue
        s = float(mode)

        def f(tt, y, s=s):
            return [
                y[1],
                -2 * D * y[1]
                - y[0]
                # (trial points past the event may have s w << 0: clamp against overflow)
                + s * (mu_inf + dmu * math.exp(min(-alpha * s * (V0 - y[1]), 700.0))),
            ]

        def ev(tt, y, s=s):
            return s * (V0 - y[1])

        ev.terminal = True
        ev.direction = -1
        sol = solve_ivp(f, (t, t1), [xi, v], method=method, rtol=rtol, atol=atol, events=ev)
        nfev += sol.nfev
        if sol.status == 1:
            t = float(sol.t_events[0][0])
            xi, v = float(sol.y_events[0][0][0]), V0
            m = at_zero(xi)
            if m == 0:
                n_sticks += 1
                first_stick = min(first_stick, t)
                mode = 0
            else:
                mode = -mode
        elif sol.status == 0:
            t = t1
            xi, v = float(sol.y[0, -1]), float(sol.y[1, -1])
        else:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return np.array([xi, V0 if mode == 0 else v]), first_stick, n_sticks, nfev


# ====================================================================== timing helpers
def now_load():
    return [round(x, 2) for x in os.getloadavg()]


def rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def time_interleaved(fns, repeat):
    """First call (compile + run) of each, then `repeat` rounds over all; best run time."""
    first, best, out = {}, {}, {}
    for k, fn in fns.items():
        t0 = time.perf_counter()
        out[k] = fn()
        first[k] = time.perf_counter() - t0
        best[k] = math.inf
    for _ in range(repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            out[k] = fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    return first, best, out


def final_states(out):
    if isinstance(out, jf.Solution):
        return np.asarray(out.y1, np.float64)
    if isinstance(out, tuple):
        return np.asarray(out[0], np.float64)
    return np.asarray(out, np.float64)


def err_stats(y, y_ref):
    e = np.max(np.abs(y - y_ref), axis=-1)
    return {"max": float(np.max(e)), "median": float(np.median(e))}


# ====================================================================== subprocess children
def child_main(spec):
    """One measurement in a fresh process; prints one JSON line."""
    osc = make_osc()
    n, t1, dtype = spec["n"], spec["t1"], DTYPES[spec["dtype"]]
    y0 = jnp.asarray(make_states(n), dtype)
    res = {"spec": spec, "devices": [str(d) for d in jax.devices()], "rss_MB_after_setup": rss_mb()}
    if spec["task"] == "big":
        # warm-up (= compile) on one chunk of the same shape, then one timed run of all N
        chunk = chunk_for(n)
        if spec["method"] == "ceiling":
            run_all = make_ceiling(osc, dtype, t1)
            warm = lambda: run_all(y0[:chunk])
            run = lambda: run_all(y0)
        else:
            warm_sim = simulate_fn(osc, y0[:chunk], t1, spec["method"])
            warm = warm_sim
            run = simulate_fn(osc, y0, t1, spec["method"])
        t0 = time.perf_counter()
        warm()
        t_warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = run()
        t_run = time.perf_counter() - t0
        # the warm-up compiled and ran one chunk: compile ~ warm-up - (chunk share of the run)
        res.update(
            run_seconds=t_run,
            warmup_seconds=t_warm,
            compile_seconds_est=max(t_warm - t_run * chunk / n, 0.0),
            chunk=chunk,
            peak_rss_MB=rss_mb(),
        )
        if isinstance(out, jf.Solution):
            res.update(
                all_success=bool(np.all(np.asarray(out.success))),
                stuck_fraction=float(np.mean(np.isfinite(np.asarray(out.first_stick_time)))),
                mean_accepted_steps=float(np.mean(np.asarray(out.n_steps))),
            )
        res["finite_fraction"] = float(np.mean(np.isfinite(final_states(out))))
    elif spec["task"] == "devices":
        fns = {
            f"{sw}_dev{d}": simulate_fn(osc, y0, t1, sw, devices=d)
            for sw in spec["switches"]
            for d in (1, 2)
        }
        first, best, out = time_interleaved(fns, spec["repeat"])
        steps = n * round(t1 / DT)
        res["runs"] = {
            k: {
                "run_seconds": best[k],
                "compile_seconds": max(first[k] - best[k], 0.0),
                "traj_steps_per_s": steps / best[k],
            }
            for k in fns
        }
        res["speedup_2_vs_1"] = {
            sw: best[f"{sw}_dev1"] / best[f"{sw}_dev2"] for sw in spec["switches"]
        }
        res["max_abs_diff_2_vs_1"] = {
            sw: float(
                np.max(np.abs(final_states(out[f"{sw}_dev2"]) - final_states(out[f"{sw}_dev1"])))
            )
            for sw in spec["switches"]
        }
        res["peak_rss_MB"] = rss_mb()
    print("CHILD-JSON " + json.dumps(res), flush=True)


def run_child(spec, extra_env=None, timeout=1800):
    env = dict(os.environ)
    env.update(extra_env or {})
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--child", json.dumps(spec)],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    wall = time.perf_counter() - t0
    for line in p.stdout.splitlines():
        if line.startswith("CHILD-JSON "):
            r = json.loads(line[len("CHILD-JSON ") :])
            r["wall_seconds_incl_startup"] = wall
            return r
    raise RuntimeError(f"child {spec} failed (rc {p.returncode}):\n{p.stderr[-3000:]}")


# ====================================================================== benchmark parts
def throughput_scan(osc, Ns, n_big, t1, repeat, big_methods, log):
    n_steps = round(t1 / DT)
    rows = []
    for n in Ns:
        y64 = make_states(n)
        if n >= n_big:
            for dname in DTYPES:
                for method in big_methods:
                    spec = dict(task="big", n=n, t1=t1, dtype=dname, method=method)
                    r = run_child(spec)
                    rows.append(
                        dict(
                            N=n,
                            dtype=dname,
                            method=method,
                            run_seconds=r["run_seconds"],
                            compile_seconds=r["compile_seconds_est"],
                            compile_note="estimated: one-chunk warm-up minus its share of the run",
                            traj_steps_per_s=n * n_steps / r["run_seconds"],
                            subprocess=True,
                            peak_rss_MB=r["peak_rss_MB"],
                            rss_MB_after_setup=r["rss_MB_after_setup"],
                            **{
                                k: r[k]
                                for k in ("stuck_fraction", "mean_accepted_steps", "all_success")
                                if k in r
                            },
                        )
                    )
                    log(rows[-1])
            continue
        for dname, dtype in DTYPES.items():
            y0 = jnp.asarray(y64, dtype)
            ceil = make_ceiling(osc, dtype, t1)
            fns = {
                "exact": simulate_fn(osc, y0, t1, "exact"),
                "smooth": simulate_fn(osc, y0, t1, "smooth"),
                "ceiling": lambda ceil=ceil, y0=y0: ceil(y0),
            }
            first, best, out = time_interleaved(fns, repeat)
            for method in fns:
                row = dict(
                    N=n,
                    dtype=dname,
                    method=method,
                    run_seconds=best[method],
                    compile_seconds=max(first[method] - best[method], 0.0),
                    traj_steps_per_s=n * n_steps / best[method],
                    subprocess=False,
                )
                o = out[method]
                if isinstance(o, jf.Solution):
                    row["stuck_fraction"] = float(
                        np.mean(np.isfinite(np.asarray(o.first_stick_time)))
                    )
                    row["mean_accepted_steps"] = float(np.mean(np.asarray(o.n_steps)))
                    row["all_success"] = bool(np.all(np.asarray(o.success)))
                rows.append(row)
                log(row)
    return rows


def linearity(rows, n_min):
    """Slope of log(run time) against log(N) for N >= n_min, per (dtype, method)."""
    out = {}
    for dname in DTYPES:
        for method in ("exact", "smooth", "ceiling"):
            pts = [
                (r["N"], r["run_seconds"])
                for r in rows
                if r["dtype"] == dname and r["method"] == method and r["N"] >= n_min
            ]
            if len(pts) >= 2:
                n, t = np.log(np.array(pts)).T
                slope = float(np.polyfit(n, t, 1)[0])
                per = {int(a): b / a for a, b in pts}
                out[f"{method}_{dname}"] = {
                    "slope_log_time_vs_log_N": slope,
                    "seconds_per_trajectory": {str(k): v for k, v in per.items()},
                    "N_range": [int(min(per)), int(max(per))],
                }
    return out


def accuracy_and_peers(osc, cfg, log):
    t1 = cfg["t1_acc"]
    n_acc, n_ref, n_sp = cfg["n_acc"], cfg["n_ref"], cfg["n_scipy"]
    y64 = make_states(n_acc)
    res = {"t1": t1, "dt": DT, "n_jaxfric": n_acc, "n_reference": n_ref}

    # --- tight reference (scipy DOP853 rtol 1e-12, event-driven), cross-checked
    t0 = time.perf_counter()
    ref = [
        scipy_event_driven(osc, y64[i], t1, method="DOP853", rtol=1e-12, atol=1e-14)
        for i in range(n_ref)
    ]
    res["reference_seconds"] = time.perf_counter() - t0
    y_ref = np.array([r[0] for r in ref])
    ts_ref = np.array([r[1] for r in ref])
    res["reference"] = "scipy solve_ivp DOP853 rtol 1e-12 atol 1e-14, event on w=0, analytic stick"
    res["reference_stick_phases_mean"] = float(np.mean([r[2] for r in ref]))
    res["reference_stuck_fraction"] = float(np.mean(np.isfinite(ts_ref)))
    chk = simulate_fn(osc, jnp.asarray(y64[:n_ref]), t1, "exact", solver="dp5", dt=1e-3)()
    res["reference_cross_check_vs_jaxfric_dp5_dt1e-3"] = err_stats(final_states(chk), y_ref)

    methods = {}

    # --- jaxfric and the ceiling, all n_acc lanes, interleaved
    y_acc = {d: jnp.asarray(y64, t) for d, t in DTYPES.items()}
    ceil64 = make_ceiling(osc, jnp.float64, t1)
    fns = {
        "jaxfric exact rk4 float64": simulate_fn(osc, y_acc["float64"], t1, "exact"),
        "jaxfric exact dp5 float64": simulate_fn(osc, y_acc["float64"], t1, "exact", solver="dp5"),
        "jaxfric exact rk4 float32": simulate_fn(osc, y_acc["float32"], t1, "exact"),
        "jaxfric smooth rk4 float64": simulate_fn(osc, y_acc["float64"], t1, "smooth"),
        "ceiling smooth rk4 float64": lambda: ceil64(y_acc["float64"]),
    }
    fns = {k: f for k, f in fns.items() if cfg["acc_all"] or "dp5" not in k and "float32" not in k}
    # coarser steps: the cheapest jaxfric setting that is at least as accurate as a peer
    for solver, dts in cfg["coarse_dts"].items():
        for dt in dts:
            fns[f"jaxfric exact {solver} float64 dt={dt}"] = simulate_fn(
                osc, y_acc["float64"], t1, "exact", solver=solver, dt=dt
            )
    first, best, out = time_interleaved(fns, cfg["repeat"])
    for k in fns:
        y = final_states(out[k])
        m = {
            "seconds_per_trajectory": best[k] / n_acc,
            "timed_on": n_acc,
            "compile_seconds": max(first[k] - best[k], 0.0),
            "final_state_error": err_stats(y[:n_ref], y_ref),
            "settings": (f"dt={k.split('dt=')[1]}" if "dt=" in k else f"dt={DT}")
            + (f", eps={EPS_SMOOTH}" if "smooth" in k else ""),
        }
        o = out[k]
        if isinstance(o, jf.Solution) and "exact" in k:
            fst = np.asarray(o.first_stick_time, np.float64)[:n_ref]
            both = np.isfinite(fst) & np.isfinite(ts_ref)
            m["first_stick_time_error_max"] = (
                float(np.max(np.abs(fst[both] - ts_ref[both]))) if both.any() else None
            )
            m["stick_count_agrees"] = bool(
                np.all(np.asarray(o.n_sticks)[:n_ref] == np.array([r[2] for r in ref]))
            )
            m["all_success"] = bool(np.all(np.asarray(o.success)))
        methods[k] = m
        log({k: m})

    # --- (b) diffrax
    for name, (eps, rtol, atol, n_sub) in cfg["diffrax_settings"].items():
        n_sub = min(n_sub, n_acc)
        fn = diffrax_fn(osc, t1, eps, rtol, atol)
        y_sub = jnp.asarray(y64[:n_sub])
        # first call compiles for this shape (and runs); the second is timed
        t0 = time.perf_counter()
        fn(y_sub)
        t_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        yb, steps, ok = fn(y_sub)
        t_run = time.perf_counter() - t0
        steps = np.asarray(steps)
        k = f"diffrax {name}"
        methods[k] = {
            "seconds_per_trajectory": t_run / n_sub,
            "timed_on": n_sub,
            "extrapolated": "per trajectory from the subset (vmap over diffeqsolve, float64)"
            if n_sub < n_acc
            else f"no: timed on all {n_acc} states, like jaxfric",
            "compile_seconds": max(t_first - t_run, 0.0),
            "final_state_error": err_stats(
                np.asarray(yb)[: min(n_ref, n_sub)], y_ref[: min(n_ref, n_sub)]
            ),
            "error_on": min(n_ref, n_sub),
            "steps_mean": float(np.mean(steps)),
            "steps_max": int(np.max(steps)),
            "all_success": bool(np.all(np.asarray(ok))),
            "settings": f"Tsit5, PIDController(rtol={rtol}, atol={atol}), tanh(w/{eps}), dt0={DT}",
        }
        log({k: methods[k]})

    # --- (c) scipy
    for name, (method, rtol, atol) in cfg["scipy_settings"].items():
        t0 = time.perf_counter()
        try:
            rs = [
                scipy_event_driven(osc, y64[i], t1, method=method, rtol=rtol, atol=atol)
                for i in range(n_sp)
            ]
        except Exception as e:  # record and go on
            methods[f"scipy {name}"] = {"failed": repr(e)}
            log({f"scipy {name}": repr(e)})
            continue
        t_run = time.perf_counter() - t0
        ys = np.array([r[0] for r in rs])
        fst = np.array([r[1] for r in rs])
        both = np.isfinite(fst) & np.isfinite(ts_ref[:n_sp])
        k = f"scipy {name}"
        methods[k] = {
            "seconds_per_trajectory": t_run / n_sp,
            "timed_on": n_sp,
            "extrapolated": "per trajectory from the subset (Python loop, one trajectory at a time)",
            "final_state_error": err_stats(ys, y_ref[:n_sp]),
            "first_stick_time_error_max": float(np.max(np.abs(fst[both] - ts_ref[:n_sp][both])))
            if both.any()
            else None,
            "nfev_mean": float(np.mean([r[3] for r in rs])),
            "settings": f"solve_ivp {method} rtol={rtol} atol={atol}, events, Python stick/slip loop",
        }
        log({k: methods[k]})
    res["methods"] = methods
    return res


def speedups(acc, peer_prefix, target, jf_default="jaxfric exact rk4 float64"):
    """Speedup over every peer setting (a) of jaxfric's default (exact, RK4, dt = 0.01) and
    (b) of the cheapest jaxfric exact float64 setting (RK4/DP5, any dt measured) whose max
    final-state error is <= the peer's ("at equal or better accuracy": the target)."""
    ms = acc["methods"]
    jd = ms[jf_default]
    cands = {k: m for k, m in ms.items() if k.startswith("jaxfric exact") and "float64" in k}
    out = {}
    for k, m in ms.items():
        if not k.startswith(peer_prefix) or "failed" in m:
            continue
        e_p = m["final_state_error"]["max"]
        ok = {c: cm for c, cm in cands.items() if cm["final_state_error"]["max"] <= e_p}
        d = {
            "peer_error_max": e_p,
            "peer_seconds_per_trajectory": m["seconds_per_trajectory"],
            "speedup_default": m["seconds_per_trajectory"] / jd["seconds_per_trajectory"],
            "default_error_max": jd["final_state_error"]["max"],
        }
        if ok:
            best = min(ok, key=lambda c: ok[c]["seconds_per_trajectory"])
            d.update(
                equal_accuracy_jaxfric=best,
                equal_accuracy_jaxfric_error_max=ok[best]["final_state_error"]["max"],
                speedup_equal_or_better_accuracy=m["seconds_per_trajectory"]
                / ok[best]["seconds_per_trajectory"],
            )
        else:
            d["speedup_equal_or_better_accuracy"] = None
        out[k] = d
    sp = [d["speedup_equal_or_better_accuracy"] for d in out.values()]
    return {
        "per_setting": out,
        "target": f">= {target}x at equal or better accuracy (cheapest jaxfric setting as "
        "accurate as the peer)",
        "min_speedup": min(sp) if sp and None not in sp else None,
        "met": bool(sp) and None not in sp and min(sp) >= target,
    }


def print_tables(path):
    """Markdown tables of a results file (what benchmarks/README.md shows)."""
    with open(path) as f:
        r = json.load(f)
    lines = []
    _p = lines.append
    env = r["env"]
    m = env["machine"]
    _p(
        f"Machine: {m['cpu_model']}, {m['nproc']} CPUs, load average {m['loadavg_start'][0]} at start, {m['loadavg_end'][0]} at end; "
        f"Python {env['python']}, jax {env['jax']}, diffrax {env['diffrax']}, numpy {env['numpy']}, scipy {env['scipy']}. Total {r['total_seconds']:.0f} s.\n"
    )
    cfg = r["config"]
    _p(
        f"### Throughput (t1 = {cfg['t1_scan']}, dt = 0.01, final state only; million trajectory-steps/s; compile s in brackets)\n"
    )
    Ns = sorted({x["N"] for x in r["scan"]})
    by = {(x["N"], x["dtype"], x["method"]): x for x in r["scan"]}
    _p(
        "| N | "
        + " | ".join(
            f"{m} {d}" for d in ("float64", "float32") for m in ("exact", "smooth", "ceiling")
        )
        + " | exact/ceiling f64 | exact/ceiling f32 |"
    )
    _p("|---|" + "---|" * 8)
    for n in Ns:
        cells = []
        for d in ("float64", "float32"):
            for mth in ("exact", "smooth", "ceiling"):
                x = by.get((n, d, mth))
                cells.append(
                    f"{x['traj_steps_per_s'] / 1e6:.2f} ({x['compile_seconds']:.1f})" if x else "-"
                )
        rat = [
            f"{by[(n, d, 'exact')]['traj_steps_per_s'] / by[(n, d, 'ceiling')]['traj_steps_per_s']:.2f}"
            if (n, d, "ceiling") in by
            else "-"
            for d in ("float64", "float32")
        ]
        _p(f"| {n:.0e} | " + " | ".join(cells) + " | " + " | ".join(rat) + " |")
    _p("")
    st = [x for x in r["scan"] if x["method"] == "exact" and x["dtype"] == "float64"]
    _p(
        f"Exact switch at N = {st[-1]['N']:.0e}: {100 * st[-1]['stuck_fraction']:.1f} % of the trajectories stick within t1 = {cfg['t1_scan']}, mean accepted steps {st[-1]['mean_accepted_steps']:.2f} (nominal {round(cfg['t1_scan'] / 0.01)}).\n"
    )
    a = r["accuracy"]
    _p(
        f"### Accuracy and cost per trajectory (t1 = {a['t1']}, float64 unless noted; error = max over {a['n_reference']} reference trajectories of max(|dxi|, |dxi'|) at t1)\n"
    )
    _p(
        f"Reference: {a['reference']}; {100 * a['reference_stuck_fraction']:.0f} % stick, mean {a['reference_stick_phases_mean']:.1f} stick phases per trajectory; cross-check against jaxfric DP5 dt = 1e-3: max difference {a['reference_cross_check_vs_jaxfric_dp5_dt1e-3']['max']:.1e}.\n"
    )
    _p("| method | settings | final-state error (max) | ms per trajectory | timed on | compile s |")
    _p("|---|---|---|---|---|---|")
    for k, x in a["methods"].items():
        if "failed" in x:
            _p(f"| {k} | failed: {x['failed']} | | | | |")
            continue
        c = x.get("compile_seconds")
        _p(
            f"| {k.split(' dt=')[0]} | {x['settings']} | {x['final_state_error']['max']:.1e} | {1e3 * x['seconds_per_trajectory']:.3g} | {x['timed_on']}{' (extrapolated)' if 'extrapolated' in x and not str(x['extrapolated']).startswith('no') else ''} | {'' if c is None else f'{c:.1f}'} |"
        )
    _p("")
    t = r["targets"]
    _p("### Targets\n")
    e = t["exact_vs_ceiling"]
    _p(
        f"- exact >= 0.5 x ceiling: **{'met' if e['met'] else 'not met'}**: {e['ratio_at_largest_N']['float64']:.2f} (float64), {e['ratio_at_largest_N']['float32']:.2f} (float32) at N = {e['largest_N']:.0e}; {e['ratio_long_horizon_float64']:.2f} over the long horizon ({e['long_horizon']})."
    )
    for key, lab in (("vs_diffrax", ">= 10x vs diffrax"), ("vs_scipy", ">= 100x vs scipy")):
        v = t[key]
        parts = []
        for k, d in v["per_setting"].items():
            parts.append(
                f"{k}: {d['speedup_equal_or_better_accuracy']:.0f}x with {d.get('equal_accuracy_jaxfric', '-').replace('jaxfric exact ', '')} (error {d.get('equal_accuracy_jaxfric_error_max', float('nan')):.0e} vs {d['peer_error_max']:.0e}); {d['speedup_default']:.2g}x at the default dt"
                if d["speedup_equal_or_better_accuracy"]
                else f"{k}: no jaxfric setting as accurate"
            )
        _p(
            f"- {lab} at equal or better accuracy: **{'met' if v['met'] else 'not met'}** (min {v['min_speedup']:.1f}x). "
            + "; ".join(parts)
            + "."
        )
    mm = t["memory"]
    _p(
        f"- memory < 2 GB for 1e6: **{'met' if mm['met'] else 'not met'}**: peak RSS "
        + ", ".join(f"{k} {v:.0f} MB" for k, v in mm["peak_rss_MB"].items())
        + f" (N = {mm['N']:.0e}). {mm['note']}"
    )
    li = t["linear_in_N"]
    _p(
        f"- linear in N: **{'met' if li['met'] else 'not met'}**: slopes of log t vs log N "
        + ", ".join(f"{k} {v:.2f}" for k, v in li["slopes"].items())
        + "."
    )
    d = r["devices"]
    _p(
        f"- devices (N = {d['spec']['n']}, exact float64): 2 vs 1 devices speedup {d['speedup_2_vs_1']['exact']:.2f}x, results identical to {d['max_abs_diff_2_vs_1']['exact']:.0e}."
    )
    print("\n".join(lines))


# ====================================================================== main
def machine_info():
    model = cpu_model("?")
    mem = None
    try:
        with open("/proc/meminfo") as f:
            mem = f.readline().split(":", 1)[1].strip()
    except OSError:
        pass
    return {
        "cpu_model": model,
        "nproc": os.cpu_count(),
        "affinity_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "mem_total": mem,
        "loadavg_start": now_load(),
        "platform": platform.platform(),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="CI size (N <= 1e4, short horizons)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--out", help="output file name under benchmarks/results/")
    ap.add_argument("--table", metavar="JSON", help="print the markdown tables of a results file")
    args = ap.parse_args()
    if args.table:
        print_tables(args.table)
        return
    if args.child:
        child_main(json.loads(args.child))
        return

    if args.quick:
        cfg = dict(
            Ns=[100, 1000, 10000],
            n_big=10**9,
            big_methods=[],
            n_mem=10000,
            t1_scan=1.0,
            repeat=2,
            t1_acc=10.0,
            n_acc=512,
            n_ref=4,
            n_scipy=4,
            n_devices=10000,
            devices_repeat=1,
            acc_all=False,
            coarse_dts={"rk4": [0.05, 0.2, 0.5]},
            diffrax_settings={"eps1e-3 rtol1e-6": (1e-3, 1e-6, 1e-8, 512)},
            scipy_settings={"RK45 rtol1e-6": ("RK45", 1e-6, 1e-9)},
        )
    else:
        cfg = dict(
            Ns=[100, 1000, 10000, 100000, 1000000],
            n_big=1000000,
            big_methods=["exact", "ceiling"],
            n_mem=1000000,
            t1_scan=2.0,
            repeat=2,
            t1_acc=30.0,
            n_acc=4096,
            n_ref=16,
            n_scipy=16,
            n_devices=65536,
            devices_repeat=1,
            acc_all=True,
            coarse_dts={"rk4": [0.02, 0.05, 0.1, 0.2, 0.5], "dp5": [0.02, 0.05, 0.1, 0.2, 0.5]},
            diffrax_settings={
                "eps1e-3 rtol1e-6": (1e-3, 1e-6, 1e-8, 4096),
                "eps1e-4 rtol1e-8": (1e-4, 1e-8, 1e-10, 256),
                "eps1e-5 rtol1e-10": (1e-5, 1e-10, 1e-12, 32),
            },
            scipy_settings={
                "RK45 rtol1e-3 (defaults)": ("RK45", 1e-3, 1e-6),
                "RK45 rtol1e-6": ("RK45", 1e-6, 1e-9),
                "DOP853 rtol1e-9": ("DOP853", 1e-9, 1e-12),
            },
        )
    t_start = time.perf_counter()
    osc = make_osc()
    env = {
        "machine": machine_info(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": importlib.metadata.version("jaxlib"),
        "diffrax": diffrax.__version__,
        "equinox": eqx.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "devices": [str(d) for d in jax.devices()],
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
    }
    print(json.dumps(env), flush=True)

    def log(x):
        print(json.dumps(x, default=float), flush=True)

    res = {
        "env": env,
        "config": {k: v for k, v in cfg.items()},
        "problem": {
            "oscillator": repr(osc),
            "D": D_PAPER,
            "states": "uniform over xi in xi_S +- 1.5, xi' in [-1.5, 1.5], numpy seed 0 (prefixes)",
            "dt": DT,
            "eps_smooth": EPS_SMOOTH,
            "traj_steps": "N * t1 / dt (nominal fixed steps; exact-switch event sub-steps are extra)",
        },
    }

    # 1. throughput scan (+ 1e6 in subprocesses with peak RSS)
    scan = throughput_scan(
        osc, cfg["Ns"], cfg["n_big"], cfg["t1_scan"], cfg["repeat"], cfg["big_methods"], log
    )
    res["scan"] = scan
    res["linearity"] = linearity(
        scan, min(1000 if cfg["Ns"][-1] <= 10000 else 10000, cfg["Ns"][-1])
    )

    # 2. accuracy and peers
    acc = accuracy_and_peers(osc, cfg, log)
    res["accuracy"] = acc

    # 3. one vs two devices
    dev = run_child(
        dict(
            task="devices",
            n=cfg["n_devices"],
            t1=cfg["t1_scan"],
            dtype="float64",
            switches=["exact"],
            repeat=cfg["devices_repeat"],
        ),
        extra_env={
            "XLA_FLAGS": (
                os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
            ).strip()
        },
    )
    res["devices"] = dev
    log({"devices": dev})

    # peak memory: the N = 1e6 scan children; a quick run measures one small child instead
    big_rss = {f"{r['method']}_{r['dtype']}": r["peak_rss_MB"] for r in scan if r.get("subprocess")}
    if not big_rss:
        m = run_child(
            dict(task="big", n=cfg["n_mem"], t1=cfg["t1_scan"], dtype="float64", method="exact")
        )
        res["memory_child"] = m
        big_rss = {"exact_float64": m["peak_rss_MB"]}
        log({"memory_child": m})

    # targets
    n_top = max(r["N"] for r in scan)
    by = {(r["N"], r["dtype"], r["method"]): r for r in scan}
    ratios = {}
    for n in sorted({r["N"] for r in scan}):
        for dname in DTYPES:
            c = by.get((n, dname, "ceiling"))
            for m in ("exact", "smooth"):
                r = by.get((n, dname, m))
                if r and c:
                    ratios[f"{m}_{dname}_N{n}"] = r["traj_steps_per_s"] / c["traj_steps_per_s"]
    top = {d: ratios.get(f"exact_{d}_N{n_top}") for d in DTYPES}
    lin = res["linearity"]
    targets = {
        "exact_vs_ceiling": {
            "target": ">= 0.5 of the ceiling's trajectory-steps/s",
            "ratio_at_largest_N": top,
            "largest_N": n_top,
            "all_ratios": ratios,
            "ratio_long_horizon_float64": acc["methods"]["ceiling smooth rk4 float64"][
                "seconds_per_trajectory"
            ]
            / acc["methods"]["jaxfric exact rk4 float64"]["seconds_per_trajectory"],
            "long_horizon": f"t1 = {cfg['t1_acc']}, N = {cfg['n_acc']} (accuracy section)",
            "met": all(v is not None and v >= 0.5 for v in top.values()),
        },
        "vs_diffrax": speedups(acc, "diffrax", 10),
        "vs_scipy": speedups(acc, "scipy", 100),
        "memory": {
            "target": "< 2048 MB peak RSS for N = 1e6, final state only",
            "N": cfg["n_mem"],
            "peak_rss_MB": big_rss,
            "met": cfg["n_mem"] >= 1_000_000 and all(v < 2048 for v in big_rss.values()),
            "note": ""
            if cfg["n_mem"] >= 1_000_000
            else "quick run: N below 1e6, not a test of the target",
        },
        "linear_in_N": {
            "target": "run time linear in N (slope of log t vs log N ~ 1)",
            "slopes": {k: v["slope_log_time_vs_log_N"] for k, v in lin.items()},
            "met": all(
                0.85 <= v["slope_log_time_vs_log_N"] <= 1.15
                for k, v in lin.items()
                if k.startswith("exact")
            ),
        },
    }
    res["targets"] = targets
    env["machine"]["loadavg_end"] = now_load()
    res["total_seconds"] = time.perf_counter() - t_start
    log(
        {
            "targets": targets,
            "total_seconds": res["total_seconds"],
            "loadavg_end": env["machine"]["loadavg_end"],
        }
    )
    name = args.out or ("integrator_quick.json" if args.quick else "integrator.json")
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", name), "w") as f:
        json.dump(res, f, indent=1, default=float)
    print("wrote", os.path.join(HERE, "results", name))


if __name__ == "__main__":
    main()
