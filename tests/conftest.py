import os
import pathlib

import jax
import pytest


jax.config.update("jax_enable_x64", True)
# The tests never use a persistent compilation cache (the CLI, called in-process by some tests,
# would turn it on for the whole worker): every run compiles from scratch, as CI and a new user do.
os.environ["JAXFRIC_NO_CACHE"] = "1"

# Long tests listed by node id in slow_ids.txt join the slow set, so the quick suite (plain
# `pytest`) stays within about two minutes on a 2-core CPU; `pytest -m slow` runs them.
_SLOW_IDS = {
    line.strip()
    for line in (pathlib.Path(__file__).parent / "slow_ids.txt").read_text().splitlines()
    if line.strip() and not line.startswith("#")
}


@pytest.hookimpl(tryfirst=True)  # before `-m 'not slow'` deselects
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid in _SLOW_IDS:
            item.add_marker(pytest.mark.slow)
