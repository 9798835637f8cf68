"""`jaxfric sweep [spec flags] --range D=LO:HI:COUNT --out DIR`: basin fractions and the
minimal disturbance from steady sliding against one parameter, written as
`DIR/sweep_<param>.nc`, `.json` and a figure. A thin layer over `jaxfric.basin_sweep`."""

from __future__ import annotations

import argparse

import jax
import numpy as np

import jaxfric as jf
from jaxfric._basins._codes import label_name

from . import _basins, _options as o


def register(subparsers) -> None:
    s = subparsers.add_parser(
        "sweep",
        help="basin fractions and minimal disturbance against a parameter",
        description="Basin fractions (with standard errors for sampled states) and the "
        "minimal disturbance from steady sliding for each value of one parameter, given as "
        "--range NAME=LO:HI:COUNT (NAME: D, V0 or a friction-law field; default: D over "
        "[0.8, 1.25] x its Hopf border, 10 values, 4 with --quick). The states: --range "
        "xi=... / xi_dot=... (default 48 x 48, 12 x 12 with --quick) or --samples N. Writes "
        "sweep_<NAME>.nc, sweep_<NAME>.json and a figure to --out.",
    )
    o.add_spec(s)
    _basins.add_states(s, default_n=48)
    o.add_common(s, seed=True)
    s.add_argument("--param", default=None, help=argparse.SUPPRESS)
    s.add_argument("--values", default=None, help=argparse.SUPPRESS)
    s.set_defaults(func=run)


def _values(args, osc, spec):
    names = ["D", "V0", *osc.law.parameter_names]
    ranges = o.parse_ranges(args, names + ["xi", "xi_dot", "x", "x_dot"])
    par = {k: v for k, v in ranges.items() if k in names}
    if args.param is not None or args.values is not None:
        o.log.warning("--param/--values are deprecated; use --range NAME=LO:HI:COUNT")
        name = args.param or "D"
        if name not in names:
            raise o.CliError(f"--param: unknown parameter {name!r}; allowed are {names}")
        if args.values is not None:
            try:
                if ":" in args.values:
                    lo, hi, n = args.values.split(":")
                    vals = np.linspace(float(lo), float(hi), int(n))
                else:
                    vals = np.array([float(x) for x in args.values.split(",")])
            except ValueError:
                raise o.CliError(
                    f"--values: expected lo:hi:count or a comma list, got {args.values!r}"
                ) from None
            if not np.all(np.isfinite(vals)) or vals.size < 1:
                raise o.CliError("--values must be finite numbers")
            par[name] = vals
        else:
            par.setdefault(name, None)
    if len(par) > 1:
        raise o.CliError(f"sweep one parameter at a time; got ranges for {sorted(par)}")
    if not par:
        par = {"D": None}
    ((name, rng),) = par.items()
    if rng is None:
        h = float(jf.hopf_border(osc, name))
        if not np.isfinite(h) or h <= 0:
            h = float(osc.parameter(name))
        vals = np.linspace(0.8 * h, 1.25 * h, 4 if args.quick else 10)
    elif isinstance(rng, np.ndarray):
        vals = rng
    else:
        vals = np.linspace(*rng)
    if name in ("D",) and np.any(vals < 0):
        raise o.CliError(f"--range D: the damping ratio must be >= 0, got {vals.min():g}")
    if name == "V0" and np.any(vals <= 0):
        raise o.CliError(f"--range V0: the belt speed must be > 0, got {vals.min():g}")
    return name, vals


def run(args) -> int:
    _basins.check_states(args)
    o.check_dpi(args)
    osc, spec = o.oscillator(args)
    name, values = _values(args, osc, spec)
    st = _basins.states(args, osc, spec, reserved=["D", "V0", *osc.law.parameter_names])
    out = o.Outputs(args)
    stem = f"sweep_{name}"
    fig_name = o.figure_name(args, stem)
    out.plan(f"{stem}.nc", f"{stem}.json", fig_name)
    out.check()
    _basins.distributed(args)
    n = _basins.n_states(st)
    per = -(-n // min(args.chunk_size, n))
    with o.bar(args, per * len(values), f"sweep {name} ({len(values)} values)", "chunk") as b:
        sw = jf.basin_sweep(
            osc,
            name,
            values,
            st,
            method=args.method,
            dt=args.dt,
            chunk_size=args.chunk_size,
            checkpoint=args.checkpoint,
            progress=False,
            on_chunk=lambda i, lab: b.update(1),
        )
    if jax.process_index() != 0:
        return 0
    ds = jf.to_dataset(sw, osc=osc, **o.provenance_kwargs(args, spec))
    names = [label_name(c) for c in sw.label_codes]
    data = {
        "parameter": name,
        "values": sw.values,
        "label_codes": list(sw.label_codes),
        "label_names": names,
        "fractions": sw.fractions,
        "fraction_stderr": sw.stderr,
        "min_disturbance": sw.min_disturbance,
        "min_disturbance_exact": sw.min_disturbance_exact,
        "averaged_amplitude": sw.averaged_amplitude,
        "hopf_border": sw.hopf_border,
        "specification": o.spec_record(spec),
        "command": args.command_line,
        "jaxfric_version": jf.__version__,
    }
    jp = o.plotting()
    fig, ax = jp.basin_sweep_figure(sw)
    if osc.scales is not None:
        jp.physical_parameter_axis(ax, osc, name)
    paths = [
        out.netcdf(ds, f"{stem}.nc"),
        out.json(data, f"{stem}.json"),
        out.figure(fig, fig_name),
    ]
    if args.json:
        print(o._io.dumps_json(data, indent=2))
    else:
        for v, row in zip(sw.values, sw.fractions):
            parts = ", ".join(f"{nm} {x:.3f}" for nm, x in zip(names, row) if x > 0)
            print(f"{name} = {v:.6g}: {parts}")
    for p in paths:
        o.log.info("wrote %s", p)
    return 0
