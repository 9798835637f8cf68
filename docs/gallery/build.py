"""Regenerate the gallery: run every example and copy its figure here, size-capped.

Each `examples/<name>.py` writes `<name>.png` (at 100 dpi, `_common.save`). This script runs
them (full mode, or quick mode for those listed in `QUICK`) into a temporary folder and copies
the figures into `docs/gallery/`; a PNG above `MAX_BYTES` is re-encoded with a 256-colour
palette (lossless for the flat colours of line plots, tiny loss on colour maps).

Run: `python docs/gallery/build.py [--from DIR] [names ...]` (`--from DIR`: take the PNGs
from an earlier run's output folder instead of running the examples).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time


HERE = pathlib.Path(__file__).resolve().parent
EXAMPLES = HERE.parent.parent / "examples"
QUICK: set[str] = set()  # examples whose full mode is too slow for the gallery (none so far)
MAX_BYTES = 150_000  # re-encode above this (the hard limit is 200 kB per figure)


def shrink(src: pathlib.Path, dst: pathlib.Path) -> int:
    """Copy `src` to `dst`; re-encode with a palette if it is larger than `MAX_BYTES`."""
    if src.stat().st_size <= MAX_BYTES:
        shutil.copyfile(src, dst)
    else:
        from PIL import Image

        with Image.open(src) as im:
            q = im.convert("RGB").quantize(
                colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
            )
            q.save(dst, optimize=True)
    return dst.stat().st_size


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("names", nargs="*", help="example names (default: all)")
    p.add_argument("--from", dest="src", help="folder with the PNGs of an earlier run")
    args = p.parse_args()
    scripts = sorted(s for s in EXAMPLES.glob("*.py") if not s.name.startswith("_"))
    if args.names:
        scripts = [s for s in scripts if s.stem in args.names]
    src = pathlib.Path(args.src) if args.src else pathlib.Path(tempfile.mkdtemp())
    total = 0
    for s in scripts:
        if not args.src:
            cmd = [sys.executable, str(s), "--out", str(src)]
            env = dict(os.environ, MPLBACKEND="Agg")
            env.pop("JAXFRIC_QUICK", None)
            if s.stem in QUICK:
                cmd.append("--quick")
            t = time.perf_counter()
            subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
            print(f"{s.name}: {time.perf_counter() - t:.1f} s", end="; ")
        size = shrink(src / f"{s.stem}.png", HERE / f"{s.stem}.png")
        total += size
        print(f"{s.stem}.png {size / 1e3:.0f} kB")
        assert size < 200_000, f"{s.stem}.png is {size} bytes"
    print(f"total {total / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
