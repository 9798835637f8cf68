"""The `jaxfric` command line. A thin layer: it calls only public jaxfric functions."""

from __future__ import annotations

import argparse
import sys


def _enable_x64() -> None:
    # The CLI is an application: it runs in float64 (the library itself never switches this).
    import jax

    jax.config.update("jax_enable_x64", True)


# Subcommand modules: each defines `register(subparsers)` that adds its parser(s) and sets
# `func` to a function `(args) -> int`. Add one line per module here.
COMMAND_MODULES = [
    "jaxfric._cli_analyze",
    "jaxfric._cli_basins",
    "jaxfric._cli_bifurcation",
    "jaxfric._cli_demo",
    "jaxfric._cli_fit",
]


def build_parser() -> argparse.ArgumentParser:
    import importlib

    p = argparse.ArgumentParser(
        prog="jaxfric",
        description="Friction-induced vibration of the mass-on-a-belt oscillator.",
    )
    from . import __version__

    p.add_argument("--version", action="version", version=f"jaxfric {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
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
