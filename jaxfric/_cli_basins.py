"""`jaxfric basins ...` and `jaxfric sweep ...`: basin maps and basin-fraction sweeps.

A thin layer over the public API (`jaxfric.basins`, `jaxfric.basin_sweep`, `jaxfric.save_basins`,
`jaxfric.plot.basin_map_figure`, `jaxfric.plot.basin_sweep_figure`). A run with `--checkpoint
DIR` writes every chunk to DIR and resumes when started again with the same command.
Several processes: launch the same command once per process with `--coordinator HOST:PORT
--num-processes P --process-id p` (and a shared `--checkpoint`).
"""

from __future__ import annotations

import json
import os


EXAMPLES = ("paper", "cubic")


def _common(p):
    p.add_argument(
        "--example",
        choices=EXAMPLES,
        default="paper",
        help="oscillator: 'paper' (section 3.3, exponential law) or 'cubic' "
        "(mu = 0.4 - 0.9 w + w^3, V0 = 0.5: supercritical, a stable sliding cycle)",
    )
    p.add_argument("--D", type=float, default=None, help="damping ratio (paper 0.04, cubic 0.05)")
    p.add_argument("--n", type=int, default=256, help="grid points per axis (256)")
    p.add_argument(
        "--samples",
        type=int,
        default=None,
        help="use this many uniform random states instead of a grid",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of --samples (0)")
    p.add_argument(
        "--method",
        choices=("fast", "brute"),
        default="fast",
        help="fast (section shortcut, default) or brute (reference)",
    )
    p.add_argument("--dt", type=float, default=0.05, help="RK4 step, dimensionless (0.05)")
    p.add_argument("--chunk-size", type=int, default=65536, help="states per chunk (65536)")
    p.add_argument("--checkpoint", default=None, help="directory for chunk files (resumable)")
    p.add_argument("--out", default="jaxfric-output", help="output folder (./jaxfric-output)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--coordinator", default=None, help="jax.distributed coordinator HOST:PORT")
    p.add_argument("--num-processes", type=int, default=1)
    p.add_argument("--process-id", type=int, default=0)


def register(subparsers) -> None:
    b = subparsers.add_parser(
        "basins",
        help="basin map of initial states (steady sliding / stick-slip / sliding cycles)",
        description="Label a grid (or random samples) of initial states (xi, xi') by the "
        "attractor they reach, with the exact stick/slip switch; write basins.npz, "
        "basins.json and basins.png to --out.",
    )
    _common(b)
    b.set_defaults(func=run_basins)
    s = subparsers.add_parser(
        "sweep",
        help="basin fractions and minimal disturbance against a parameter",
        description="Basin fractions and the minimal disturbance from steady sliding for each "
        "value of --param; writes sweep_<param>.json and sweep_<param>.png to --out.",
    )
    _common(s)
    s.add_argument("--param", default="D", help="D, V0 or a friction-law field (D)")
    s.add_argument(
        "--values", default=None, help="comma list or lo:hi:count (default around the Hopf border)"
    )
    s.set_defaults(func=run_sweep, n=48)


def _oscillator(args):
    import jaxfric as jf

    if args.example == "paper":
        return jf.BeltOscillator.paper_example(D=0.04 if args.D is None else args.D)
    law = jf.Cubic(mu0=0.4, k1=-0.9, k2=0.0, k3=1.0)
    return jf.BeltOscillator(D=0.05 if args.D is None else args.D, V0=0.5, law=law)


def _distributed(args):
    if args.coordinator is not None:
        import jax

        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )


def _states(args, osc):
    import jaxfric as jf

    if args.samples is not None:
        xg, vg = jf.basin_grid(osc, (2, 2))
        return jf.UniformSamples(
            n=args.samples, x_range=(xg[0], xg[-1]), v_range=(vg[0], vg[-1]), seed=args.seed
        )
    return jf.basin_grid(osc, (args.n, args.n))


def run_basins(args) -> int:
    import jax

    import jaxfric as jf
    import jaxfric.plot as jp

    _distributed(args)
    osc = _oscillator(args)
    bm = jf.basins(
        osc,
        _states(args, osc),
        method=args.method,
        dt=args.dt,
        chunk_size=args.chunk_size,
        checkpoint=args.checkpoint,
        progress=False if args.no_progress else None,
    )
    if jax.process_index() == 0:
        os.makedirs(args.out, exist_ok=True)
        path = jf.save_basins(bm, os.path.join(args.out, "basins"))
        jp.save_figure(jp.basin_map_figure(bm), os.path.join(args.out, "basins.png"))
        print(bm.summary())
        print(
            f"wrote {path}, basins.json, basins.png "
            f"({bm.info['time_labelling']:.2f} s labelling, "
            f"{bm.info['time_attractors']:.2f} s attractors)"
        )
    return 0


def _values(args, osc):
    import numpy as np

    import jaxfric as jf

    if args.values is None:
        try:
            h = float(jf.hopf_border(osc, args.param))
        except Exception:
            h = float(osc.parameter(args.param))
        return np.linspace(0.8 * h, 1.25 * h, 10)
    if ":" in args.values:
        lo, hi, n = args.values.split(":")
        return np.linspace(float(lo), float(hi), int(n))
    return np.array([float(x) for x in args.values.split(",")])


def run_sweep(args) -> int:
    import jax
    import numpy as np

    import jaxfric as jf
    import jaxfric.plot as jp

    _distributed(args)
    osc = _oscillator(args)
    values = _values(args, osc)
    sw = jf.basin_sweep(
        osc,
        args.param,
        values,
        _states(args, osc),
        method=args.method,
        dt=args.dt,
        chunk_size=args.chunk_size,
        checkpoint=args.checkpoint,
        progress=False,
    )
    if jax.process_index() == 0:
        os.makedirs(args.out, exist_ok=True)
        data = {
            "param": sw.name,
            "values": sw.values.tolist(),
            "label_codes": list(sw.label_codes),
            "label_names": [jf.label_name(c) for c in sw.label_codes],
            "fractions": sw.fractions.tolist(),
            "stderr": np.where(np.isfinite(sw.stderr), sw.stderr, -1.0).tolist(),
            "min_disturbance": [float(x) for x in sw.min_disturbance],
            "min_disturbance_exact": [float(x) for x in sw.min_disturbance_exact],
            "averaged_amplitude": [float(x) for x in sw.averaged_amplitude],
            "hopf_border": float(sw.hopf_border),
        }
        p = os.path.join(args.out, f"sweep_{args.param}.json")
        with open(p, "w") as f:
            json.dump(data, f, indent=1, default=float)
        jp.save_figure(jp.basin_sweep_figure(sw), os.path.join(args.out, f"sweep_{args.param}.png"))
        for v, row in zip(sw.values, sw.fractions):
            parts = ", ".join(
                f"{jf.label_name(c)} {x:.3f}" for c, x in zip(sw.label_codes, row) if x > 0
            )
            print(f"{args.param} = {v:.6g}: {parts}")
        print(f"wrote {p} and sweep_{args.param}.png")
    return 0
