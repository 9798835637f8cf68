"""Basins at scale, in subprocesses: two host devices (sharded chunks), two jax.distributed
processes, and a run killed mid-way then resumed. All must reproduce the single-process map."""

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import jaxfric as jf


pytestmark = pytest.mark.slow

SCRIPT = textwrap.dedent(
    """
    import json, os, sys, time
    import jax
    jax.config.update("jax_enable_x64", True)
    mode = sys.argv[1]
    out = sys.argv[2]
    if mode == "dist":
        pid, port = int(sys.argv[3]), int(sys.argv[4])
        jax.distributed.initialize(
            coordinator_address=f"127.0.0.1:{port}", num_processes=2, process_id=pid
        )
    import numpy as np
    import jaxfric as jf

    osc = jf.BeltOscillator.paper_example(D=0.04)
    g = jf.basin_grid(osc, (20, 20))
    kw = dict(chunk_size=50)
    if mode == "slow":
        kw["checkpoint"] = sys.argv[3]
        kw["on_chunk"] = lambda i, lab: time.sleep(float(sys.argv[4]))
    if mode == "dist" and len(sys.argv) > 5:
        kw["checkpoint"] = sys.argv[5]
    bm = jf.basins(osc, g, **kw)
    info = {k: bm.info[k] for k in ("chunks_computed", "chunks_loaded", "devices",
                                     "process_count", "process_index")}
    np.save(out + ".npy", bm.labels)
    with open(out + ".json", "w") as f:
        json.dump(info, f)
    if mode == "dist":
        jax.distributed.shutdown()
    """
)


@pytest.fixture(scope="module")
def reference():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    return jf.basins(osc, jf.basin_grid(osc, (20, 20)), chunk_size=50).labels


def _env(**extra):
    env = dict(os.environ)
    env["JAX_PLATFORMS"] = "cpu"
    env.update(extra)
    return env


def _write_script(tmp_path):
    p = tmp_path / "run_basins.py"
    p.write_text(SCRIPT)
    return str(p)


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_two_host_devices_sharded(tmp_path, reference):
    script = _write_script(tmp_path)
    out = str(tmp_path / "shard")
    env = _env(XLA_FLAGS="--xla_force_host_platform_device_count=2")
    subprocess.run([sys.executable, script, "plain", out], env=env, check=True, timeout=600)
    info = json.loads(Path(out + ".json").read_text())
    assert info["devices"] == 2
    assert np.array_equal(np.load(out + ".npy"), reference)


@pytest.mark.parametrize("shared_dir", [False, True])
def test_two_processes_jax_distributed(tmp_path, reference, shared_dir):
    script = _write_script(tmp_path)
    port = _free_port()
    procs = []
    for pid in (0, 1):
        args = [sys.executable, script, "dist", str(tmp_path / f"p{pid}"), str(pid), str(port)]
        if shared_dir:
            args.append(str(tmp_path / "ck"))
        procs.append(subprocess.Popen(args, env=_env()))
    for p in procs:
        assert p.wait(timeout=600) == 0
    infos = [json.loads((tmp_path / f"p{pid}.json").read_text()) for pid in (0, 1)]
    assert [i["process_count"] for i in infos] == [2, 2]
    # each process computed its share (i % 2 == process index) and nothing else
    assert infos[0]["chunks_computed"] == [0, 2, 4, 6]
    assert infos[1]["chunks_computed"] == [1, 3, 5, 7]
    for pid in (0, 1):
        assert np.array_equal(np.load(tmp_path / f"p{pid}.npy"), reference)


def test_killed_run_resumes_without_loss_or_recompute(tmp_path, reference):
    script = _write_script(tmp_path)
    ck = tmp_path / "ck"
    out = str(tmp_path / "killed")
    p = subprocess.Popen([sys.executable, script, "slow", out, str(ck), "1.0"], env=_env())
    try:
        deadline = time.time() + 300
        while time.time() < deadline:
            n = len(list((ck / "labels" / "c").glob("[0-9]"))) if ck.exists() else 0
            if n >= 2:
                break
            if p.poll() is not None:
                pytest.fail("the run finished before it could be killed")
            time.sleep(0.05)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    done_before = sorted(int(f.name) for f in (ck / "labels" / "c").glob("*") if f.name.isdigit())
    assert 2 <= len(done_before) < 8
    logged = [int(x) for x in (ck / "labels" / "computed_p0.log").read_text().split()]
    assert set(logged) <= set(done_before)
    osc = jf.BeltOscillator.paper_example(D=0.04)
    bm = jf.basins(osc, jf.basin_grid(osc, (20, 20)), chunk_size=50, checkpoint=ck)
    assert bm.info["chunks_loaded"] == done_before
    assert sorted(set(bm.info["chunks_computed"]) | set(done_before)) == list(range(8))
    assert not set(bm.info["chunks_computed"]) & set(done_before)
    assert np.array_equal(bm.labels, reference)
