"""`jaxfric analyze`: steady state, linear stability and the averaging summary of one
oscillator, in text or JSON. Calls only public jaxfric functions.

Parameters come from flags and/or a TOML file (flags win):

    units = "physical"            # or "dimensionless"
    [oscillator]                  # physical: m, c (or omega0), d (or D), N, v0
    m = 1.0                       # dimensionless: D, V0
    omega0 = 5000.0
    D = 0.04
    N = 9000.0
    v0 = 1.0
    [law]                         # any built-in law (jaxfric.law_from_name) and its parameters
    name = "exponential"          # in m/s for physical units, dimensionless otherwise
    mu_inf = 0.25
    dmu = 0.15
    alpha = 2.0
"""

from __future__ import annotations

import json
import math
import os


_PHYSICAL_KEYS = ("m", "c", "omega0", "d", "D", "N", "v0")
_DIMLESS_KEYS = ("D", "V0")
_PAPER = {"m": 1.0, "omega0": 5000.0, "N": 9000.0, "v0": 1.0, "D": 0.04}
_PAPER_LAW = {"name": "exponential", "mu_inf": 0.25, "dmu": 0.15, "alpha": 2.0}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="steady state, linear stability and averaging (cycles, Hopf border and type)",
        description=(
            "Analyse steady sliding of the mass-on-a-belt oscillator: steady state, linear "
            "stability, first-order averaging (limit cycles with stability and validity, Hopf "
            "border and type). Parameters from flags and/or --config FILE.toml (flags win); "
            "physical units (m, c or omega0, d or D, N, v0; law in m/s) or dimensionless "
            "(D, V0; dimensionless law)."
        ),
    )
    p.add_argument("--config", help="TOML file with [oscillator] and [law] tables (and units)")
    p.add_argument(
        "--paper", action="store_true", help="start from the paper's example (section 3.3)"
    )
    p.add_argument("--units", choices=("physical", "dimensionless"), default=None)
    g = p.add_argument_group("physical parameters (SI)")
    g.add_argument("--m", type=float, help="mass in kg")
    g.add_argument("--c", type=float, help="stiffness in N/m")
    g.add_argument("--omega0", type=float, help="natural frequency in rad/s (instead of --c)")
    g.add_argument("--d", type=float, help="viscous damping in N s/m")
    g.add_argument("--N", type=float, help="normal force in N")
    g.add_argument("--v0", type=float, help="belt speed in m/s")
    g2 = p.add_argument_group("dimensionless parameters")
    g2.add_argument("--D", type=float, help="damping ratio (also allowed with physical units)")
    g2.add_argument("--V0", type=float, help="dimensionless belt speed")
    p.add_argument(
        "--law", help="friction law: exponential, rational, cubic, popp-stelter, stribeck"
    )
    p.add_argument(
        "--law-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a friction-law parameter (repeat), e.g. --law-param alpha=2",
    )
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
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run)


def _parse_number(name, text):
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"{name}: expected a number, got {text!r}") from None


def _read_toml(path):
    import tomllib

    if not os.path.exists(path):
        raise ValueError(f"--config: file not found: {path}")
    try:
        with open(path, "rb") as f:
            cfg = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--config {path}: not valid TOML ({e})") from None
    unknown = set(cfg) - {"units", "oscillator", "law"}
    if unknown:
        raise ValueError(
            f"--config {path}: unknown top-level key(s) {sorted(unknown)}; "
            "allowed are 'units', [oscillator], [law]"
        )
    osc = dict(cfg.get("oscillator", {}))
    law = dict(cfg.get("law", {}))
    bad = set(osc) - set(_PHYSICAL_KEYS) - set(_DIMLESS_KEYS)
    if bad:
        raise ValueError(
            f"--config {path}: unknown [oscillator] key(s) {sorted(bad)}; allowed are "
            f"{sorted(set(_PHYSICAL_KEYS) | set(_DIMLESS_KEYS))}"
        )
    for k, v in list(osc.items()) + [(k, v) for k, v in law.items() if k != "name"]:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"--config {path}: {k} must be a number, got {v!r}")
    units = cfg.get("units")
    if units is not None and units not in ("physical", "dimensionless"):
        raise ValueError(
            f"--config {path}: units must be 'physical' or 'dimensionless', got {units!r}"
        )
    return units, osc, law


def build_oscillator(args):
    """The `BeltOscillator` described by the parsed arguments (and config file)."""
    import jaxfric as jf

    units, osc_p, law_p = None, {}, {}
    if args.paper:
        units, osc_p, law_p = "physical", dict(_PAPER), dict(_PAPER_LAW)
    if args.config:
        u, o, lw = _read_toml(args.config)
        units = u or units
        osc_p.update(o)
        if lw:
            if "name" in lw and lw.get("name") != law_p.get("name"):
                law_p = {}
            law_p.update(lw)
    # a flag overrides the preset/config value of its alternative (d vs D, c vs omega0);
    # giving both alternatives as flags stays an error (below)
    alternatives = {"d": "D", "D": "d", "c": "omega0", "omega0": "c"}
    for k in ("m", "c", "omega0", "d", "N", "v0", "D", "V0"):
        v = getattr(args, k)
        if v is not None:
            osc_p[k] = v
            alt = alternatives.get(k)
            if alt is not None and getattr(args, alt) is None:
                osc_p.pop(alt, None)
    if args.law is not None:
        if args.law != law_p.get("name"):
            law_p = {}
        law_p["name"] = args.law
    for item in args.law_param:
        if "=" not in item:
            raise ValueError(f"--law-param: expected NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        law_p[k.strip()] = _parse_number(f"--law-param {k.strip()}", v)
    if args.units is not None:
        units = args.units
    if units is None:
        phys = [k for k in ("m", "c", "omega0", "d", "N", "v0") if k in osc_p]
        units = "physical" if phys else "dimensionless"
    if "name" not in law_p:
        raise ValueError(
            "law: no friction law given; use --law NAME with --law-param NAME=VALUE, a [law] "
            "table in --config, or --paper"
        )
    for k in ("D", "m", "c", "omega0", "N", "v0", "V0"):
        if k in osc_p and not math.isfinite(osc_p[k]):
            raise ValueError(f"{k} must be finite, got {osc_p[k]}")
    if "D" in osc_p and osc_p["D"] < 0:
        raise ValueError(f"D (damping ratio) must be >= 0, got {osc_p['D']:g}")
    name = law_p.pop("name")
    law = jf.law_from_name(name, **law_p)

    if units == "dimensionless":
        extra = sorted(set(osc_p) - set(_DIMLESS_KEYS))
        if extra:
            raise ValueError(
                f"dimensionless units take only D and V0, but got {extra}; use --units physical"
            )
        missing = [k for k in _DIMLESS_KEYS if k not in osc_p]
        if missing:
            raise ValueError(f"dimensionless units need {missing} (e.g. --D 0.04 --V0 0.5556)")
        return jf.BeltOscillator(D=osc_p["D"], V0=osc_p["V0"], law=law), units
    if "V0" in osc_p:
        raise ValueError("physical units take v0 (m/s), not V0; use --units dimensionless")
    for k in ("m", "N", "v0"):
        if k not in osc_p:
            raise ValueError(f"physical units need {k} (mass m, normal force N, belt speed v0)")
    m = osc_p["m"]
    if ("c" in osc_p) == ("omega0" in osc_p):
        raise ValueError("physical units need exactly one of c (N/m) and omega0 (rad/s)")
    if "c" in osc_p:
        c = osc_p["c"]
    else:
        if osc_p["omega0"] <= 0:
            raise ValueError(f"omega0 must be > 0, got {osc_p['omega0']:g}")
        c = m * osc_p["omega0"] ** 2
    if ("d" in osc_p) == ("D" in osc_p):
        raise ValueError("physical units need exactly one of d (N s/m) and D (damping ratio)")
    if "d" in osc_p:
        d = osc_p["d"]
    else:
        if m <= 0 or c <= 0:
            raise ValueError("m and c must be > 0")
        d = 2 * osc_p["D"] * math.sqrt(c * m)
    osc = jf.BeltOscillator.from_physical(m=m, c=c, d=d, N=osc_p["N"], v0=osc_p["v0"], law=law)
    return osc, units


def _f(x):
    return float(x)


def analyze(osc, *, border="D", method="sliding", amax=2.0) -> dict:
    """The analysis as a JSON-friendly dict."""
    import numpy as np

    import jaxfric as jf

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
        "averaging": av.summary(),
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
            **sc.summary(),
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
    osc, _ = build_oscillator(args)
    res = analyze(osc, border=args.border, method=args.method, amax=args.amax)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(_text(res))
    return 0
