"""Shared plumbing of the example scripts (not an example itself).

Every example takes the same two switches:

- quick mode: `--quick` or the environment variable `JAXFRIC_QUICK=1` (CI uses it): coarser
  grids and shorter runs, seconds instead of up to a minute;
- output folder: `--out DIR` or `JAXFRIC_OUT=DIR` (default `examples/output/`).

It also switches float64 on (an application choice; the library never does it itself).
"""

from __future__ import annotations

import argparse
import os
import time

import jax


jax.config.update("jax_enable_x64", True)

_HERE = os.path.dirname(os.path.abspath(__file__))


class Options(argparse.Namespace):
    quick: bool
    out: str

    def path(self, name: str) -> str:
        """The output path of file `name` (the folder is created)."""
        os.makedirs(self.out, exist_ok=True)
        return os.path.join(self.out, name)


def options(doc: str | None = None) -> Options:
    """Parse `--quick` / `--out` (with the environment variables as defaults)."""
    first = (doc or "").strip().splitlines()[0] if doc else None
    p = argparse.ArgumentParser(description=first)
    env_quick = os.environ.get("JAXFRIC_QUICK", "").strip().lower() in ("1", "true", "yes", "on")
    p.add_argument(
        "--quick",
        action="store_true",
        default=env_quick,
        help="run in seconds (coarse grids, short runs); also JAXFRIC_QUICK=1",
    )
    p.add_argument(
        "--out",
        default=os.environ.get("JAXFRIC_OUT") or os.path.join(_HERE, "output"),
        help="output folder for the figure (default examples/output/; also JAXFRIC_OUT)",
    )
    opts = p.parse_args(namespace=Options())
    opts.out = os.path.abspath(opts.out)
    print(f"[{'quick' if opts.quick else 'full'} mode; figures go to {opts.out}]")
    return opts


def save(fig, opts: Options, name: str, *, dpi: int = 100) -> str:
    """Save `fig` as `name` in the output folder at ~100 dpi, close it, print the path."""
    import jaxfric.plot as jp

    path = jp.save_figure(fig, opts.path(name), dpi=dpi)
    print(f"wrote {path}")
    return path


class Timer:
    """`with Timer("label"):` prints the wall time of the block."""

    def __init__(self, label: str):
        self.label = label

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0
        print(f"  [{self.label}: {self.seconds:.2f} s]")
        return False
