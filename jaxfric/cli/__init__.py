"""The `jaxfric` command line. A thin layer: it calls only public jaxfric functions.

One module per command (`_analyze`, `_basins`, `_sweep`, `_bifurcation`, `_fit`, `_demo`,
`_config`), each with `register(subparsers)`; the shared options (oscillator specification,
presets, ranges, outputs, progress, logging) are in `_options`.
"""

from __future__ import annotations

import argparse
import gc
import os
import shlex
import sys

import jax

import jaxfric as jf

from . import (
    _analyze,
    _basins,
    _bifurcation,
    _config,
    _demo,
    _fit,
    _options,
    _sweep,
)


COMMAND_MODULES = (_analyze, _basins, _sweep, _bifurcation, _fit, _demo, _config)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="jaxfric",
        description="Friction-induced vibration of the mass-on-a-belt oscillator.",
    )
    p.add_argument("--version", action="version", version=f"jaxfric {jf.__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for mod in COMMAND_MODULES:
        mod.register(sub)
    return p


def _prepare_runtime(args) -> None:
    # The CLI is an application: float64, and figures only ever go to files.
    jax.config.update("jax_enable_x64", True)
    off = os.environ.get("JAXFRIC_NO_CACHE", "").strip().lower() in ("1", "true", "yes", "on")
    if getattr(args, "no_cache", False) or off:
        _options.log.debug("compilation cache off")
        return
    try:
        where = jf.enable_compilation_cache()
        _options.log.debug("compilation cache: %s", where)
    except ValueError as e:  # a read-only home must not stop the command
        _options.log.warning("compilation cache not enabled: %s", e)


def main(argv: list[str] | None = None) -> int:
    entry = argv is None  # called as the program (the console script), not from Python
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    parser = build_parser()
    args = parser.parse_args(argv)
    args.command_line = shlex.join(["jaxfric", *argv])
    cmd = args.command
    _options.setup_logging(args, cmd)

    def error(msg: str) -> int:
        print(f"jaxfric {cmd}: error: {msg}", file=sys.stderr)
        return 2

    try:
        _prepare_runtime(args)
        rc = int(args.func(args) or 0)
        sys.stdout.flush()
        if entry:
            # The process ends with the command: its objects go to the collector's permanent
            # generation, so that the collections at exit do not walk every object JAX and
            # matplotlib made once more (the outputs are written and closed by now).
            gc.freeze()
        return rc
    except _options.CliError as e:
        return error(str(e))
    except BrokenPipeError:
        # the reader went away (`jaxfric analyze | head`): stop quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        return 141
    except KeyboardInterrupt:
        print(f"jaxfric {cmd}: interrupted", file=sys.stderr)
        return 130
    except FileExistsError as e:
        return error(f"{e}; use --overwrite or another --out")
    except (ValueError, TypeError) as e:
        return error(str(e))
    except OSError as e:
        return error(f"{e.strerror or e}: {e.filename}" if e.filename else str(e))


if __name__ == "__main__":
    sys.exit(main())
