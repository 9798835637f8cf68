"""The `jaxfric` command line. A thin layer: it calls only public jaxfric functions."""

from __future__ import annotations

import argparse
import sys


def _enable_x64() -> None:
    # The CLI is an application: it runs in float64 (the library itself never switches this).
    import jax

    jax.config.update("jax_enable_x64", True)


def _cmd_demo(args) -> int:
    import jaxfric as jf

    osc = jf.BeltOscillator.paper_example(D=args.D)
    print(_summary(osc))
    return 0


def _summary(osc) -> str:
    import numpy as np

    sc = osc.scales
    st = osc.linear_stability()
    lines = []
    if sc is not None:
        lines += [
            "Physical parameters",
            f"  m = {float(sc.m):g} kg, c = {float(sc.c):g} N/m, d = {float(sc.d):g} N s/m, "
            f"N = {float(sc.N):g} N, v0 = {float(sc.v0):g} m/s",
            f"  omega0 = {float(sc.omega0):g} rad/s, L = N/c = {float(sc.L):.6g} m, "
            f"velocity scale omega0 L = {float(sc.velocity):.6g} m/s",
        ]
    lines += [
        "Dimensionless oscillator",
        f"  D = {float(osc.D):.6g}, V0 = {float(osc.V0):.6g}, law = {osc.law!r}",
        f"  steady state xi_S = mu(V0) = {float(osc.steady_state()):.6g}",
        f"  friction slope mu'(V0) = {float(osc.friction_slope()):.6g}",
        "Linear stability",
        f"  extended damping K1 = 2D + mu'(V0) = {float(st.extended_damping):.6g}",
        f"  eigenvalues = {np.asarray(st.eigenvalues)}",
        f"  fixed point: {st.kind}",
    ]
    return "\n".join(lines)


# Subcommand modules: each defines `register(subparsers)` that adds its parser(s) and sets
# `func` to a function `(args) -> int`. Add one line per module here.
COMMAND_MODULES = []


def build_parser() -> argparse.ArgumentParser:
    import importlib

    p = argparse.ArgumentParser(
        prog="jaxfric",
        description="Friction-induced vibration of the mass-on-a-belt oscillator.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="analyse the paper's example (built-in defaults)")
    d.add_argument("--D", type=float, default=0.04, help="damping ratio (default 0.04)")
    d.add_argument(
        "--out", default="jaxfric-output", help="folder for the figures (default ./jaxfric-output)"
    )
    d.add_argument("--quick", action="store_true", help="coarser grids, for CI (seconds)")
    d.set_defaults(func=_cmd_demo)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _enable_x64()
    try:
        return int(args.func(args) or 0)
    except ValueError as e:
        print(f"jaxfric: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
