"""The persistent compilation cache: a second fresh process reads what the first one wrote."""

import json
import os
import pathlib
import subprocess
import sys

import jax
import numpy as np
import pytest

import jaxfric as jf
from jaxfric import _cache


# A child process: switch the cache on, compile one small kernel (far below JAX's default
# 1 s threshold), count cache hits through JAX's public monitoring events, report as JSON.
_CHILD = r"""
import json, sys
import jax
import jax.numpy as jnp
hits = []
jax.monitoring.register_event_listener(
    lambda name, **kw: hits.append(name) if name == "/jax/compilation_cache/cache_hits" else None
)
import jaxfric as jf
from jax._src import compilation_cache as cc
path = jf.enable_compilation_cache(sys.argv[1])
f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) ** 2) - 0.25)
y = f(jnp.linspace(0.0, 1.0, 7))
print(json.dumps({"path": str(path), "hits": len(hits), "sum": float(y.sum()),
                  "cache_class": type(cc._cache).__name__}))
"""


def _spawn(folder, env=None):
    full_env = dict(os.environ)
    full_env.pop(_cache.NO_CACHE_ENV, None)
    full_env.update(env or {})
    # -W error: a half-written entry would surface as JAX's "Error reading persistent
    # compilation cache entry" warning; here it fails the child.
    return subprocess.Popen(
        [sys.executable, "-W", "error", "-c", _CHILD, str(folder)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=full_env,
    )


def _result(proc):
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def _entries(folder):
    return sorted(p.name for p in pathlib.Path(folder).iterdir() if p.name.endswith("-cache"))


def test_second_process_hits_the_cache(tmp_path):
    folder = tmp_path / "cache"
    # Two processes start on the empty folder at the same time and write the same entries.
    first = [_spawn(folder), _spawn(folder)]
    cold = [_result(p) for p in first]
    written = _entries(folder)
    assert written, "no cache entry was written for a sub-second compilation"
    assert all(r["path"] == str(folder) for r in cold)
    assert all(r["cache_class"] == "_AtomicFileCache" for r in cold)
    # No temporary files are left behind by the atomic writes.
    assert not [p for p in folder.iterdir() if p.name.endswith(".part")]

    warm = _result(_spawn(folder))
    assert warm["hits"] >= 1
    assert _entries(folder) == written  # everything was read back, nothing recompiled
    # The children run in float32; the reference is numpy in float64.
    expected = float(np.sum(np.cumsum(np.sin(np.linspace(0.0, 1.0, 7)) ** 2) - 0.25))
    assert warm["sum"] == pytest.approx(expected, rel=1e-5)
    assert all(r["sum"] == pytest.approx(expected, rel=1e-5) for r in cold)


def test_no_cache_environment_variable(tmp_path, monkeypatch):
    folder = tmp_path / "never"
    for value in ("1", "true", "YES", "on"):
        monkeypatch.setenv(_cache.NO_CACHE_ENV, value)
        assert jf.enable_compilation_cache(folder) is None
    assert not folder.exists()


def test_default_folder(tmp_path, monkeypatch):
    monkeypatch.delenv(_cache.CACHE_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.default_cache_dir() == tmp_path / "xdg" / "jaxfric" / f"jax-{jax.__version__}"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert _cache.default_cache_dir() == (
        tmp_path / "home" / ".cache" / "jaxfric" / f"jax-{jax.__version__}"
    )
    monkeypatch.setenv(_cache.CACHE_DIR_ENV, str(tmp_path / "mine"))
    assert _cache.default_cache_dir() == tmp_path / "mine"


def test_unwritable_path_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.delenv(_cache.NO_CACHE_ENV, raising=False)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(ValueError, match="path="):
        jf.enable_compilation_cache(blocker / "sub")
