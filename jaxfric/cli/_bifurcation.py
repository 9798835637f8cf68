"""`jaxfric bifurcation [spec flags] --range D=LO:HI:N --out DIR`: numerical bifurcation
diagram of the sliding cycles and the stick-slip cycle, with the averaged prediction.

A thin layer over the public API (`numerical_bifurcation_diagram`, `jaxfric.to_dataset`,
`jaxfric.plot.numerical_bifurcation_figure`); writes `bifurcation_<param>.nc`, `.json`, two CSV files
(`_branches.csv`, `_stick_slip.csv`, dimensionless) and a figure.
"""

from __future__ import annotations

import argparse
import csv

import numpy as np

import jaxfric as jf

from . import _options as o


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "bifurcation",
        help="numerical bifurcation diagram (sliding cycles, stick-slip cycle, averaging)",
        description=(
            "Continue the sliding limit cycles (shooting on the return map, pseudo-arclength "
            "continuation with Hopf, fold and grazing detection) and compute the stick-slip "
            "cycle over a parameter range --range NAME=LO:HI:N (NAME: D, V0 or a law field; N "
            "grid points of the stick-slip branch, default 31, 9 with --quick; default range "
            "of D: [0.8, 1.4] x its Hopf border); draw them with the first-order averaged "
            "amplitudes (the paper's Fig. 14). Writes bifurcation_<NAME>.nc, .json, "
            "_branches.csv, _stick_slip.csv and a figure to --out."
        ),
    )
    o.add_spec(p)
    o.add_range(p, "the continued parameter and its grid, e.g. D=0.034:0.05:31")
    o.add_common(p)
    # deprecated aliases
    p.add_argument("--param", default=None, help=argparse.SUPPRESS)
    p.add_argument("--from", dest="lo", type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument("--to", dest="hi", type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument("--n", type=int, default=None, dest="old_n", help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def parameter_range(args, osc):
    names = ["D", "V0", *osc.law.parameter_names]
    ranges = o.parse_ranges(args, names)
    if len(ranges) > 1:
        raise o.CliError(f"one parameter at a time; got ranges for {sorted(ranges)}")
    old = args.param is not None or args.lo is not None or args.hi is not None
    if old:
        o.log.warning("--param/--from/--to/--n are deprecated; use --range NAME=LO:HI:N")
    name = next(iter(ranges)) if ranges else (args.param or "D")
    if name not in names:
        raise o.CliError(f"--param: unknown parameter {name!r}; allowed are {names}")
    n_default = 9 if args.quick else (args.old_n or 31)
    if ranges:
        lo, hi, n = ranges[name]
    elif args.lo is not None or args.hi is not None:
        if args.lo is None or args.hi is None:
            raise o.CliError("--from and --to go together (better: --range NAME=LO:HI:N)")
        lo, hi, n = args.lo, args.hi, n_default
    else:
        if name != "D":
            raise o.CliError(f"give the range of {name}: --range {name}=LO:HI:N")
        h = float(jf.hopf_border(osc, "D"))
        if not (np.isfinite(h) and h > 0):
            raise o.CliError("no Hopf border in D for this oscillator; give --range D=LO:HI:N")
        lo, hi, n = 0.8 * h, 1.4 * h, n_default
    if not hi > lo:
        raise o.CliError(f"the range must have LO < HI, got {lo:g} >= {hi:g}")
    if n < 2:
        raise o.CliError(f"the range needs at least 2 grid points, got {n}")
    if name == "D" and lo < 0:
        raise o.CliError(f"--range D: the damping ratio must be >= 0, got {lo:g}")
    if name == "V0" and lo <= 0:
        raise o.CliError(f"--range V0: the belt speed must be > 0, got {lo:g}")
    return name, lo, hi, n


def _write_csvs(bd, name, stem_paths):
    bpath, spath = stem_paths
    keys = ("parameter", "section_amplitude", "velocity_amplitude", "period", "multiplier")
    with open(bpath, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["branch", name, *keys[1:], "stable", "touches_stick"])
        for k, b in enumerate(bd.branches):
            cols = [np.atleast_1d(np.asarray(getattr(b, key))) for key in keys]
            st = np.atleast_1d(np.asarray(b.stable))
            ts = np.atleast_1d(np.asarray(b.touches_stick))
            for i in range(cols[0].size):
                w.writerow([k] + [repr(float(c[i])) for c in cols] + [int(st[i]), int(ts[i])])
    ss = bd.stick_slip.cycles
    with open(spath, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([name, "exists", "period", "slip_time", "stick_time", "amplitude"])
        cols = [
            np.asarray(x)
            for x in (bd.stick_slip.parameter, ss.period, ss.slip_time, ss.stick_time, ss.amplitude)
        ]
        ex = np.asarray(ss.exists)
        for i in range(cols[0].size):
            w.writerow(
                [repr(float(cols[0][i])), int(ex[i])] + [repr(float(c[i])) for c in cols[1:]]
            )


def run(args) -> int:
    o.check_dpi(args)
    osc, spec = o.oscillator(args)
    name, lo, hi, n = parameter_range(args, osc)
    stem = f"bifurcation_{name}"
    out = o.Outputs(args)
    fig_name = o.figure_name(args, stem)
    out.plan(
        f"{stem}.nc", f"{stem}.json", f"{stem}_branches.csv", f"{stem}_stick_slip.csv", fig_name
    )
    out.check()
    start = osc.replace(**{name: 0.5 * (lo + hi)})  # start in the middle of the range
    with o.phase(args, f"continuation in {name}"):
        bd = jf.numerical_bifurcation_diagram(start, name, (lo, hi), n=n)
    ds = jf.to_dataset(bd, osc=osc, **o.provenance_kwargs(args, spec))
    data = bd.to_dict()
    data["specification"] = o.spec_record(spec)
    data["command"] = args.command_line
    data["jaxfric_version"] = jf.__version__
    src = ", ".join(spec["sources"])
    jp = o.plotting()
    fig, ax = jp.numerical_bifurcation_figure(bd, title=f"{src}: bifurcation diagram in {name}")
    if osc.scales is not None:
        jp.physical_parameter_axis(ax, osc, name)
    paths = [out.netcdf(ds, f"{stem}.nc"), out.json(data, f"{stem}.json")]
    csvs = (out.path(f"{stem}_branches.csv"), out.path(f"{stem}_stick_slip.csv"))
    _write_csvs(bd, name, csvs)
    paths += list(csvs) + [out.figure(fig, fig_name)]
    if args.json:
        print(o._io.dumps_json(data, indent=2))
    else:
        for b in bd.branches:
            par = np.asarray(b.parameter)
            print(
                f"sliding-cycle branch: {par.size} points, {name} in [{float(np.min(par)):.6g}, "
                f"{float(np.max(par)):.6g}], Hopf at {float(b.hopf):.6g}, grazing at "
                f"{float(b.grazing):.6g}, folds {[round(float(x), 6) for x in b.folds]} "
                f"({b.stop_reason})"
            )
        ex = np.asarray(bd.stick_slip.cycles.exists)
        print(f"stick-slip cycle exists at {int(ex.sum())} of {ex.size} grid values")
        print(f"linear (= averaged) border: {name} = {float(bd.linear_border):.6g}")
    for p in paths:
        o.log.info("wrote %s", p)
    return 0
