"""`jaxfric demo`: the paper's example end to end, on built-in defaults.

Every number printed or written comes from a public jaxfric function; nothing is typed in.
"""

from __future__ import annotations

import json
import os
import time


def register(sub) -> None:
    d = sub.add_parser(
        "demo",
        help="the paper's example end to end: analysis, phase portraits, basins, bifurcations",
        description=(
            "Analyse the paper's example (Hetzler, Schwarzer & Seemann 2007, section 3.3: "
            "N = 9000 N, m = 1 kg, omega0 = 5000 rad/s, v0 = 1 m/s, mu = 0.25 + 0.15 exp(-2 w)) "
            "and write the key figures and a summary.json to --out."
        ),
    )
    d.add_argument("--D", type=float, default=0.04, help="damping ratio of the basin map (0.04)")
    d.add_argument(
        "--out", default="jaxfric-output", help="folder for figures and summary (./jaxfric-output)"
    )
    d.add_argument("--quick", action="store_true", help="coarse grids and short runs (for CI)")
    d.set_defaults(func=run)


def _f(x) -> float:
    import numpy as np

    return float(np.asarray(x))


def oscillator_summary(osc) -> dict:
    """Steady state and linear stability of `osc` as a JSON-friendly dict."""
    import numpy as np

    st = osc.linear_stability()
    out = {
        "D": _f(osc.D),
        "V0": _f(osc.V0),
        "law": repr(osc.law),
        "steady_state": _f(osc.steady_state()),
        "friction_slope": _f(osc.friction_slope()),
        "extended_damping": _f(st.extended_damping),
        "eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(st.eigenvalues)],
        "fixed_point": st.kind,
        "stick_exit_state": [float(v) for v in np.asarray(osc.stick_exit_state())],
    }
    sc = osc.scales
    if sc is not None:
        out["physical"] = sc.summary()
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


def run(args) -> int:
    import jax.numpy as jnp
    import numpy as np

    import jaxfric as jf
    import jaxfric.plot as jp

    t_start = time.perf_counter()
    quick = bool(args.quick)
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    summary: dict = {"quick": quick, "figures": {}}

    D_map = float(args.D)
    osc = jf.BeltOscillator.paper_example(D=D_map)
    osc03 = jf.BeltOscillator.paper_example(D=0.03)

    # ------------------------------------------------------------ analysis
    print("== The paper's example (section 3.3) ==")
    s = oscillator_summary(osc)
    _print_oscillator(s)
    summary["oscillator"] = s

    border = _f(jf.hopf_border(osc, "D"))
    # the paper's reading (section 3.1): the slip law continued beyond V0, as `jaxfric analyze`
    av = jf.averaging(osc, method="sliding")
    print("== First-order averaging (sections 3.1-3.2) ==")
    print(f"  Hopf border (g'(0) = 0): D = {border:.6g}; type: {av.hopf_type}")
    print(
        f"  g'(0) = {_f(av.slope_at_zero):.6g}, cubic coefficient g3 = {_f(av.cubic_coefficient):.6g}"
    )
    for c in av.cycles:
        print(
            f"  averaged cycle: A = {_f(c.amplitude):.6g}, "
            f"{'stable' if bool(c.stable) else 'unstable'}, {c.validity}"
        )
    summary["averaging"] = dict(av.summary(), hopf_border_D=border)

    print("== Periodic orbits by shooting (exact system) ==")
    cycles = jf.find_limit_cycles(osc, amplitudes=(0.01, 0.9 * _f(osc.V0)))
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
    for label, o in (("D=0.03", osc03), (f"D={D_map:g}", osc)):
        ss = jf.stick_slip_cycle(o)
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

    # ------------------------------------------------------------ figures
    import matplotlib.pyplot as plt

    # Fig. 11: phase portraits at D = 0.03 and D = 0.04
    t1 = 150.0 if quick else 400.0
    ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), layout="constrained")
    A_cyc = _f(cycles[0].section_amplitude) if cycles else 0.25
    for ax, o, offsets in (
        (axes[0], osc03, (0.02,)),
        (axes[1], osc, (0.8 * A_cyc, 1.15 * A_cyc)),
    ):
        xs = _f(o.steady_state())
        y0 = jnp.array([[xs + a, 0.0] for a in offsets])
        sol = jf.simulate(o, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))
        jp.phase_portrait(o, sol, ax=ax)
    path = jp.save_figure(fig, os.path.join(out, "fig11_phase_portraits.png"))
    summary["figures"]["phase_portraits"] = path

    # basin map at D = D_map with the cycles drawn over it
    n = 64 if quick else 256
    xs = _f(osc.steady_state())
    V0 = _f(osc.V0)
    xg = jnp.linspace(xs - 1.3 * V0, xs + 1.3 * V0, n)
    vg = jnp.linspace(-1.3 * V0, 1.05 * V0, n)
    bm = jf.basins(osc, (xg, vg))
    fr = {jf.label_name(k): v for k, v in bm.fractions.items()}
    summary["basins"] = {
        "grid": [n, n],
        "fractions": fr,
        "min_disturbance": float(bm.min_disturbance),
    }
    fig = jp.basin_map_figure(bm)
    path = jp.save_figure(fig, os.path.join(out, "basin_map.png"))
    summary["figures"]["basin_map"] = path

    # bifurcation diagram in D (numerical branches + averaged prediction)
    lo, hi = (0.0368, 0.05) if quick else (0.0366, 0.06)
    bd = jf.numerical_bifurcation_diagram(osc, "D", (lo, hi), n=9 if quick else 31)
    fig = jp.bifurcation_diagram(bd)
    path = jp.save_figure(fig, os.path.join(out, "bifurcation_D.png"))
    summary["figures"]["bifurcation"] = path

    # Fig. 9: the f(D, alpha) map with cond. 1-4
    m = 41 if quick else 121
    smap = jf.stability_map(
        osc, ("D", jnp.linspace(0.0, 0.1, m)), ("alpha", jnp.linspace(0.1, 10.0, m))
    )
    fig = jp.stability_map_figure(smap)
    path = jp.save_figure(fig, os.path.join(out, "fig09_D_alpha_map.png"))
    summary["figures"]["D_alpha_map"] = path

    summary["elapsed_seconds"] = time.perf_counter() - t_start
    with open(os.path.join(out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2, default=lambda o: np.asarray(o).tolist())
    print("== Output ==")
    for k, p in summary["figures"].items():
        print(f"  {k}: {p}")
    print(f"  summary: {os.path.join(out, 'summary.json')}")
    print(f"  done in {summary['elapsed_seconds']:.1f} s")
    return 0
