"""Regenerate the benchmark tables of README.md and benchmarks/README.md from results/*.json.

Each table lives between marker comments, `<!-- bench:NAME:start -->` and
`<!-- bench:NAME:end -->`; everything between them is replaced by what this script renders
from the stored results, so the numbers in the READMEs cannot drift from the JSON. The full
run's file (`results/integrator.json`, `results/basins.json`) is used when present, else the
quick run's, and the block says which.

    python benchmarks/make_tables.py           # rewrite the blocks in place
    python benchmarks/make_tables.py --check   # exit 1 if a README is not up to date
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys


HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")
READMES = {
    "README.md": ("summary",),
    os.path.join("benchmarks", "README.md"): ("integrator", "basins", "latency"),
}


# ====================================================================== formatting
def g(x, digits=3):
    """A number with `digits` significant digits ('-' for None / not finite)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if x == 0:
        return "0"
    a = abs(x)
    if 1e-3 <= a < 1e5:
        return f"{x:.{max(digits - 1 - int(math.floor(math.log10(a))), 0)}f}"
    return f"{x:.{digits - 1}e}"


def mrate(x):
    return g(None if x is None else x / 1e6)


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def load(stem):
    """(results dict, file name) of the full run if stored, else the quick run, else None."""
    for name in (f"{stem}.json", f"{stem}_quick.json"):
        p = os.path.join(RESULTS, name)
        if os.path.exists(p):
            with open(p) as f:
                r = json.load(f)
            if "env" in r and "git" in r["env"]:  # written by the current scripts
                return r, name
    return None, None


def run_header(r, name):
    e = r["env"]
    m, v, git = e["machine"], e["versions"], e["git"]
    commit = (git.get("commit") or "?")[:10] + (
        " (uncommitted changes)" if git.get("dirty") else ""
    )
    mode = r.get("mode", "?")
    warn = (
        " **Quick run: small sizes, overhead-dominated; no evidence for or against a target.**"
        if mode == "quick"
        else ""
    )
    vers = ", ".join(f"{k} {x}" for k, x in v.items() if x)
    probe = ""
    if "speed_probe_start" in e:
        a, b = e["speed_probe_start"], e.get("speed_probe_end") or {}

        def ms(d, k):
            return f"{1e3 * d[k]:.1f}" if k in d else "?"

        probe = (
            "; speed probe (`_machine.speed_probe`, lower is faster: one call / two at once) "
            f"{ms(a, 'one_call_s')} / {ms(a, 'two_calls_at_once_s')} ms at start, "
            f"{ms(b, 'one_call_s')} / {ms(b, 'two_calls_at_once_s')} ms at end"
        )
    return [
        f"From `benchmarks/results/{name}` ({mode} run, commit {commit}, started "
        f"{e.get('started_utc', '?')}): {m['cpu_model']}, {m['nproc']} CPUs; load average "
        f"{e.get('loadavg_start', ['?'])[0]} at start, {e.get('loadavg_end', ['?'])[0]} at end"
        f"{probe}; {vers}.{warn}",
        "",
    ]


def rv(rat):
    """The value of a stored ratio record."""
    return None if rat is None else rat.get("value")


# ====================================================================== integrator
_TARGET_VARIANTS = tuple(
    f"{sign} {c}"
    for sign in ("tanh", "cubic")
    for c in ("chunked", "unchunked", "threaded", "threaded32k")
)


def integrator_block(r, name):
    L = run_header(r, name)
    t = r["target"]
    L.append(
        f"**Exact switch against the ceiling** (t1 = {g(t['t1'])}, dt = {t['dt']}, final state "
        "only; million trajectory-steps/s, best of repeats, interleaved on the same states; the "
        "ceiling is the fastest of the plain scans; target >= 0.8):"
    )
    L.append("")
    rows = []
    for n in t["Ns"]:
        for d in ("float64", "float32"):
            rs = {x["method"]: x for x in t["rows"] if x["N"] == n and x["dtype"] == d}
            plain = {k[len("plain ") :]: x for k, x in rs.items() if k.startswith("plain ")}
            best = max(
                (x for x in plain.values() if x["valid"]), key=lambda x: x["traj_steps_per_s"]
            )
            rat = t["ratios"][f"exact/ceiling {d} N={n}"]
            cells = [f"{n}", d, mrate(rs["exact"]["traj_steps_per_s"])]
            cells.append(
                mrate(rs["exact unchunked"]["traj_steps_per_s"]) if "exact unchunked" in rs else "-"
            )
            for var in _TARGET_VARIANTS:
                cells.append(mrate(plain[var]["traj_steps_per_s"]) if var in plain else "-")
            wide = [x for k, x in plain.items() if k.endswith(" w512") and x["valid"]]
            if wide:  # the same scans compiled with jaxfric's batch options (absent in older runs)
                w = max(wide, key=lambda x: x["traj_steps_per_s"])
                cells.append(f"{mrate(w['traj_steps_per_s'])} ({w['method'][len('plain ') : -5]})")
            else:
                cells.append("-")
            cells += [best["method"][len("plain ") :], f"**{g(rv(rat), 2)}**"]
            rows.append(cells)
    L += table(
        [
            "N",
            "dtype",
            "exact",
            "exact, one chunk",
            *(f"plain {v.replace('unchunked', 'one call')}" for v in _TARGET_VARIANTS),
            "fastest plain, w512",
            "ceiling",
            "exact / ceiling",
        ],
        rows,
    )
    L.append("")
    L.append(f"Target met at every point: **{'yes' if t['met'] else 'no'}**.")
    L.append("")

    s = r["scan"]
    L.append(
        f"**Scan over N** (t1 = {g(s['t1'])}; million trajectory-steps/s, compile seconds in "
        "brackets; N = 1e6 in one subprocess per point):"
    )
    L.append("")
    rows = []
    for n in sorted({x["N"] for x in s["rows"]}):
        for d in ("float64", "float32"):
            rs = {x["method"]: x for x in s["rows"] if x["N"] == n and x["dtype"] == d}
            plain = [x for k, x in rs.items() if k.startswith("plain ") and x["valid"]]
            best = max(plain, key=lambda x: x["traj_steps_per_s"]) if plain else None

            def cell(x):
                if x is None:
                    return "-"
                bad = "" if x["valid"] else " (invalid)"
                return f"{mrate(x['traj_steps_per_s'])} ({g(x['compile_seconds'], 2)}){bad}"

            rows.append(
                [
                    f"{n}",
                    d,
                    cell(rs.get("exact")),
                    cell(rs.get("smooth")),
                    cell(best),
                    best["method"][len("plain ") :] if best else "-",
                    g(rv(s["ratios"].get(f"exact/ceiling {d} N={n}")), 2),
                    g(rv(s["ratios"].get(f"smooth/ceiling {d} N={n}")), 2),
                ]
            )
    L += table(
        [
            "N",
            "dtype",
            "exact",
            "smooth",
            "ceiling",
            "ceiling scan",
            "exact / ceiling",
            "smooth / ceiling",
        ],
        rows,
    )
    L.append("")
    lin = r.get("linearity", {})
    if lin:
        L.append(
            "Slope of log(run time) against log(N), N >= 1e4: "
            + ", ".join(f"{k} {g(v['slope_log_time_vs_log_N'], 3)}" for k, v in lin.items())
            + "."
        )
        L.append("")
    mem = r["memory"]
    L.append(
        f"Peak memory (VmHWM of the child process, N = {mem['N']}): "
        + ", ".join(f"{k} {g(v)} MB" for k, v in mem["vm_hwm_MB"].items())
        + f"; target < 2048 MB at N = 1e6: **{'met' if mem['met'] else 'not shown by this run'}**."
    )
    L.append("")

    a = r["accuracy"]
    cc = a["reference_cross_check_vs_jaxfric_dp5_dt1e-3"]
    L.append(
        f"**Work-precision** (t1 = {g(a['t1'])}, float64 unless noted). Error = max over the "
        f"first {a['n_reference']} states of max(|dxi|, |dxi'|) at t1 against the reference "
        f"({a['reference']}; {g(100 * a['reference_stuck_fraction'])} % stick, "
        f"{g(a['reference_stick_phases_mean'])} stick phases on average; it agrees with jaxfric "
        f"DP5 dt = 1e-3 to {g(cc['max'], 2)}). Each tier times every method on all its states. "
        "A run that failed or is not finite is marked invalid and enters no ratio."
    )
    L.append("")
    for tier, pts in a["tiers"].items():
        n_t = a["n_vector"] if tier == "vector" else a["n_scipy"]
        L.append(f"Tier `{tier}` ({n_t} states):")
        L.append("")
        rows = []
        for p in pts.values():
            if "failed" in p:
                rows.append([p["name"], "failed: " + p["failed"][:80], "", "", "", "no"])
                continue
            rows.append(
                [
                    p["name"],
                    p["settings"],
                    g(p["final_state_error"]["max"], 2),
                    g(1e3 * p["seconds_per_trajectory"]),
                    g(p.get("compile_seconds"), 2),
                    "yes" if p["valid"] else "**no**",
                ]
            )
        L += table(
            ["method", "settings", "error (max)", "ms / trajectory", "compile s", "valid"], rows
        )
        L.append("")

    L.append(
        "**At equal or better accuracy**: each valid peer setting against the cheapest valid "
        "jaxfric exact float64 setting of the same tier (same states) whose error is not larger; "
        "ratio = peer cost / jaxfric cost."
    )
    L.append("")
    rows = []
    for key, lab in (
        ("vs_diffrax_tanh", "diffrax tanh"),
        ("vs_diffrax_event", "diffrax Event"),
        ("vs_scipy", "scipy"),
    ):
        for k, x in r[key].items():
            if x["value"] is None:
                rows.append([k, "-", "-", x.get("excluded", "-"), "-", "-", "-", "-"])
                continue
            p, j = x["numerator"], x["denominator"]
            rows.append(
                [
                    k,
                    g(p["final_state_error"]["max"], 2),
                    g(1e3 * p["seconds_per_trajectory"]),
                    j["name"].replace("jaxfric exact ", ""),
                    g(j["final_state_error"]["max"], 2),
                    g(1e3 * j["seconds_per_trajectory"]),
                    f"**{g(x['value'], 2)}**",
                    g(rv(x.get("at_default_dt")), 2),
                ]
            )
    L += table(
        [
            "peer",
            "peer error",
            "peer ms/traj",
            "jaxfric setting",
            "jaxfric error",
            "jaxfric ms/traj",
            "ratio",
            "ratio vs default dt = 0.01",
        ],
        rows,
    )
    L.append("")
    d = r.get("devices")
    if d:
        sp = d["speedup_2_vs_1"]
        L.append(
            f"Two host devices against one (exact float64, N = {d['spec']['n']}, subprocess with "
            f"`--xla_force_host_platform_device_count=2`): {g(rv(sp), 2)}x "
            f"({g(sp['numerator']['run_seconds'])} s / {g(sp['denominator']['run_seconds'])} s), "
            f"final states equal to {g(d['max_abs_diff_2_vs_1'], 1)}."
        )
        L.append("")
    L.append(f"Total run time {g(r.get('total_seconds'))} s.")
    return L


# ====================================================================== basins
def _t(m):
    return f"{g(m['first_call_seconds'])} / {g(m['seconds'])} / {g(m['seconds_median'])}"


def _agree(c):
    return f"{c['equal']} of {c['states']}"


def basins_block(r, name):
    L = run_header(r, name)
    L.append(
        "Times in seconds: first call (compile + run) / min / median of the repeated calls at "
        "the same shape. Every ratio divides two measurements on the same states."
    )
    L.append("")
    rows = []
    gr = r["grid"]
    rows.append(
        [
            gr["case"],
            "whole map",
            gr["n_states"],
            _t(gr["fast_map"]),
            _agree(gr["reference_labels"]),
            "-",
            "-",
        ]
    )
    for key in ("grid", "samples"):
        c = r[key]
        sp, sr = c["speedup_vs_peer"], c["speedup_vs_reference"]
        rows.append(
            [
                c["case"],
                "peer subset",
                c["peer_labels_vs_exact"]["states"],
                f"jaxfric {_t(c['fast_on_peer_states'])}; peer {_t(c['peer'])}",
                "-",
                f"{_agree(c['peer_labels_vs_exact'])} ({g(100 * c['peer_labels_vs_exact']['agreement'])} %)",
                f"**{g(rv(sp), 3)}x** vs peer",
            ]
        )
        rows.append(
            [
                c["case"],
                "brute-force reference",
                c["reference_labels"]["states"],
                f"brute {_t(c['reference'])}",
                _agree(c["reference_labels"]),
                "-",
                f"{g(rv(sr), 3)}x vs brute (min times)",
            ]
        )
    L += table(
        [
            "case",
            "comparison",
            "states",
            "time (s)",
            "labels equal to exact brute force",
            "peer labels equal to jaxfric",
            "ratio",
        ],
        rows,
    )
    L.append("")
    L.append(
        "Fractions of the grid: "
        + ", ".join(f"{k} {g(100 * v)} %" for k, v in gr["fractions"].items())
        + f"; minimal disturbance {g(gr['min_disturbance_exact'], 4)}. Peer: {gr['peer']['settings']}."
    )
    L.append("")
    pc = r.get("pybasin_case")
    if pc:
        L.append(f"**{pc['case']}**:")
        L.append("")
        rows = [
            ["jaxfric fast", _t(pc["fast"]), "-", "-"],
            ["jaxfric brute (reference)", _t(pc["reference"]), _agree(pc["reference_labels"]), "-"],
            [
                pc["diffrax_peer"]["name"],
                _t(pc["diffrax_peer"]),
                _agree(pc["diffrax_peer_labels_vs_exact"]),
                g(rv(pc["speedup_vs_diffrax_peer"]), 3) + "x",
            ],
        ]
        py = pc["pybasin"]
        if py.get("available") and "seconds" in py:
            rows.append(
                [
                    f"pyBasin {py.get('version')}",
                    _t(py),
                    _agree(pc["pybasin_labels_vs_exact"])
                    if "pybasin_labels_vs_exact" in pc
                    else "-",
                    g(rv(pc.get("speedup_vs_pybasin")), 3) + "x"
                    if "speedup_vs_pybasin" in pc
                    else "-",
                ]
            )
        L += table(
            ["method", "time (s)", "labels equal to jaxfric", "ratio (its min / jaxfric min)"], rows
        )
        L.append("")
        if not py.get("available") or "seconds" not in py:
            L.append(f"pyBasin: {py.get('reason') or py.get('failed', 'not run')}.")
            L.append("")
        L.append(
            f"jaxfric's first call including the attractor search: "
            f"{g(pc['fast']['first_call_seconds_incl_attractor_search'])} s. Fractions: "
            + ", ".join(f"{k} {g(100 * v)} %" for k, v in pc["fractions"].items())
            + "."
        )
        L.append("")
    sc = r.get("scaling")
    if sc:
        L.append("**Cost per state as the grid grows** (one process):")
        L.append("")
        L += table(
            [
                "grid",
                "states",
                "chunks",
                "time (s, min)",
                "us / state",
                "CPU us / state",
                "lane steps / state",
            ],
            [
                [
                    x["name"],
                    x["n"] ** 2,
                    x["chunks"],
                    g(x["seconds"]),
                    g(x["us_per_state"]),
                    g(x["cpu_us_per_state"]),
                    g(x["lane_steps_per_state"]),
                ]
                for x in sc
            ],
        )
        L.append("")
    for key in ("big_1024", "big"):
        b = r.get(key)
        if b and "seconds_after_compile" in b:
            L.append(
                f"{b['case']}: {g(b['seconds_after_compile'])} s after compile "
                f"({g(b['us_per_state'])} us per state), peak memory (VmHWM) {g(b['vm_hwm_MB'])} MB "
                f"({g(b['vm_hwm_MB_after_compile'])} MB after compile)."
            )
            L.append("")
        elif b:
            L.append(f"{key}: failed or timed out after {g(b.get('failed_or_timeout_seconds'))} s.")
            L.append("")
    td = r.get("two_devices")
    if td:
        L.append(
            f"{td['name']}: {_t(td)} s; labels identical to one device: "
            f"{'yes' if td.get('labels_identical_to_one_device') else 'no'}; "
            f"{g(rv(td.get('speedup_vs_one_device')), 2)}x the one-device map."
        )
        L.append("")
    L.append(f"Total run time {g(r.get('total_seconds'))} s.")
    return L


# ====================================================================== latency
def _lat_target(name, sizes):
    """(what is compared, target) of a latency workload, from issue 13's targets."""
    if name == f"belt_{sizes['belt_small']}":
        return "after import: <= 2.5 s empty, <= 0.5 s warm"
    if name == f"belt_{sizes['belt_large']}":
        return f"within 1.3x of belt_{sizes['belt_small']}"
    if name == "demo":
        return "wall: <= 15 s empty, <= 8 s warm; peak <= 1500 MB"
    if name.startswith("fig9_map"):
        return "second call <= 1 s; <= 300 MB above baseline"
    return "-"


def _wall(x):
    """The outside wall time of a measurement, with the range over its repeats if several."""
    rng = x.get("seconds_wall_outside_range")
    if rng and x.get("n_repeats", 1) > 1:
        return f"{g(x['seconds_wall_outside'])} ({g(rng[0])}-{g(rng[1])})"
    return g(x["seconds_wall_outside"])


def latency_block(r, name):
    L = run_header(r, name)
    meas, sizes = r["measurements"], r["sizes"]
    L.append(
        "Every workload in its own fresh process, timed from outside (spawn to exit), on an "
        "empty and then a warm persistent compilation cache; `after import` is the child's own "
        "time for the call after `import jaxfric` (for a command, its whole run inside the process); "
        "peak = the child's VmHWM (for the map, in brackets, above the baseline after the "
        "import). Seconds and MB."
        + (
            f" Each time is the median over {r['repeats']} fresh runs (a new empty cache "
            "folder for each), round-robin over the workloads, with the range of the wall "
            "time in brackets; each peak is the largest of the runs."
            if r.get("repeats", 1) > 1
            else ""
        )
    )
    L.append("")
    rows = []
    names = []
    for key in meas:
        w = key.split("/", 1)[0]
        if w not in names:
            names.append(w)
    for w in names:
        e, m = meas.get(f"{w}/empty_cache"), meas.get(f"{w}/warm_cache")
        if e is None:  # the peer: no cache, first and second call in one process
            p = meas[f"{w}/no_cache"]
            rows.append(
                [
                    f"{w} (peer: diffrax vmap Tsit5 + tanh, t = 500)",
                    "failed" if p.get("error") else _wall(p),
                    "-" if p.get("error") else f"first call {g(p['seconds_first_call'])}",
                    "-",
                    "-" if p.get("error") else f"second call {g(p['seconds_second_call'])}",
                    "-" if p.get("error") else g(p["vm_hwm_mb"], 4),
                    "-",
                ]
            )
            continue

        def cells(x):
            if x.get("error"):
                return ["failed", "-", "-"]
            if w == "import":
                after = f"import {g(x['seconds_import'])}"
            else:
                after = g(x.get("seconds_after_import", x.get("seconds_command")))
            peak = g(x["vm_hwm_mb"], 4)
            if w.startswith("fig9_map"):
                peak += f" (+{g(x['hwm_above_baseline_mb'], 3)})"
            return [_wall(x), after, peak]

        ce, cw = cells(e), cells(m)
        label = w + (" (command)" if "seconds_command" in e else "")
        if "seconds_second_call" in m and not m.get("error"):
            cw[1] += f" (second call {g(m['seconds_second_call'])})"
        rows.append(
            [label, ce[0], ce[1], cw[0], cw[1], f"{ce[2]} / {cw[2]}", _lat_target(w, sizes)]
        )
    L += table(
        [
            "workload",
            "empty: wall",
            "empty: after import",
            "warm: wall",
            "warm: after import",
            "peak MB empty / warm",
            "target",
        ],
        rows,
    )
    L.append("")
    rat = r.get("ratios", {})
    if rat:
        L.append("Ratios (each divides the two stored measurements):")
        L.append("")
        for k, x in rat.items():
            L.append(
                f"- `{k}`: {g(x['value'])} ({x['numerator']['measurement']} "
                f"{x['of']} / {x['denominator']['measurement']} "
                f"{x.get('denominator_of', x['of'])})"
            )
        L.append("")
    return L


# ====================================================================== summary (README.md)
def summary_block(ri, ni, rb, nb, rl=None, nl=None):
    L = []
    rows = []
    if ri:
        t = ri["target"]
        for key, rat in t["ratios"].items():
            num, den = rat["numerator"], rat["denominator"]
            rows.append(
                [
                    f"`jf.simulate` exact switch, {key.split(' ', 1)[1]}, t1 = {g(t['t1'])}, dt = 0.01",
                    f"{mrate(num['traj_steps_per_s'])} M traj-steps/s",
                    f"fastest plain `lax.scan` RK4 of the smoothed model ({den['method'][len('plain ') :]}): "
                    f"{mrate(den['traj_steps_per_s'])}",
                    f"{g(rat['value'], 2)} of the ceiling",
                ]
            )
        for key, lab in (
            ("vs_diffrax_tanh", "diffrax vmap Tsit5 + `tanh`"),
            ("vs_diffrax_event", "diffrax + `Event` at w = 0 (exact switch)"),
            ("vs_scipy", "scipy `solve_ivp` + events"),
        ):
            for k, x in ri[key].items():
                if x["value"] is None:
                    continue
                p, j = x["numerator"], x["denominator"]
                rows.append(
                    [
                        f"t1 = {g(ri['accuracy']['t1'])}, {p['timed_on']} trajectories, same states",
                        f"{j['name'].replace('jaxfric ', '')}: error {g(j['final_state_error']['max'], 2)}, "
                        f"{g(1e3 * j['seconds_per_trajectory'])} ms/traj",
                        f"{lab} ({k.split(' ', 2 if k.startswith('diffrax') else 1)[-1]}): error "
                        f"{g(p['final_state_error']['max'], 2)}, {g(1e3 * p['seconds_per_trajectory'])} ms/traj",
                        f"{g(x['value'], 2)}x at equal or better accuracy",
                    ]
                )
    if rb:
        gr = rb["grid"]
        rows.append(
            [
                gr["case"],
                f"{g(gr['fast_map']['seconds'])} s after compile; labels equal to the exact brute "
                f"force on {_agree(gr['reference_labels'])}",
                "-",
                "-",
            ]
        )
        for key in ("grid", "samples"):
            c = rb[key]
            rows.append(
                [
                    f"{c['case']}: {c['peer_labels_vs_exact']['states']} states",
                    f"{g(c['fast_on_peer_states']['seconds'])} s",
                    f"diffrax vmap Tsit5 + `tanh`, horizon {g(rb['config']['peer_t1'])}: "
                    f"{g(c['peer']['seconds'])} s, {g(100 * c['peer_labels_vs_exact']['agreement'])} % "
                    "labels equal",
                    f"{g(rv(c['speedup_vs_peer']), 3)}x",
                ]
            )
    if rl:
        meas, sz = rl["measurements"], rl["sizes"]
        b5 = f"belt_{sz['belt_small']}"
        e, w = meas.get(f"{b5}/empty_cache"), meas.get(f"{b5}/warm_cache")
        p = meas.get(f"peer_diffrax_{sz['belt_small']}/no_cache")
        if e and w and not (e.get("error") or w.get("error")):
            peer = "-"
            rat = "-"
            if p and not p.get("error"):
                peer = (
                    f"diffrax vmap Tsit5 + `tanh`, t = 500: first call {g(p['seconds_first_call'])} s, "
                    f"second {g(p['seconds_second_call'])} s"
                )
                rat = f"{g(p['seconds_first_call'] / e['seconds_after_import'], 2)}x (first calls)"
            rows.append(
                [
                    f"first `jf.basins` call in a fresh process, belt case, {sz['belt_small']} states",
                    f"{g(e['seconds_after_import'])} s empty cache, {g(w['seconds_after_import'])} s "
                    "warm cache (after import, attractor search included)",
                    peer,
                    rat,
                ]
            )
        for cmd in ("demo", "analyze"):
            e, w = meas.get(f"{cmd}/empty_cache"), meas.get(f"{cmd}/warm_cache")
            if e and w and not (e.get("error") or w.get("error")):
                rows.append(
                    [
                        f"`jaxfric {cmd}` in a fresh process"
                        + (" (`--quick`)" if rl.get("mode") == "quick" and cmd == "demo" else "")
                        + (
                            f" (median of {rl['repeats']} runs)" if rl.get("repeats", 1) > 1 else ""
                        ),
                        f"{_wall(e)} s empty cache, "
                        f"{_wall(w)} s warm; peak "
                        f"{g(max(e['vm_hwm_mb'], w['vm_hwm_mb']), 4)} MB",
                        "-",
                        "-",
                    ]
                )
    L += table(["Benchmark", "jaxfric", "Peer / ceiling", "Ratio"], rows)
    L.append("")
    src = " and ".join(f"`benchmarks/results/{n}`" for n in (ni, nb, nl) if n)
    modes = {x.get("mode") for x in (ri, rb, rl) if x}
    L.append(
        f"All numbers from {src}"
        + (
            " (**quick runs: overhead-dominated sizes, no evidence for the targets**)"
            if "quick" in modes
            else ""
        )
        + "; the full tables, with machine, load and commit, are in "
        "[`benchmarks/README.md`](benchmarks/README.md)."
    )
    return L


# ====================================================================== README blocks
def blocks():
    ri, ni = load("integrator")
    rb, nb = load("basins")
    rl, nl = load("latency")
    missing = ["No stored results of the current benchmark scripts yet."]
    return {
        "integrator": integrator_block(ri, ni) if ri else missing,
        "basins": basins_block(rb, nb) if rb else missing,
        "summary": summary_block(ri, ni, rb, nb, rl, nl) if (ri or rb or rl) else missing,
        "latency": latency_block(rl, nl) if rl else missing,
    }


def render(text, rendered):
    """`text` with every marker block whose name is in `rendered` replaced."""
    for name, lines in rendered.items():
        pat = re.compile(
            rf"(<!-- bench:{name}:start -->\n).*?(<!-- bench:{name}:end -->)", re.DOTALL
        )
        body = "<!-- generated by benchmarks/make_tables.py from results/*.json; do not edit -->\n"
        body += "\n".join(lines).rstrip() + "\n"
        text, n = pat.subn(lambda m: m.group(1) + body + m.group(2), text)
        if n > 1:
            raise ValueError(f"marker block {name!r} appears {n} times")
    return text


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--check", action="store_true", help="exit 1 if a README would change")
    args = ap.parse_args(argv)
    rendered = blocks()
    stale = []
    for rel, names in READMES.items():
        path = os.path.join(ROOT, rel)
        with open(path) as f:
            old = f.read()
        new = render(old, {k: rendered[k] for k in names})
        for k in names:
            if f"<!-- bench:{k}:start -->" not in old:
                print(f"{rel}: marker block {k!r} missing", file=sys.stderr)
                stale.append(rel)
        if new != old:
            stale.append(rel)
            if not args.check:
                with open(path, "w") as f:
                    f.write(new)
    if args.check and stale:
        print("out of date: " + ", ".join(sorted(set(stale))), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
