"""Every example script runs in quick mode and writes its figure(s) (issue 8, item 4).

Each `examples/*.py` (except the shared `_common.py`) is run in a fresh interpreter with
`--quick --out <tmp>` and `JAXFRIC_QUICK=1`, as CI does. The test checks the exit code and
that every PNG the script announces (`wrote <path>` lines of `_common.save`) exists, is
non-empty and is a PNG file; at least one PNG must be written.

Slow as a whole (each script compiles its own JAX programs): run with `pytest -m slow
tests/test_examples.py`.
"""

from __future__ import annotations

import os
import pathlib
import re
import resource
import subprocess
import sys
import time

import pytest


pytestmark = pytest.mark.slow

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"
SCRIPTS = sorted(p for p in EXAMPLES.glob("*.py") if not p.name.startswith("_"))
TIMEOUT = 900  # seconds per script; quick mode takes seconds to a minute on a laptop CPU
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_examples_are_found():
    assert len(SCRIPTS) >= 15, SCRIPTS
    assert (EXAMPLES / "_common.py").exists()


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_example_runs_in_quick_mode(script, tmp_path, record_property):
    out = tmp_path / "out"
    env = dict(os.environ, JAXFRIC_QUICK="1", MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    env.pop("JAXFRIC_OUT", None)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, str(script), "--quick", "--out", str(out)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    wall = time.perf_counter() - t0
    record_property("cpu_seconds", round(cpu, 2))
    record_property("wall_seconds", round(wall, 2))
    print(f"{script.name}: wall {wall:.1f} s, CPU {cpu:.1f} s")  # shown with pytest -s / -rP
    log = f"--- stdout ---\n{proc.stdout[-4000:]}\n--- stderr ---\n{proc.stderr[-4000:]}"
    assert proc.returncode == 0, f"{script.name} exited with {proc.returncode}\n{log}"
    assert "[quick mode;" in proc.stdout, f"{script.name} did not run in quick mode\n{log}"
    announced = [pathlib.Path(m) for m in re.findall(r"^wrote (\S+\.png)\b", proc.stdout, re.M)]
    pngs = sorted(set(announced) | set(out.glob("*.png")))
    assert pngs, f"{script.name} wrote no PNG\n{log}"
    for png in pngs:
        assert png.exists(), f"{script.name} announced {png} but it does not exist\n{log}"
        assert png.resolve().parent == out.resolve(), f"{png} is not in the --out folder"
        data = png.read_bytes()
        assert len(data) > 1000, f"{png} is (nearly) empty: {len(data)} bytes"
        assert data.startswith(_PNG_MAGIC), f"{png} is not a PNG file"
