"""`jaxfric basins [spec flags] --range xi=LO:HI:N --range xi_dot=LO:HI:N --out DIR`: basin map
of initial states, written as `DIR/basins.nc` (netCDF), `basins.json` and a figure.

A thin layer over the public API (`jaxfric.find_attractors`, `jaxfric.basins`,
`jaxfric.to_dataset`, `jaxfric.plot.basin_map_figure`). With `--checkpoint STORE` every chunk is
written to a zarr store and a second identical run resumes. Several processes: launch the
same command once per process with `--coordinator HOST:PORT --num-processes P --process-id p`
and a shared `--checkpoint`.
"""

from __future__ import annotations

import argparse
import math

import jax
import numpy as np

import jaxfric as jf
from jaxfric._basins._codes import label_name

from . import _options as o


def add_states(p, *, default_n: int) -> None:
    """Flags of the initial states (grid or random samples) and of the labelling."""
    o.add_range(
        p,
        "grid axis: xi=LO:HI:N and/or xi_dot=LO:HI:N (dimensionless), or x / x_dot in m and "
        f"m/s for a physical spec; default {default_n} points per axis around steady sliding "
        "(--quick: fewer)",
    )
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        metavar="N",
        help="N uniform random states in the box of the ranges instead of a grid (see --seed)",
    )
    p.add_argument(
        "--method",
        choices=("fast", "brute"),
        default="fast",
        help="fast (section shortcut, default) or brute (reference)",
    )
    p.add_argument("--dt", type=float, default=0.05, help="RK4 step, dimensionless (0.05)")
    p.add_argument("--chunk-size", type=int, default=65536, help="states per chunk (65536)")
    p.add_argument(
        "--checkpoint",
        default=None,
        metavar="STORE",
        help="zarr store of the labels, chunk by chunk (resumable)",
    )
    p.add_argument("--coordinator", default=None, help="jax.distributed coordinator HOST:PORT")
    p.add_argument("--num-processes", type=int, default=1)
    p.add_argument("--process-id", type=int, default=0)
    # deprecated aliases
    p.add_argument("--n", type=int, default=None, dest="old_n", help=argparse.SUPPRESS)
    p.add_argument("--no-progress", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(default_n=default_n)


def register(subparsers) -> None:
    b = subparsers.add_parser(
        "basins",
        help="basin map of initial states (steady sliding / stick-slip / sliding cycles)",
        description="Label a grid (or random samples) of initial states (xi, xi') by the "
        "attractor they reach, with the exact stick/slip switch; write basins.nc (labels on "
        "xi, xi_dot or on the sample index, fractions with standard errors, attractors, the "
        "parameters), basins.json and a figure to --out. Without any oscillator flag: the "
        "paper preset.",
    )
    o.add_spec(b)
    add_states(b, default_n=256)
    o.add_common(b, seed=True)
    b.set_defaults(func=run)


def check_states(args) -> None:
    if args.samples is not None and args.samples < 1:
        raise o.CliError(f"--samples must be a positive integer, got {args.samples}")
    if args.chunk_size < 1:
        raise o.CliError(f"--chunk-size must be a positive integer, got {args.chunk_size}")
    if not (math.isfinite(args.dt) and args.dt > 0):
        raise o.CliError(f"--dt must be a positive number, got {args.dt:g}")
    if args.old_n is not None and args.old_n < 1:
        raise o.CliError(f"--n must be a positive integer, got {args.old_n}")
    if args.num_processes < 1 or not 0 <= args.process_id < args.num_processes:
        raise o.CliError("--process-id must be in 0 .. --num-processes - 1")
    if args.no_progress:
        o.log.warning("--no-progress is deprecated; use -q/--quiet")
        args.quiet = True
        o.log.setLevel("WARNING")


def states(args, osc, spec, *, reserved=()):
    """Grid `(xg, vg)` or `UniformSamples` (dimensionless) of the `--range` flags."""
    names = ("xi", "xi_dot", "x", "x_dot")
    allowed = [n for n in names if spec["units"] == "physical" or n in ("xi", "xi_dot")]
    ranges = o.parse_ranges(args, allowed + list(reserved))
    ranges = {k: v for k, v in ranges.items() if k in names}
    if ("x" in ranges and "xi" in ranges) or ("x_dot" in ranges and "xi_dot" in ranges):
        raise o.CliError("--range: give a position axis once (xi or x) and a velocity axis once")
    n = args.old_n or (max(8, args.default_n // 4) if args.quick else args.default_n)
    if args.old_n is not None:
        o.log.warning("--n is deprecated; use --range xi=LO:HI:N --range xi_dot=LO:HI:N")
    xg, vg = jf.basin_grid(osc, (n, n))
    axes = {"x": (xg[0], xg[-1], n), "v": (vg[0], vg[-1], n)}
    sc = osc.scales
    for key, axis, scale in (
        ("xi", "x", 1.0),
        ("xi_dot", "v", 1.0),
        ("x", "x", None if sc is None else float(sc.L)),
        ("x_dot", "v", None if sc is None else float(sc.velocity)),
    ):
        if key in ranges:
            lo, hi, k = ranges[key]
            s = 1.0 if scale is None else scale
            axes[axis] = (lo / s, hi / s, k)
    if args.samples is not None:
        return jf.UniformSamples(
            n=args.samples,
            x_range=axes["x"][:2],
            v_range=axes["v"][:2],
            key=jax.random.key(args.seed),
        )
    total = axes["x"][2] * axes["v"][2]
    if total > 2**31 - 1:
        raise o.CliError(f"the grid has {total} states; at most 2**31 - 1")
    return np.linspace(*axes["x"]), np.linspace(*axes["v"])


def n_states(st) -> int:
    if isinstance(st, tuple):
        return len(st[0]) * len(st[1])
    return int(st.n)


def distributed(args) -> None:
    if args.coordinator is not None:
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )


def label_map(args, osc, st, *, bar=None, checkpoint=None):
    """Attractor search (one phase) and the labelling (a bar over the chunks)."""
    with o.phase(args, "attractor search"):
        att = jf.find_attractors(osc, method=args.method, dt=args.dt)
    own = bar is None
    if own:
        n = n_states(st)
        size = min(args.chunk_size, n)
        bar = o.bar(args, -(-n // size), "labelling chunks", unit="chunk")
    try:
        return jf.basins(
            osc,
            st,
            method=args.method,
            dt=args.dt,
            chunk_size=args.chunk_size,
            checkpoint=checkpoint,
            progress=False,
            attractors=att,
            on_chunk=lambda i, lab: bar.update(1),
        )
    finally:
        if own:
            bar.close()


def summary(bm, spec, args) -> dict:
    fr, se = bm.fractions, bm.fraction_stderr
    return {
        "kind": bm.kind,
        "n_states": int(np.asarray(bm.labels).size),
        "labels": {
            label_name(k): {"code": int(k), "fraction": fr[k], "stderr": se.get(k)} for k in fr
        },
        "min_disturbance": bm.min_disturbance,
        "min_disturbance_exact": bm.min_disturbance_exact,
        "attractors": {
            "steady_state": bm.attractors.steady_state,
            "steady_stable": bool(bm.attractors.steady_stable),
            "cycles": [
                {
                    "section_amplitude": c.section_amplitude,
                    "period": c.period,
                    "multiplier": c.multiplier,
                    "stable": bool(c.stable),
                }
                for c in bm.attractors.cycles
            ],
            "stick_slip_exists": bool(bm.attractors.stick_slip.exists),
        },
        "time_attractors_s": bm.info.get("time_attractors"),
        "time_labelling_s": bm.info.get("time_labelling"),
        "specification": o.spec_record(spec),
        "command": args.command_line,
        "jaxfric_version": jf.__version__,
    }


def figure(args, bm, osc):
    jp = o.plotting()
    fig, ax = jp.basin_map_figure(bm)
    if osc.scales is not None:
        jp.physical_axes(ax, osc)
    return fig


def run(args) -> int:
    check_states(args)
    o.check_dpi(args)
    osc, spec = o.oscillator(args)
    st = states(args, osc, spec)
    out = o.Outputs(args)
    fig_name = o.figure_name(args, "basins")
    out.plan("basins.nc", "basins.json", fig_name)
    out.check()
    distributed(args)
    bm = label_map(args, osc, st, checkpoint=args.checkpoint)
    if jax.process_index() != 0:
        return 0
    ds = jf.to_dataset(bm, **o.provenance_kwargs(args, spec))
    data = summary(bm, spec, args)
    paths = [out.netcdf(ds, "basins.nc"), out.json(data, "basins.json")]
    paths.append(out.figure(figure(args, bm, osc), fig_name))
    if args.json:
        print(o._io.dumps_json(data, indent=2))
    else:
        print(bm.summary())
    for p in paths:
        o.log.info("wrote %s", p)
    return 0
