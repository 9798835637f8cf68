"""The `jaxfric` command: help of every subcommand, and the demo end to end.

The demo's summary is checked against closed forms of the paper's example (section 3.3) and
against the public library functions called independently here (the demo must not type in
any number).
"""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import jaxfric as jf
from jaxfric.cli import build_parser, main


SUBCOMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)


def test_every_command_module_registers_a_subcommand():
    assert {"demo", "analyze", "basins", "sweep", "bifurcation", "fit"} <= set(SUBCOMMANDS)


def test_top_level_help_and_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for name in SUBCOMMANDS:
        assert name in text
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert jf.__version__ in capsys.readouterr().out


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_subcommand_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        main([name, "--help"])
    assert e.value.code == 0
    assert f"usage: jaxfric {name}" in capsys.readouterr().out


def test_unknown_subcommand_is_an_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["no-such-command"])
    assert e.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def _paper_closed_forms(D):
    """The paper's example in closed form: mu(w) = 0.25 + 0.15 exp(-2 w) (w in m/s)."""
    N, c, m, v0 = 9000.0, 25e6, 1.0, 1.0
    omega0 = math.sqrt(c / m)
    L = N / c
    V0 = v0 / (omega0 * L)
    alpha = 2.0 * omega0 * L  # a = 2 s/m in dimensionless speed
    gamma = 0.15 * math.exp(-alpha * V0)
    return {
        "V0": V0,
        "alpha": alpha,
        "steady_state": 0.25 + gamma,
        "friction_slope": -alpha * gamma,
        "extended_damping": 2 * D - alpha * gamma,
        "hopf_border_D": gamma * alpha / 2,
        "stick_exit_state": [0.4 - 2 * D * V0, V0],
        "omega0": omega0,
        "L": L,
    }


@pytest.mark.slow
def test_demo_quick_writes_every_figure_and_library_numbers(tmp_path):
    out = tmp_path / "demo"
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run(
        [sys.executable, "-m", "jaxfric.cli", "demo", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=1200,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    with open(out / "summary.json") as fh:
        s = json.load(fh)

    # every figure exists, is a PNG and is not empty; the user is told where they are
    expected = {"phase_portraits", "basin_map", "bifurcation", "D_alpha_map"}
    assert set(s["figures"]) == expected
    for path in s["figures"].values():
        assert os.path.dirname(path) == str(out)
        with open(path, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
        assert os.path.getsize(path) > 10_000
        assert path in r.stdout
    assert str(out / "summary.json") in r.stdout

    # the analysis against the paper's closed forms (eqs. 5-9, 22)
    D = 0.04
    ref = _paper_closed_forms(D)
    o = s["oscillator"]
    assert o["D"] == pytest.approx(D, rel=1e-14)
    for key in ("V0", "steady_state", "friction_slope", "extended_damping"):
        assert o[key] == pytest.approx(ref[key], rel=1e-12), key
    assert o["stick_exit_state"] == pytest.approx(ref["stick_exit_state"], rel=1e-12)
    assert o["physical"]["omega0"] == pytest.approx(ref["omega0"], rel=1e-14)
    assert o["physical"]["L"] == pytest.approx(ref["L"], rel=1e-14)
    assert o["fixed_point"] == "stable focus"  # 0 < K1 < 2
    assert s["averaging"]["hopf_border_D"] == pytest.approx(ref["hopf_border_D"], rel=1e-10)
    assert s["averaging"]["hopf_type"] == "subcritical"

    # the shooting and stick-slip numbers are the library's, called here independently
    osc = jf.BeltOscillator.paper_example(D=D)
    cycles = jf.find_limit_cycles(osc, amplitudes=(0.01, 0.9 * float(osc.V0)))
    assert len(s["limit_cycles"]) == len(cycles) == 1
    got, c = s["limit_cycles"][0], cycles[0]
    assert got["section_amplitude"] == pytest.approx(float(c.section_amplitude), rel=1e-12)
    assert got["period"] == pytest.approx(float(c.period), rel=1e-12)
    assert got["multiplier"] == pytest.approx(float(c.multiplier), rel=1e-10)
    assert not got["stable"] and got["multiplier"] > 1  # unstable cycle of the subcritical Hopf
    # averaging predicts its amplitude to first order (the paper's point: it is close)
    A_av = [cy["amplitude"] for cy in s["averaging"]["cycles"] if cy["validity"] == "valid"]
    assert len(A_av) == 1
    assert got["velocity_amplitude"] == pytest.approx(A_av[0], rel=0.02)
    for label, d in (("D=0.03", 0.03), ("D=0.04", 0.04)):
        ss = jf.stick_slip_cycle(jf.BeltOscillator.paper_example(D=d))
        assert s["stick_slip"][label]["exists"] == bool(ss.exists)
        assert s["stick_slip"][label]["period"] == pytest.approx(float(ss.period), rel=1e-12)
        # period of the stick-slip cycle: close to (but above) the linear period 2 pi
        assert 2 * math.pi < s["stick_slip"][label]["period"] < 2 * math.pi * 1.1

    # basin fractions: sum to one, both attractors present (stable steady state inside the
    # unstable cycle, stick-slip outside)
    fr = s["basins"]["fractions"]
    assert sum(fr.values()) == pytest.approx(1.0, abs=1e-12)
    assert fr["steady sliding"] > 0 and fr["stick-slip"] > 0
    assert s["basins"]["min_disturbance"] == pytest.approx(
        float(c.section_amplitude), rel=0.1
    )
    assert np.isfinite(s["elapsed_seconds"])


def test_analyze_flag_overrides_the_presets_alternative(capsys):
    # --paper carries D; --d (physical damping) replaces it: d = 2 D m omega0 = 400 N s/m <-> D = 0.04
    assert main(["analyze", "--paper", "--d", "400", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["dimensionless"]["D"] == pytest.approx(0.04, rel=1e-14)
    # both alternatives as flags: an error naming them
    assert main(["analyze", "--paper", "--d", "400", "--D", "0.04"]) == 2
    assert "exactly one of d (N s/m) and D" in capsys.readouterr().err
