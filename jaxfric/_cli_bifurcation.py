"""`jaxfric bifurcation --param D --from 0.034 --to 0.05 --out DIR`: numerical bifurcation
diagram of the sliding cycles and the stick-slip cycle, with the averaged prediction.

A thin layer over the public API (`numerical_bifurcation_diagram`, `jaxfric.plot.
bifurcation_diagram`); writes the figure, the branch data as JSON and two CSV files.
"""

from __future__ import annotations

import csv
import json
import os


EXAMPLES = ("paper", "cubic")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bifurcation",
        help="numerical bifurcation diagram (sliding cycles, stick-slip cycle, averaging)",
        description=(
            "Continue the sliding limit cycles (shooting on the return map, pseudo-arclength "
            "continuation with Hopf, fold and grazing detection) and compute the stick-slip "
            "cycle over a parameter range; draw them with the first-order averaged amplitudes "
            "(the paper's Fig. 14). Examples: 'paper' = the paper's exponential law (section "
            "3.3, subcritical Hopf at D = 0.03654); 'cubic' = mu = 0.4 - 0.3 w + 0.2 w^3, "
            "V0 = 0.5556 (supercritical Hopf at D = 0.0574). Writes bifurcation_<param>.png, "
            ".json, _branches.csv and _stick_slip.csv to --out."
        ),
    )
    p.add_argument("--example", choices=EXAMPLES, default="paper", help="oscillator (paper)")
    p.add_argument("--param", default="D", help="parameter: D, V0 or a friction-law field (D)")
    p.add_argument("--from", dest="lo", type=float, default=None, help="range start")
    p.add_argument("--to", dest="hi", type=float, default=None, help="range end")
    p.add_argument("--D", type=float, default=None, help="damping ratio when --param is not D")
    p.add_argument("--n", type=int, default=31, help="grid points of the stick-slip branch (31)")
    p.add_argument("--out", default="jaxfric-output", help="output folder (./jaxfric-output)")
    p.add_argument("--quick", action="store_true", help="coarse grid (for CI)")
    p.set_defaults(func=run)


def example_oscillator(example: str, D: float | None = None):
    """The built-in oscillators of the `bifurcation` command and their default D ranges."""
    import jaxfric as jf

    if example == "paper":
        osc = jf.BeltOscillator.paper_example(D=0.04 if D is None else D)
        return osc, (0.034, 0.05)
    if example == "cubic":
        law = jf.Cubic(mu0=0.4, k1=-0.3, k2=0.0, k3=0.2)
        return jf.BeltOscillator(D=0.05 if D is None else D, V0=0.5556, law=law), (0.03, 0.06)
    raise ValueError(f"--example must be one of {EXAMPLES}, got {example!r}")


def run(args) -> int:
    import numpy as np

    import jaxfric as jf
    import jaxfric.plot as jp

    osc, (lo_d, hi_d) = example_oscillator(args.example, args.D)
    name = args.param
    osc.parameter(name)  # validates the name (ValueError -> exit code 2)
    if name == "D":
        lo = lo_d if args.lo is None else args.lo
        hi = hi_d if args.hi is None else args.hi
    else:
        if args.lo is None or args.hi is None:
            raise ValueError(f"--from and --to are required for --param {name}")
        lo, hi = args.lo, args.hi
    if not hi > lo:
        raise ValueError(f"--from must be below --to, got {lo:g} >= {hi:g}")
    n = 9 if args.quick else args.n
    if n < 2:
        raise ValueError(f"--n must be >= 2, got {n}")
    # start in the middle of the range
    osc = osc.replace(**{name: 0.5 * (lo + hi)})
    bd = jf.numerical_bifurcation_diagram(osc, name, (lo, hi), n=n)
    os.makedirs(args.out, exist_ok=True)
    stem = os.path.join(args.out, f"bifurcation_{name}")
    fig = jp.bifurcation_diagram(bd, title=f"{args.example}: bifurcation diagram in {name}")
    png = jp.save_figure(fig, stem + ".png")
    data = bd.to_dict()
    data["example"] = args.example
    with open(stem + ".json", "w") as f:
        json.dump(data, f, indent=1)
    with open(stem + "_branches.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "branch",
                name,
                "section_amplitude",
                "velocity_amplitude",
                "period",
                "multiplier",
                "stable",
                "touches_stick",
            ]
        )
        for k, b in enumerate(bd.branches):
            cols = [
                np.asarray(getattr(b, key))
                for key in (
                    "parameter",
                    "section_amplitude",
                    "velocity_amplitude",
                    "period",
                    "multiplier",
                    "stable",
                    "touches_stick",
                )
            ]
            for row in zip(*cols):
                w.writerow([k] + [repr(float(x)) for x in row[:5]] + [int(row[5]), int(row[6])])
    with open(stem + "_stick_slip.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([name, "exists", "period", "slip_time", "stick_time", "amplitude"])
        ss = bd.stick_slip.cycles
        for row in zip(
            *(
                np.asarray(x)
                for x in (
                    bd.stick_slip.parameter,
                    ss.exists,
                    ss.period,
                    ss.slip_time,
                    ss.stick_time,
                    ss.amplitude,
                )
            )
        ):
            w.writerow([repr(float(row[0])), int(row[1])] + [repr(float(x)) for x in row[2:]])
    for b in bd.branches:
        print(
            f"sliding-cycle branch: {len(np.asarray(b.parameter))} points, "
            f"{name} in [{float(np.min(b.parameter)):.6g}, {float(np.max(b.parameter)):.6g}], "
            f"Hopf at {float(b.hopf):.6g}, grazing at {float(b.grazing):.6g}, "
            f"folds {[round(x, 6) for x in b.folds]} ({b.stop_reason})"
        )
    ex = np.asarray(bd.stick_slip.cycles.exists)
    print(f"stick-slip cycle exists at {int(ex.sum())} of {ex.size} grid values")
    print(f"linear (= averaged) border: {name} = {float(bd.linear_border):.6g}")
    print(f"wrote {png}, {stem}.json, {stem}_branches.csv, {stem}_stick_slip.csv")
    return 0
