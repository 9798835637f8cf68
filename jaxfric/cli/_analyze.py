"""`jaxfric analyze [spec flags]`: steady state, linear stability and the averaging summary
of one oscillator, in text or JSON (with `--out DIR` also written to `DIR/analysis.json`).
Calls only public jaxfric functions.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import jaxfric as jf

from . import _options as o


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="steady state, linear stability and averaging (cycles, Hopf border and type)",
        description=(
            "Analyse steady sliding of the mass-on-a-belt oscillator: steady state, linear "
            "stability, first-order averaging (limit cycles with stability and validity, Hopf "
            "border and type). The oscillator: --preset, --config FILE.toml and/or flags "
            "(physical --m --c --d --N --v0 with the law in m/s, or dimensionless --D --V0); "
            "without any, the paper preset."
        ),
    )
    o.add_spec(p)
    p.add_argument(
        "--border", default="D", help="parameter of the Hopf border (D, V0 or a law field)"
    )
    p.add_argument(
        "--method",
        choices=("quadrature", "sliding", "closed"),
        default="sliding",
        help=(
            "evaluation of the amplitude equation: 'sliding' (default; quadrature with the "
            "slip law continued beyond the stick line, as the paper), 'quadrature' (sign(w) "
            "switch beyond it), 'closed' (closed form, exponential/rational/cubic laws)"
        ),
    )
    p.add_argument(
        "--amax", type=float, default=2.0, help="largest amplitude searched, in units of V0 (2)"
    )
    o.add_common(p, files=False, figures=False)
    p.add_argument(
        "--units", choices=("physical", "dimensionless"), dest="old_units", help=argparse.SUPPRESS
    )
    p.set_defaults(func=run)


def _f(x):
    return float(x)


def analyze(osc, *, border="D", method="sliding", amax=2.0) -> dict:
    """The analysis as a JSON-friendly dict."""
    if not (amax > 0 and math.isfinite(amax)):
        raise ValueError(f"--amax must be a positive number (in units of V0), got {amax:g}")
    V0 = _f(osc.V0)
    st = osc.linear_stability()
    av = jf.averaging(osc, amplitude_range=(1e-6 * V0, amax * V0), method=method)
    K = jf.cubic_coefficients(osc)
    out = {
        "dimensionless": {
            "D": _f(osc.D),
            "V0": V0,
            "law": type(osc.law).__name__,
            "law_parameters": {k: _f(v) for k, v in osc.law.parameters().items()},
        },
        "steady_state": {
            "xi_S": _f(osc.steady_state()),
            "friction_slope": _f(osc.friction_slope()),
        },
        "linear_stability": {
            "extended_damping": _f(st.extended_damping),
            "eigenvalues": [[float(z.real), float(z.imag)] for z in np.asarray(st.eigenvalues)],
            "stable": bool(st.stable),
            "kind": st.kind,
        },
        "cubic_coefficients": {"K1": _f(K.K1), "K2": _f(K.K2), "K3": _f(K.K3)},
        "averaging": av.to_dict(),
    }
    value = jf.hopf_border(osc, border)
    hb = {"parameter": border, "value": _f(value), "current": _f(osc.parameter(border))}
    sc = osc.scales
    if sc is not None and np.isfinite(_f(value)):
        if border == "D":
            hb["physical"] = {"d": _f(2 * value * sc.m * sc.omega0), "unit": "N s/m"}
        elif border == "V0":
            hb["physical"] = {"v0": _f(value * sc.velocity), "unit": "m/s"}
    out["hopf_border"] = hb
    if sc is not None:
        out["physical"] = {
            **sc.to_dict(),
            "steady_state_x": _f(osc.steady_state() * sc.L),
            "extended_damping_d_plus_N_slope": _f(st.extended_damping * sc.m * sc.omega0),
        }
        for c in out["averaging"]["cycles"]:
            c["displacement_amplitude_m"] = c["amplitude"] * _f(sc.L)
            c["velocity_amplitude_m_per_s"] = c["amplitude"] * _f(sc.velocity)
    return out


def _text(res) -> str:
    d = res["dimensionless"]
    lines = []
    if "physical" in res:
        p = res["physical"]
        lines += [
            "Physical parameters",
            f"  m = {p['m']:g} kg, c = {p['c']:g} N/m, d = {p['d']:g} N s/m, N = {p['N']:g} N, "
            f"v0 = {p['v0']:g} m/s",
            f"  omega0 = {p['omega0']:g} rad/s, L = {p['L']:.6g} m, velocity scale "
            f"{p['velocity_scale']:.6g} m/s",
        ]
    lp = ", ".join(f"{k}={v:.6g}" for k, v in d["law_parameters"].items())
    s, ls = res["steady_state"], res["linear_stability"]
    lines += [
        "Dimensionless oscillator",
        f"  D = {d['D']:.6g}, V0 = {d['V0']:.6g}, law = {d['law']}({lp})",
        "Steady sliding",
        f"  xi_S = mu(V0) = {s['xi_S']:.6g}, friction slope mu'(V0) = {s['friction_slope']:.6g}",
        "Linear stability",
        f"  extended damping K1 = 2D + mu'(V0) = {ls['extended_damping']:.6g}: {ls['kind']}",
    ]
    K = res["cubic_coefficients"]
    av = res["averaging"]
    hb = res["hopf_border"]
    lines += [
        "Averaging (first order)",
        f"  K1 = {K['K1']:.6g}, K2 = {K['K2']:.6g}, K3 = {K['K3']:.6g}",
        f"  g'(0) = {av['slope_at_zero']:.6g}, cubic coefficient g3 = {av['cubic_coefficient']:.6g}"
        f" -> {av['hopf_type']} Hopf bifurcation",
        f"  Hopf border: {hb['parameter']} = {hb['value']:.6g} (now {hb['current']:.6g})"
        + (
            f"; physically {next(iter(hb['physical'].values())):.6g} {hb['physical']['unit']}"
            if "physical" in hb
            else ""
        ),
    ]
    if not av["cycles"]:
        lines.append(
            f"  no limit cycle for A in [{av['amplitude_range'][0]:.3g}, "
            f"{av['amplitude_range'][1]:.3g}]"
        )
    for c in av["cycles"]:
        extra = ""
        if "velocity_amplitude_m_per_s" in c:
            extra = f" ({c['displacement_amplitude_m']:.4g} m, {c['velocity_amplitude_m_per_s']:.4g} m/s)"
        lines.append(
            f"  cycle A = {c['amplitude']:.6g}{extra}: "
            f"{'stable' if c['stable'] else 'unstable'}, {c['validity']}"
            + ("" if c["valid"] else " (A >= V0: reaches the stick line, cond. 3)")
        )
    return "\n".join(lines)


def run(args) -> int:
    osc, spec = o.oscillator(args)
    if args.old_units is not None:
        o.log.warning("analyze --units is deprecated; the units follow from the parameters")
        if args.old_units != spec["units"]:
            raise o.CliError(
                f"--units {args.old_units}: the parameters given are {spec['units']} "
                f"({sorted(spec['oscillator'])})"
            )
    if not (math.isfinite(args.amax) and args.amax > 0):
        raise o.CliError(f"--amax must be a positive number (in units of V0), got {args.amax:g}")
    try:
        osc.parameter(args.border)
    except ValueError as e:
        raise o.CliError(f"--border: {e}") from None
    if args.method == "closed" and type(osc.law).__name__ not in (
        "ExponentialDecay",
        "RationalDecay",
        "Cubic",
    ):
        raise o.CliError("--method closed needs an exponential, rational or cubic law")
    out = o.Outputs(args)
    out.plan("analysis.json")
    out.check()
    with o.phase(args, "averaging"):
        res = analyze(osc, border=args.border, method=args.method, amax=args.amax)
    res["specification"] = o.spec_record(spec)
    res["command"] = args.command_line
    res["jaxfric_version"] = jf.__version__
    if args.json:
        print(jf._io.dumps_json(res, indent=2))
    else:
        print(_text(res))
    if out.folder is not None:
        p = out.json(res, "analysis.json")
        o.log.info("wrote %s", p)
    return 0
