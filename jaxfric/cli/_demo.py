"""`jaxfric demo`: the paper's example (or any specification) end to end.

Every number printed or written comes from a public jaxfric function; nothing is typed in.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import jaxfric as jf
from jaxfric._basins._codes import label_name
from jaxfric._threads import host_cores

from . import _options as o


def register(sub) -> None:
    d = sub.add_parser(
        "demo",
        help="the paper's example end to end: analysis, phase portraits, basins, bifurcations",
        description=(
            "Analyse the paper's example (Hetzler, Schwarzer & Seemann 2007, section 3.3: "
            "N = 9000 N, m = 1 kg, omega0 = 5000 rad/s, v0 = 1 m/s, mu = 0.25 + 0.15 exp(-2 w)) "
            "and write the key figures, the data (basin_map.nc, bifurcation_D.nc, "
            "stability_map.nc) and a summary.json to --out. Another oscillator: --preset, "
            "--config or flags (e.g. --D 0.045)."
        ),
    )
    o.add_spec(d)
    o.add_common(d)
    d.set_defaults(func=run)


def _f(x) -> float:
    return float(np.asarray(x))


@eqx.filter_jit
def _summary_values(osc):
    # one compiled kernel (evaluated eagerly, every operation would compile on its own)
    return osc.linear_stability(), osc.steady_state(), osc.friction_slope(), osc.stick_exit_state()


def oscillator_summary(osc) -> dict:
    """Steady state and linear stability of `osc` as a JSON-friendly dict."""
    st, xs, slope, exit_state = _summary_values(osc)
    out = {
        "D": _f(osc.D),
        "V0": _f(osc.V0),
        "law": repr(osc.law),
        "steady_state": _f(xs),
        "friction_slope": _f(slope),
        "extended_damping": _f(st.extended_damping),
        "eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(st.eigenvalues)],
        "fixed_point": st.kind,
        "stick_exit_state": [float(v) for v in np.asarray(exit_state)],
    }
    sc = osc.scales
    if sc is not None:
        out["physical"] = sc.to_dict()
    return out


def _print_oscillator(s: dict) -> None:
    if "physical" in s:
        p = s["physical"]
        print(
            f"  physical: m = {p['m']:g} kg, c = {p['c']:g} N/m, d = {p['d']:g} N s/m, "
            f"N = {p['N']:g} N, v0 = {p['v0']:g} m/s"
        )
        print(
            f"  scales: omega0 = {p['omega0']:g} rad/s, L = N/c = {p['L']:.6g} m, "
            f"omega0 L = {p['velocity_scale']:.6g} m/s"
        )
    print(f"  dimensionless: D = {s['D']:.6g}, V0 = {s['V0']:.6g}, law = {s['law']}")
    print(f"  steady state xi_S = mu(V0) = {s['steady_state']:.6g}")
    print(
        f"  extended damping K1 = 2D + mu'(V0) = {s['extended_damping']:.6g} "
        f"(mu'(V0) = {s['friction_slope']:.6g}): {s['fixed_point']}"
    )


def _workers() -> int:
    """Threads for the demo's independent analyses: one more than the cores (tracing holds
    the GIL, compiling does not, so the extra thread keeps the cores busy), at most 4."""
    return max(1, min(4, host_cores() + 1))


def run(args) -> int:
    t_start = time.perf_counter()
    o.check_dpi(args)
    osc, spec = o.oscillator(args)
    quick = bool(args.quick)
    fmt = args.format
    names = {
        "phase_portraits": f"fig11_phase_portraits.{fmt}",
        "basin_map": f"basin_map.{fmt}",
        "bifurcation": f"bifurcation_D.{fmt}",
        "D_alpha_map": f"fig09_D_alpha_map.{fmt}",
    }
    out = o.Outputs(args)
    out.plan(
        *names.values(), "basin_map.nc", "bifurcation_D.nc", "stability_map.nc", "summary.json"
    )
    out.check()
    prov = o.provenance_kwargs(args, spec)
    folder = os.path.abspath(args.out)
    out.folder = folder
    out.files = {k: os.path.join(folder, k) for k in out.files}
    summary: dict = {"quick": quick, "figures": {}, "data": {}}
    steps = o.bar(args, 6, "demo", unit="step")
    # The analyses below are independent of each other: they run on worker threads (XLA
    # compiles and runs without the GIL, so one analysis compiles while another runs), and
    # this thread prints their results in the order of the sequential demo and draws each figure
    # as soon as its analysis is done.
    futures = []
    with ThreadPoolExecutor(_workers(), thread_name_prefix="jaxfric-demo") as pool:

        def submit(fn, *a, **k):
            futures.append(pool.submit(fn, *a, **k))
            return futures[-1]

        try:
            return _run(args, osc, spec, quick, names, out, prov, summary, steps, submit, t_start)
        finally:
            for f in futures:  # after an error: what has not started does not start
                f.cancel()


def _run(args, osc, spec, quick, names, out, prov, summary, steps, submit, t_start) -> int:
    D_map = _f(osc.D)
    osc03 = osc.replace(D=0.03)

    # ------------------------------------------------------------ analysis
    # the work, longest first, submitted before this thread prints the oscillator (the
    # bifurcation diagram shares kernels with the cycle searches; JAX compiles a kernel wanted
    # by two threads at once only once); the Hopf border in D is a closed form
    border = _f(jf.hopf_border(osc, "D"))
    if np.isfinite(border) and border > 0:
        lo, hi = (1.007 * border, 1.37 * border) if quick else (1.002 * border, 1.64 * border)
    else:
        lo, hi = 0.5 * D_map, 1.5 * D_map

    def bifurcation():
        bd = jf.numerical_bifurcation_diagram(osc, "D", (lo, hi), n=9 if quick else 31)
        return bd, jf.to_dataset(bd, osc=osc, **prov)

    f_bd = submit(bifurcation)
    f_cycles = submit(jf.find_limit_cycles, osc, amplitude_range=(0.01, 0.9 * _f(osc.V0)))
    f_ss = [submit(jf.stick_slip_cycle, oo) for oo in (osc03, osc)]
    # the paper's reading (section 3.1): the slip law continued beyond V0, as `jaxfric analyze`
    f_av = submit(jf.averaging, osc, method="sliding")

    # Fig. 11: phase portraits at D = 0.03 and at the specification's D
    t1 = 150.0 if quick else 400.0
    ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
    xs = _f(osc.steady_state())  # mu(V0): the same at D = 0.03

    def portrait(oo, offsets):
        if callable(offsets):
            offsets = offsets()
        y0 = np.array([[xs + a, 0.0] for a in offsets])
        return jf.simulate(oo, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))

    def cycle_offsets():
        cycles = f_cycles.result()  # submitted before: running or done, never queued behind
        A_cyc = _f(cycles[0].section_amplitude) if cycles else 0.25
        return (0.8 * A_cyc, 1.15 * A_cyc)

    f_sol = [submit(portrait, osc03, (0.02,)), submit(portrait, osc, cycle_offsets)]

    # basin map at the specification's D with the cycles drawn over it
    n = 64 if quick else 256
    V0 = _f(osc.V0)
    xg = jnp.linspace(xs - 1.3 * V0, xs + 1.3 * V0, n)
    vg = jnp.linspace(-1.3 * V0, 1.05 * V0, n)

    def basin_map():
        bm = jf.basins(osc, (xg, vg), progress=False)
        return bm, jf.to_dataset(bm, **prov)

    f_bm = submit(basin_map)

    # Fig. 9: the f(D, <law field>) map with cond. 1-4
    m = 41 if quick else 121
    field = "alpha" if "alpha" in osc.law.parameter_names else osc.law.parameter_names[-1]
    f0 = _f(osc.parameter(field))
    fr_rng = (
        (0.1, 10.0) if field == "alpha" else (0.5 * f0 if f0 else -1.0, 1.5 * f0 if f0 else 1.0)
    )
    # the closed form where the law has one: on the sliding branch (A < V0, the valid cycles)
    # it is the quadrature's integral to rounding, at a fraction of the cost
    closed = isinstance(osc.law, jf.ExponentialDecay | jf.RationalDecay | jf.Cubic)

    def stability_map():
        smap = jf.stability_map(
            osc,
            ("D", jnp.linspace(0.0, 0.1, m)),
            (field, jnp.linspace(*sorted(fr_rng), m)),
            method="closed" if closed else "quadrature",
        )
        return smap, jf.to_dataset(smap, osc=osc, **prov)

    f_smap = submit(stability_map)
    # the plotting modules load here, while the workers trace and compile
    plt, jp = o.pyplot(), o.plotting()

    # ------------------------------------------------------------ the results, in order
    print(f"== The oscillator ({', '.join(spec['sources'])}) ==")
    s = oscillator_summary(osc)
    _print_oscillator(s)
    summary["oscillator"] = s
    summary["specification"] = o.spec_record(spec)

    av = f_av.result()
    print("== First-order averaging (sections 3.1-3.2) ==")
    print(f"  Hopf border (g'(0) = 0): D = {border:.6g}; type: {av.hopf_type}")
    print(
        f"  g'(0) = {_f(av.slope_at_zero):.6g}, cubic coefficient g3 = {_f(av.cubic_coefficient):.6g}"
    )
    for c in av.cycles:
        print(
            f"  averaged cycle: A = {_f(c.amplitude):.6g}, "
            f"{'stable' if bool(c.stable) else 'unstable'}, {jf.CYCLE_VALIDITY.name_of(c.validity)}"
        )
    summary["averaging"] = dict(av.to_dict(), hopf_border_D=border)
    steps.update(1)

    print("== Periodic orbits by shooting (exact system) ==")
    cycles = f_cycles.result()
    summary["limit_cycles"] = []
    for c in cycles:
        d = {
            "section_amplitude": _f(c.section_amplitude),
            "velocity_amplitude": _f(c.velocity_amplitude),
            "period": _f(c.period),
            "multiplier": _f(c.multiplier),
            "stable": bool(c.stable),
            "touches_stick": bool(c.touches_stick),
        }
        summary["limit_cycles"].append(d)
        print(
            f"  sliding cycle: section amplitude {d['section_amplitude']:.6g}, velocity amplitude "
            f"{d['velocity_amplitude']:.6g}, period {d['period']:.6g}, Floquet multiplier "
            f"{d['multiplier']:.6g} ({'stable' if d['stable'] else 'unstable'})"
        )
    summary["stick_slip"] = {}
    for label, f in zip(("D=0.03", f"D={D_map:g}"), f_ss):
        ss = f.result()
        d = {
            "exists": bool(ss.exists),
            "period": _f(ss.period),
            "stick_time": _f(ss.stick_time),
            "slip_time": _f(ss.slip_time),
            "amplitude": _f(ss.amplitude),
        }
        summary["stick_slip"][label] = d
        if d["exists"]:
            print(
                f"  stick-slip cycle at {label}: period {d['period']:.6g} (stick {d['stick_time']:.4g},"
                f" slip {d['slip_time']:.4g}), velocity amplitude {d['amplitude']:.4g}"
            )
        else:
            print(f"  stick-slip cycle at {label}: does not exist")
    steps.update(1)

    # ------------------------------------------------------------ figures
    # each figure is drawn as soon as its data is there (this thread is idle otherwise while
    # the workers finish); the summary keeps the order of the sequential demo
    summary["figures"] = dict.fromkeys(names)
    summary["data"] = dict.fromkeys(("basin_map", "bifurcation", "stability_map"))

    def draw_portraits():
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
        for ax, oo, f in zip(axes, (osc03, osc), f_sol):
            jp.phase_portrait_figure(oo, f.result(), ax=ax)
        if osc.scales is not None:
            jp.physical_axes(axes[1], osc)
        summary["figures"]["phase_portraits"] = out.figure(fig, names["phase_portraits"])

    def draw_basins():
        bm, bm_ds = f_bm.result()
        fr = {label_name(k): v for k, v in bm.fractions.items()}
        summary["basins"] = {
            "grid": [n, n],
            "fractions": fr,
            "min_disturbance": float(bm.min_disturbance),
        }
        # the averaged cycles drawn are the ones printed above (on the sliding branch A < V0,
        # the only ones drawn, the sliding reading is the default method's integral)
        fig, ax = jp.basin_map_figure(bm, averaged=av)
        if osc.scales is not None:
            jp.physical_axes(ax, osc)
        summary["figures"]["basin_map"] = out.figure(fig, names["basin_map"])
        summary["data"]["basin_map"] = out.netcdf(bm_ds, "basin_map.nc")

    def draw_bifurcation():
        # bifurcation diagram in D (numerical branches + averaged prediction)
        bd, bd_ds = f_bd.result()
        fig, ax = jp.numerical_bifurcation_figure(bd)
        if osc.scales is not None:
            jp.physical_parameter_axis(ax, osc, "D")
        summary["figures"]["bifurcation"] = out.figure(fig, names["bifurcation"])
        summary["data"]["bifurcation"] = out.netcdf(bd_ds, "bifurcation_D.nc")

    def draw_stability_map():
        smap, smap_ds = f_smap.result()
        fig, _ = jp.stability_map_figure(smap)
        summary["figures"]["D_alpha_map"] = out.figure(fig, names["D_alpha_map"])
        summary["data"]["stability_map"] = out.netcdf(smap_ds, "stability_map.nc")

    jobs = [
        (tuple(f_sol), draw_portraits),
        ((f_bm,), draw_basins),
        ((f_bd,), draw_bifurcation),
        ((f_smap,), draw_stability_map),
    ]
    while jobs:
        # (only what is still running: a finished future would make `wait` return at once)
        wait({f for needs, _ in jobs for f in needs if not f.done()}, return_when=FIRST_COMPLETED)
        ready = [job for job in jobs if all(f.done() for f in job[0])]
        for job in ready:
            job[1]()
            jobs.remove(job)
            steps.update(1)
    steps.close()

    summary["elapsed_seconds"] = time.perf_counter() - t_start
    summary["command"] = args.command_line
    summary["jaxfric_version"] = jf.__version__
    spath = out.json(summary, "summary.json")
    print("== Output ==")
    for k, p in summary["figures"].items():
        print(f"  {k}: {p}")
    for k, p in summary["data"].items():
        print(f"  {k} data: {p}")
    print(f"  summary: {spath}")
    print(f"  done in {summary['elapsed_seconds']:.1f} s")
    return 0
