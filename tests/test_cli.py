"""The `jaxfric` command: help of every subcommand, the oscillator specification (presets,
TOML files, flags), every command against the library call with the same oscillator, the
files it writes, malformed invocations, and the demo end to end.

The demo's summary is checked against closed forms of the paper's example (section 3.3) and
against the public library functions called independently here (the demo must not type in
any number). Commands run in-process via `main(argv)` (fast: one JAX process), a few in a
subprocess.
"""

import json
import math
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import jaxfric as jf
from jaxfric.cli import build_parser, main


SUBCOMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)
BELT_FLAGS = [
    "--D",
    "0.05",
    "--V0",
    "1.5",
    "--law",
    "exponential",
    "--law-param",
    "mu_inf=0.5",
    "--law-param",
    "dmu=0.5",
    "--law-param",
    "alpha=2",
]
SMALL_GRID = ["--range", "xi=-2:2:9", "--range", "xi_dot=0:2:7"]


@pytest.fixture(autouse=True)
def _no_compilation_cache(monkeypatch):
    # the tests must not write a persistent cache into the user's home
    monkeypatch.setenv("JAXFRIC_NO_CACHE", "1")


def _belt():
    law = jf.ExponentialDecay(mu_inf=0.5, dmu=0.5, alpha=2.0)
    return jf.BeltOscillator(D=0.05, V0=1.5, law=law)


def _paper_m2():
    law = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)
    return jf.BeltOscillator.from_physical(m=2.0, c=25e6, d=400.0, N=9000.0, v0=1.0, law=law)


USER_TOML = textwrap.dedent("""
    # the paper's oscillator with a heavier mass, in SI units
    [oscillator]
    m = 2.0
    c = 25.0e6
    d = 400.0
    N = 9000.0
    v0 = 1.0
    [law]
    name = "exponential"
    mu_inf = 0.25
    dmu = 0.15
    alpha = 2.0
""")


def _json_out(capsys):
    text = capsys.readouterr().out
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"invalid JSON constant {c}"))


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
    cycles = jf.find_limit_cycles(osc, amplitude_range=(0.01, 0.9 * float(osc.V0)))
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
    assert s["basins"]["min_disturbance"] == pytest.approx(float(c.section_amplitude), rel=0.1)
    assert np.isfinite(s["elapsed_seconds"])


# --------------------------------------------------------------------------- specification
def test_preset_paper_m2_keeps_c_and_d(capsys):
    assert main(["config", "show", "--json", "--preset", "paper", "--m", "2"]) == 0
    rec = _json_out(capsys)
    assert rec["units"] == "physical"
    assert rec["oscillator"] == {"m": 2.0, "c": 25e6, "d": 400.0, "N": 9000.0, "v0": 1.0}
    assert main(["analyze", "--json", "--preset", "paper", "--m", "2"]) == 0
    res = _json_out(capsys)
    # closed forms: omega0 = sqrt(c/m), D = d / (2 m omega0), V0 = v0 / (omega0 N / c)
    omega0 = math.sqrt(25e6 / 2.0)
    assert res["dimensionless"]["D"] == pytest.approx(400.0 / (2 * 2.0 * omega0), rel=1e-14)
    assert res["dimensionless"]["V0"] == pytest.approx(1.0 / (omega0 * 9000.0 / 25e6), rel=1e-14)
    assert res["physical"]["c"] == pytest.approx(25e6, rel=1e-14)
    assert res["physical"]["d"] == pytest.approx(400.0, rel=1e-14)


def test_a_flag_replaces_only_its_quantity_or_its_alternative(capsys):
    # --D replaces the preset's d (d = 2 D sqrt(c m)), and keeps m, c, N, v0
    assert main(["config", "show", "--json", "--preset", "paper", "--D", "0.03"]) == 0
    o = _json_out(capsys)["oscillator"]
    assert o["d"] == pytest.approx(2 * 0.03 * math.sqrt(25e6 * 1.0), rel=1e-14)
    assert (o["m"], o["c"], o["N"], o["v0"]) == (1.0, 25e6, 9000.0, 1.0)
    # --omega0 replaces c; a law flag of the same law keeps the other law parameters
    assert (
        main(
            [
                "config",
                "show",
                "--json",
                "--preset",
                "paper",
                "--omega0",
                "4000",
                "--law-param",
                "alpha=3",
            ]
        )
        == 0
    )
    rec = _json_out(capsys)
    assert rec["oscillator"]["c"] == pytest.approx(1.0 * 4000.0**2, rel=1e-14)
    assert rec["law"] == {"name": "exponential", "mu_inf": 0.25, "dmu": 0.15, "alpha": 3.0}
    # the old --paper flag is the paper preset
    assert main(["analyze", "--paper", "--d", "400", "--json"]) == 0
    assert _json_out(capsys)["dimensionless"]["D"] == pytest.approx(0.04, rel=1e-14)


def test_config_show_toml_reads_back_to_the_same_oscillator(tmp_path, capsys):
    assert main(["config", "show", "--preset", "paper", "--m", "2", "--law-param", "dmu=0.2"]) == 0
    toml = capsys.readouterr().out
    path = tmp_path / "spec.toml"
    path.write_text(toml)
    assert main(["analyze", "--json", "--config", str(path)]) == 0
    a = _json_out(capsys)
    assert (
        main(["analyze", "--json", "--preset", "paper", "--m", "2", "--law-param", "dmu=0.2"]) == 0
    )
    b = _json_out(capsys)
    assert a["dimensionless"] == b["dimensionless"]
    assert a["averaging"] == b["averaging"]


def test_presets_have_one_definition_each(capsys):
    assert main(["config", "presets"]) == 0
    text = capsys.readouterr().out
    for name in ("paper", "belt", "cubic"):
        assert f"--preset {name}" in text
    assert main(["config", "show", "--json", "--preset", "cubic"]) == 0
    rec = _json_out(capsys)
    assert rec["law"] == {"name": "cubic", "mu0": 0.4, "k1": -0.9, "k2": 0.0, "k3": 1.0}


# --------------------------------------------------------------------------- each command
def test_analyze_belt_and_user_toml_equal_the_library(tmp_path, capsys):
    assert main(["analyze", "--json", *BELT_FLAGS]) == 0
    res = _json_out(capsys)
    osc = _belt()
    assert res["steady_state"]["xi_S"] == pytest.approx(float(osc.steady_state()), rel=1e-14)
    st = osc.linear_stability()
    assert res["linear_stability"]["extended_damping"] == pytest.approx(
        float(st.extended_damping), rel=1e-14
    )
    # K1 = 2 D + mu'(V0) with mu' = -alpha dmu exp(-alpha V0) (closed form)
    assert res["linear_stability"]["extended_damping"] == pytest.approx(
        0.1 - 2 * 0.5 * math.exp(-3.0), rel=1e-12
    )
    assert res["hopf_border"]["value"] == pytest.approx(float(jf.hopf_border(osc, "D")), rel=1e-12)
    path = tmp_path / "user.toml"
    path.write_text(USER_TOML)
    out = tmp_path / "an"
    assert main(["analyze", "--json", "--config", str(path), "--out", str(out)]) == 0
    res = _json_out(capsys)
    ref = _paper_m2()
    assert res["dimensionless"]["D"] == pytest.approx(float(ref.D), rel=1e-14)
    assert res["steady_state"]["xi_S"] == pytest.approx(float(ref.steady_state()), rel=1e-14)
    saved = json.loads((out / "analysis.json").read_text())
    assert saved["specification"]["oscillator"]["m"] == 2.0


def test_basins_belt_equals_the_library_and_writes_netcdf(tmp_path, capsys):
    import xarray as xr

    out = tmp_path / "b"
    assert main(["basins", *BELT_FLAGS, *SMALL_GRID, "--out", str(out), "-q"]) == 0
    capsys.readouterr()
    osc = _belt()
    bm = jf.basins(osc, (np.linspace(-2, 2, 9), np.linspace(0, 2, 7)))
    ds = xr.open_dataset(out / "basins.nc", engine="h5netcdf")
    np.testing.assert_array_equal(ds["labels"].values, bm.labels)
    np.testing.assert_array_equal(ds["xi"].values, np.linspace(-2, 2, 9))
    assert ds["xi"].attrs["units"] == "1"
    for key in ("jaxfric_version", "command", "created", "platform", "parameters", "spec"):
        assert key in ds.attrs, key
    assert ds.attrs["jaxfric_version"] == jf.__version__
    assert ds.attrs["command"].startswith("jaxfric basins --D 0.05")
    assert json.loads(ds.attrs["parameters"])["law_parameters"] == {
        "mu_inf": 0.5,
        "dmu": 0.5,
        "alpha": 2.0,
    }
    assert ds.attrs["D"] == 0.05 and ds.attrs["law"] == "ExponentialDecay"
    fr = dict(zip(ds["label"].values.tolist(), ds["fraction"].values.tolist()))
    for k, v in bm.fractions.items():
        assert fr[k] == pytest.approx(v, abs=0)
    ds.close()
    data = json.loads((out / "basins.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    # a grid has no standard error: null, not NaN
    assert data["labels"]["steady sliding"]["stderr"] is None
    assert (out / "basins.png").stat().st_size > 1000
    # jf.open_result reads it back
    back = jf.open_result(out / "basins.nc")
    np.testing.assert_array_equal(back["labels"].values, bm.labels)


def test_basins_user_toml_physical_ranges_and_samples(tmp_path, capsys):
    path = tmp_path / "user.toml"
    path.write_text(USER_TOML)
    osc = _paper_m2()
    L, vel = float(osc.scales.L), float(osc.scales.velocity)
    out = tmp_path / "b"
    # ranges in m and m/s for a physical specification
    args = [
        "basins",
        "--config",
        str(path),
        "--range",
        f"x={-0.5 * L}:{1.0 * L}:6",
        "--range",
        f"x_dot={-0.6 * vel}:{0.6 * vel}:5",
        "--out",
        str(out),
        "--json",
    ]
    assert main(args) == 0
    res = _json_out(capsys)
    bm = jf.basins(osc, (np.linspace(-0.5, 1.0, 6), np.linspace(-0.6, 0.6, 5)))
    got = jf.open_result(out / "basins.nc")
    np.testing.assert_array_equal(got["labels"].values, bm.labels)
    assert res["labels"]["stick-slip"]["fraction"] == pytest.approx(bm.fractions[jf.STICK_SLIP])
    # random samples with a seed, fractions with standard errors
    out2 = tmp_path / "s"
    args = [
        "basins",
        "--config",
        str(path),
        "--samples",
        "40",
        "--seed",
        "3",
        "--out",
        str(out2),
        "-q",
    ]
    assert main(args) == 0
    capsys.readouterr()
    xg, vg = jf.basin_grid(osc, (2, 2))
    ref = jf.basins(
        osc,
        jf.UniformSamples(
            n=40, x_range=(xg[0], xg[-1]), v_range=(vg[0], vg[-1]), key=jax.random.key(3)
        ),
    )
    got = jf.open_result(out2 / "basins.nc")
    np.testing.assert_array_equal(got["labels"].values, ref.labels)
    assert got["labels"].dims == ("sample",)
    p = ref.fraction(jf.STICK_SLIP)
    se = float(got["fraction_stderr"].sel(label=jf.STICK_SLIP))
    assert se == pytest.approx(math.sqrt(p * (1 - p) / 40), rel=1e-12)


def test_sweep_belt_equals_the_library(tmp_path, capsys):
    out = tmp_path / "sw"
    args = [
        "sweep",
        *BELT_FLAGS,
        "--range",
        "D=0.04:0.06:2",
        "--range",
        "xi=-2:2:6",
        "--range",
        "xi_dot=0:2:5",
        "--out",
        str(out),
        "-q",
    ]
    assert main(args) == 0
    capsys.readouterr()
    ref = jf.basin_sweep(
        _belt(), "D", np.linspace(0.04, 0.06, 2), (np.linspace(-2, 2, 6), np.linspace(0, 2, 5))
    )
    ds = jf.open_result(out / "sweep_D.nc")
    np.testing.assert_allclose(ds["fraction"].values, ref.fractions, rtol=0, atol=0)
    np.testing.assert_array_equal(ds["D"].values, [0.04, 0.06])
    assert ds.attrs["kind"] == "basin_sweep" and ds.attrs["V0"] == 1.5
    data = json.loads((out / "sweep_D.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert data["fraction_stderr"][0][0] is None  # grid: no standard error


def test_fit_user_toml_equals_the_library(tmp_path, capsys):
    w = np.linspace(0.02, 2.0, 25)
    mu = 0.25 + 0.15 * np.exp(-2.0 * w) + 0.002 * np.sin(7 * w)
    csv_path = tmp_path / "mu.csv"
    csv_path.write_text(
        "v [m/s],mu\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(w, mu))
    )
    cfg = tmp_path / "user.toml"
    cfg.write_text(USER_TOML)
    out = tmp_path / "fit"
    args = ["fit", str(csv_path), "--config", str(cfg), "--draws", "100", "--out", str(out)]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "Hopf border" in text
    ref = jf.fit_friction("exponential", w, mu)
    ds = jf.open_result(out / "fit.nc")
    np.testing.assert_allclose(ds["value"].values, np.asarray(ref.values), rtol=1e-10)
    np.testing.assert_allclose(ds["stderr"].values, np.asarray(ref.stderr), rtol=1e-8)
    assert list(ds["parameter"].values) == list(ref.names)
    assert ds["w"].attrs["units"] == "m/s"
    assert json.loads(ds.attrs["spec"])["oscillator"]["m"] == 2.0
    assert (out / "fit.png").exists()
    # the belt case is dimensionless: the consequences need a physical oscillator
    assert main(["fit", str(csv_path), *BELT_FLAGS[:4], "--out", str(tmp_path / "x")]) == 2
    assert "physical oscillator" in capsys.readouterr().err


@pytest.mark.slow
def test_bifurcation_belt_and_user_toml_equal_the_library(tmp_path, capsys):
    out = tmp_path / "bif"
    args = ["bifurcation", "--preset", "belt", "--range", "D=0.02:0.04:5", "--out", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    osc = _belt()
    bd = jf.numerical_bifurcation_diagram(osc.replace(D=0.03), "D", (0.02, 0.04), n=5)
    ds = jf.open_result(out / "bifurcation_D.nc")
    np.testing.assert_allclose(
        ds["stick_slip_period"].values, np.asarray(bd.stick_slip.cycles.period), rtol=1e-12
    )
    assert ds.attrs["linear_border"] == pytest.approx(float(bd.linear_border), rel=1e-12)
    cfg = tmp_path / "user.toml"
    cfg.write_text(USER_TOML)
    out2 = tmp_path / "bif2"
    assert main(["bifurcation", "--config", str(cfg), "--quick", "--out", str(out2)]) == 0
    ds = jf.open_result(out2 / "bifurcation_D.nc")
    assert ds.attrs["physical_m"] == 2.0


def test_demo_default_arguments_parse():
    args = build_parser().parse_args(["demo", "--out", "x", "--quick"])
    assert args.quick and args.out == "x" and args.format == "png"


# --------------------------------------------------------------------------- files
def test_files_honour_the_umask(tmp_path, capsys):
    old = os.umask(0o002)
    try:
        out = tmp_path / "u"
        assert main(["analyze", "--preset", "belt", "--out", str(out), "-q"]) == 0
        capsys.readouterr()
        assert (out / "analysis.json").stat().st_mode & 0o777 == 0o664
        ds = jf.to_dataset(
            jf.stability_map(
                _belt(), ("D", np.linspace(0, 0.1, 3)), ("alpha", np.linspace(1, 3, 2))
            )
        )
        jf.save_result(ds, out / "m.nc")
        assert (out / "m.nc").stat().st_mode & 0o777 == 0o664
    finally:
        os.umask(old)


def test_importing_jaxfric_plot_keeps_the_backend():
    code = (
        "import matplotlib; matplotlib.use('svg'); import jaxfric.plot; "
        "assert matplotlib.get_backend().lower() == 'svg', matplotlib.get_backend()"
    )
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr


def test_the_command_line_loads_matplotlib_only_to_draw():
    # `jaxfric --help`, and any command before it draws, starts without matplotlib's import
    code = "import sys, jaxfric.cli; assert 'matplotlib' not in sys.modules, 'imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    code = (
        "import jaxfric.cli._options as o; import matplotlib; "
        "plt = o.pyplot(); assert matplotlib.get_backend().lower() == 'agg'; "
        "jp = o.plotting(); assert jp.__name__ == 'jaxfric.plot'"
    )
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr


def test_plot_functions_take_ax_and_return_fig_and_ax():
    import matplotlib.pyplot as plt

    import jaxfric.plot as jp

    smap = jf.stability_map(_belt(), ("D", np.linspace(0, 0.1, 3)), ("alpha", np.linspace(1, 3, 2)))
    fig, ax = plt.subplots()
    got = jp.stability_map_figure(smap, ax=ax)
    assert got == (fig, ax)
    top = jp.physical_parameter_axis(ax, _paper_m2(), "D")
    # the top axis shows d = 2 D m omega0 in N s/m
    assert top.get_xlabel().startswith("damping d")
    plt.close(fig)


# --------------------------------------------------------------------------- errors
def _write(tmp, name, text):
    p = tmp / name
    p.write_text(text)
    return str(p)


def _bad_cases(tmp):
    """(argv, words the message must contain)."""
    good_csv = _write(
        tmp,
        "ok.csv",
        "v [m/s],mu\n"
        + "".join(f"{0.1 * k},{0.25 + 0.15 * math.exp(-0.2 * k)}\n" for k in range(1, 12)),
    )
    empty_csv = _write(tmp, "empty.csv", "")
    header_csv = _write(tmp, "header.csv", "v [m/s],mu\n")
    cols_csv = _write(tmp, "cols.csv", "time,force\n1,2\n3,4\n5,6\n")
    nan_csv = _write(tmp, "nan.csv", "v [m/s],mu\n0.1,0.3\n0.2,nan\n0.3,0.28\n0.4,0.27\n0.5,0.26\n")
    bad_toml = _write(tmp, "bad.toml", "[oscillator\nm = 1")
    str_toml = _write(tmp, "str.toml", '[oscillator]\nm = "1 kg"\nD = 0.1\n')
    key_toml = _write(tmp, "key.toml", "[oscillator]\nmass = 1.0\n")
    top_toml = _write(tmp, "top.toml", "[belt]\nv0 = 1.0\n")
    units_toml = _write(tmp, "units.toml", 'units = "imperial"\n[oscillator]\nD = 0.1\nV0 = 1\n')
    mixed_toml = _write(
        tmp,
        "mixed.toml",
        'units = "dimensionless"\n[oscillator]\nm = 1.0\n'
        'c = 1.0\nd = 0.1\nN = 1.0\nv0 = 1.0\n[law]\nname = "cubic"\n',
    )
    both_toml = _write(
        tmp,
        "both.toml",
        "[oscillator]\nm = 1.0\nc = 1e6\nomega0 = 1e3\nd = 1\n"
        'N = 1.0\nv0 = 1.0\n[law]\nname = "exponential"\n',
    )
    law_toml = _write(tmp, "law.toml", '[oscillator]\nD = 0.1\nV0 = 1.0\n[law]\nname = "coulomb"\n')
    existing = tmp / "existing"
    existing.mkdir()
    (existing / "basins.nc").write_text("x")
    a_file = _write(tmp, "a_file", "x")
    b = ["basins", "--preset", "belt"]
    cases = [
        (
            ["analyze", "--law", "coulomb", "--D", "0.1", "--V0", "1"],
            ["unknown friction law", "coulomb"],
        ),
        (["analyze", "--preset", "belt", "--law-param", "beta=2"], ["unknown parameter", "beta"]),
        (
            ["analyze", "--preset", "cubic", "--law", "exponential", "--law-param", "k1=2"],
            ["unknown parameter", "k1"],
        ),
        (["analyze", "--preset", "belt", "--law-param", "alpha"], ["NAME=VALUE"]),
        (["analyze", "--preset", "belt", "--law-param", "alpha=fast"], ["alpha", "number"]),
        (["analyze", "--preset", "paper", "--d", "-1"], ["d", ">= 0"]),
        (["analyze", "--preset", "belt", "--D", "-0.1"], ["D", ">= 0"]),
        (["analyze", "--preset", "paper", "--m", "nan"], ["--m", "finite"]),
        (["analyze", "--preset", "paper", "--m", "0"], ["m", "> 0"]),
        (["analyze", "--preset", "belt", "--V0", "inf"], ["--V0", "finite"]),
        (["analyze", "--preset", "paper", "--d", "400", "--D", "0.04"], ["either", "--D", "--d"]),
        (["analyze", "--m", "1", "--c", "1e6", "--d", "10", "--N", "100"], ["exactly one of v0"]),
        (["analyze", "--D", "0.1"], ["needs V0"]),
        (["analyze", "--D", "0.1", "--V0", "1"], ["no friction law"]),
        (["analyze", "--preset", "belt", "--amax", "-1"], ["--amax"]),
        (["analyze", "--preset", "belt", "--border", "E"], ["--border", "E"]),
        (["analyze", "--config", str(tmp / "missing.toml")], ["file not found"]),
        (["analyze", "--config", bad_toml], ["not valid TOML"]),
        (["analyze", "--config", str_toml], ["m", "must be a number"]),
        (["analyze", "--config", key_toml], ["unknown [oscillator] key", "mass"]),
        (["analyze", "--config", top_toml], ["unknown top-level key", "belt"]),
        (["analyze", "--config", units_toml], ["units", "imperial"]),
        (["analyze", "--config", mixed_toml], ["units", "dimensionless", "physical"]),
        (["analyze", "--config", both_toml], ["exactly one of c", "omega0"]),
        (["analyze", "--config", law_toml], ["unknown friction law", "coulomb"]),
        ([*b, "--range", "xi=1:0:5", "--out", str(tmp / "o1")], ["--range", "LO must be below HI"]),
        ([*b, "--range", "xi=0:1", "--out", str(tmp / "o2")], ["--range", "three fields"]),
        ([*b, "--range", "xi=0:1:many", "--out", str(tmp / "o3")], ["COUNT", "integer"]),
        ([*b, "--range", "xi=0:1:0", "--out", str(tmp / "o4")], ["COUNT"]),
        ([*b, "--range", "q=0:1:5", "--out", str(tmp / "o5")], ["unknown name", "q"]),
        ([*b, "--range", "x=0:1:5", "--out", str(tmp / "o6")], ["unknown name", "x"]),
        ([*b, "--range", "xi=nan:1:5", "--out", str(tmp / "o7")], ["finite"]),
        ([*b, "--range", "xi=0:1:5", "--range", "xi=0:2:5", "--out", str(tmp / "o8")], ["twice"]),
        ([*b, "--samples", "0", "--out", str(tmp / "o9")], ["--samples"]),
        ([*b, "--dt", "-0.1", "--out", str(tmp / "o10")], ["--dt"]),
        ([*b, "--chunk-size", "0", "--out", str(tmp / "o11")], ["--chunk-size"]),
        ([*b, "--out", str(existing)], ["exists", "--overwrite"]),
        ([*b, "--out", os.path.join(a_file, "sub")], ["not a folder"]),
        ([*b, "--dpi", "0", "--out", str(tmp / "o12")], ["--dpi"]),
        (
            ["sweep", "--preset", "belt", "--range", "D=-0.1:0.1:3", "--out", str(tmp / "o13")],
            ["damping ratio", ">= 0"],
        ),
        (
            [
                "sweep",
                "--preset",
                "belt",
                "--range",
                "D=0:0.1:3",
                "--range",
                "V0=1:2:3",
                "--out",
                str(tmp / "o14"),
            ],
            ["one parameter"],
        ),
        (
            [
                "bifurcation",
                "--preset",
                "belt",
                "--range",
                "alpha=2:1:3",
                "--out",
                str(tmp / "o15"),
            ],
            ["LO must be below HI"],
        ),
        (
            ["bifurcation", "--preset", "belt", "--range", "E=1:2:3", "--out", str(tmp / "o16")],
            ["unknown name", "E"],
        ),
        (
            [
                "bifurcation",
                "--preset",
                "belt",
                "--range",
                "alpha=1:2:1",
                "--out",
                str(tmp / "o17"),
            ],
            ["at least 2"],
        ),
        (["fit", empty_csv, "--out", str(tmp / "o18")], ["empty"]),
        (["fit", header_csv, "--out", str(tmp / "o19")], ["data rows"]),
        (["fit", cols_csv, "--out", str(tmp / "o20")], ["column"]),
        (["fit", nan_csv, "--out", str(tmp / "o21")], ["finite"]),
        (["fit", str(tmp / "nope.csv"), "--out", str(tmp / "o22")], ["no such file"]),
        (
            ["fit", good_csv, "--law", "coulomb", "--out", str(tmp / "o23")],
            ["unknown friction law"],
        ),
        (["fit", good_csv, "--compare", "rational,colomb", "--out", str(tmp / "o24")], ["colomb"]),
        (["fit", good_csv, "--fix", "beta", "--out", str(tmp / "o25")], ["--fix", "beta"]),
        (["fit", good_csv, "--bound", "alpha=3:1", "--out", str(tmp / "o26")], ["--bound"]),
        (["fit", good_csv, "--figure", str(tmp / "fig.jpeg")], ["--figure", "extension"]),
        (["fit", good_csv, "--starts", "0", "--out", str(tmp / "o27")], ["--starts"]),
        (["demo", "--preset", "paper", "--m", "-1", "--out", str(tmp / "o28")], ["m", "> 0"]),
        (["config", "show", "--preset", "belt", "--law", "nonsense"], ["unknown friction law"]),
    ]
    return cases


def test_malformed_invocations_exit_2_with_a_message_and_write_nothing(tmp_path, capsys):
    cases = _bad_cases(tmp_path)
    assert len(cases) >= 30
    before = sorted(p.name for p in tmp_path.rglob("*"))
    for argv, words in cases:
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse's own errors
            rc = e.code
        cap = capsys.readouterr()
        assert rc == 2, (argv, cap.err)
        cmd = argv[0]
        assert f"jaxfric {cmd}" in cap.err and "error:" in cap.err, (argv, cap.err)
        for wd in words:
            assert wd.lower() in cap.err.lower(), (argv, wd, cap.err)
        assert "Traceback" not in cap.err and cap.out == "", (argv, cap.out)
        assert sorted(p.name for p in tmp_path.rglob("*")) == before, argv


def test_errors_in_a_subprocess_have_no_traceback(tmp_path):
    env = dict(os.environ, JAXFRIC_NO_CACHE="1")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "jaxfric.cli",
            "basins",
            "--law",
            "coulomb",
            "--D",
            "0.1",
            "--V0",
            "1",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 2
    assert r.stderr.startswith("jaxfric basins: error: unknown friction law 'coulomb'")
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()


def test_a_closed_pipe_ends_quietly():
    env = dict(os.environ, JAXFRIC_NO_CACHE="1")
    code = (
        "import subprocess, sys; p = subprocess.Popen([sys.executable, '-m', 'jaxfric.cli', "
        "'config', 'presets'], stdout=subprocess.PIPE, stderr=subprocess.PIPE); "
        "p.stdout.read(10); p.stdout.close(); err = p.stderr.read().decode(); "
        "rc = p.wait(); print(rc); print(err)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    rc, _, err = r.stdout.partition("\n")
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert int(rc) in (0, 141)


def test_compilation_cache_on_by_default_off_with_flag_or_env(monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(jf, "enable_compilation_cache", lambda *a, **k: calls.append(1))
    monkeypatch.delenv("JAXFRIC_NO_CACHE", raising=False)
    assert main(["config", "show", "--preset", "belt"]) == 0
    assert calls == [1]
    assert main(["config", "show", "--preset", "belt", "--no-cache"]) == 0
    monkeypatch.setenv("JAXFRIC_NO_CACHE", "1")
    assert main(["config", "show", "--preset", "belt"]) == 0
    assert calls == [1]
    capsys.readouterr()


class _FakeTTY:
    def __init__(self):
        import io

        self.buf = io.StringIO()

    def isatty(self):
        return True

    def write(self, s):
        return self.buf.write(s)

    def flush(self):
        pass


def test_progress_bars_only_on_a_terminal_and_not_with_quiet(monkeypatch):
    import argparse

    from jaxfric.cli import _options

    for quiet, tty, shown in ((False, True, True), (True, True, False), (False, False, False)):
        fake = _FakeTTY()
        if not tty:
            fake.isatty = lambda: False
        monkeypatch.setattr(sys, "stderr", fake)
        with _options.bar(argparse.Namespace(quiet=quiet), 3, "labelling chunks", "chunk") as b:
            b.update(3)
        with _options.phase(argparse.Namespace(quiet=quiet), "attractor search"):
            pass
        text = fake.buf.getvalue()
        assert ("labelling chunks" in text and "attractor search" in text) == shown, text
