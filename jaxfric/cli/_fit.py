"""`jaxfric fit data.csv --law exponential [spec flags] --out DIR`: fit a friction law to a
measured curve; writes `DIR/fit.nc` (values, standard errors, intervals, correlations, the
data and residuals), `fit.json` and a figure.

A thin layer over the public API (`load_friction_csv`, `fit_friction`, `compare_laws`,
`stability_consequences`, `jaxfric.to_dataset`, `jaxfric.plot.fit_figure`); no numerics here.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

import jaxfric as jf

from . import _options as o


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fit",
        help="fit a friction law mu(v) to a CSV file, with intervals and a figure",
        description=(
            "Fit a friction law to measured (speed, mu) points read from a CSV file with a "
            "header. Prints the parameters with 95 % intervals, R^2, AIC and BIC; with a "
            "physical oscillator (--preset paper, --config, or --m --c --d --N --v0) also the "
            "friction slope, Hopf border and Hopf type with their uncertainty. --law is the "
            "law to fit, --law-param NAME=VALUE its starting values. Writes fit.nc, fit.json "
            "and a figure to --out (unless --no-figure). Nothing is written when the fit fails."
        ),
    )
    p.add_argument("csv", help="CSV file with a header row (e.g. 'v [mm/s],mu')")
    o.add_spec(
        p,
        law_help="law to fit: exponential (default), rational, cubic, popp-stelter, stribeck",
    )
    p.add_argument(
        "--compare",
        default=None,
        help="comma-separated further laws to fit and rank by AIC (e.g. rational,cubic)",
    )
    p.add_argument("--w-column", default=None, help="name of the speed column")
    p.add_argument("--mu-column", default=None, help="name of the friction column")
    p.add_argument(
        "--speed-unit",
        default=None,
        choices=("m/s", "mm/s"),
        help="speed unit if the header states none",
    )
    p.add_argument("--fix", default=None, help="comma-separated parameters to hold fixed")
    p.add_argument(
        "--bound",
        action="append",
        default=[],
        metavar="NAME=LO:HI",
        help="bounds of a parameter, either side may be empty (repeatable)",
    )
    p.add_argument("--starts", type=int, default=8, help="number of starts (default 8)")
    p.add_argument("--max-steps", type=int, default=256, help="Levenberg-Marquardt steps per start")
    p.add_argument("--draws", type=int, default=4000, help="parameter draws of the sampling check")
    p.add_argument("--no-figure", action="store_true", help="do not write a figure")
    o.add_common(p)
    p.set_defaults(out=None)
    # deprecated aliases
    p.add_argument("--start", default=None, help=argparse.SUPPRESS)
    p.add_argument("--units", default=None, dest="old_units", help=argparse.SUPPRESS)
    p.add_argument("--figure", default=None, help=argparse.SUPPRESS)
    p.add_argument("--samples", type=int, default=None, dest="old_samples", help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def _assignments(items, what: str) -> dict[str, float]:
    out = {}
    for item in items:
        if "=" not in item:
            raise o.CliError(f"{what}: expected NAME=VALUE, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        try:
            out[k] = float(v)
        except ValueError:
            raise o.CliError(f"{what}: value of {k!r} is not a number: {v!r}") from None
        if not np.isfinite(out[k]):
            raise o.CliError(f"{what}: value of {k!r} must be finite, got {v!r}")
    return out


def _bounds(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item or ":" not in item.split("=", 1)[1]:
            raise o.CliError(f"--bound: expected NAME=LO:HI, got {item!r}")
        k, rng = item.split("=", 1)
        lo, hi = rng.split(":", 1)
        try:
            b = (float(lo) if lo.strip() else None, float(hi) if hi.strip() else None)
        except ValueError:
            raise o.CliError(f"--bound: bounds must be numbers, got {item!r}") from None
        if b[0] is not None and b[1] is not None and not b[0] < b[1]:
            raise o.CliError(f"--bound {item}: LO must be below HI")
        out[k.strip()] = b
    return out


def _aliases(args) -> None:
    if args.old_units is not None:
        o.log.warning("fit --units is deprecated; use --speed-unit")
        if args.old_units not in ("m/s", "mm/s"):
            raise o.CliError(f"--units: speed unit must be m/s or mm/s, got {args.old_units!r}")
        args.speed_unit = args.speed_unit or args.old_units
    if args.old_samples is not None:
        o.log.warning("fit --samples is deprecated; use --draws")
        args.draws = args.old_samples
    if args.start:
        o.log.warning("--start is deprecated; use --law-param NAME=VALUE")
        args.law_param = [s.strip() for s in args.start.split(",") if s.strip()] + args.law_param
    if args.figure is not None:
        o.log.warning("--figure is deprecated; use --out DIR --format png|pdf|svg")
        ext = os.path.splitext(args.figure)[1].lower().lstrip(".")
        if ext not in o.FORMATS:
            raise o.CliError(f"--figure {args.figure}: the extension must be one of {o.FORMATS}")
    if args.out is None and args.figure is None:
        args.out = "jaxfric-output"


def run(args) -> int:
    _aliases(args)
    o.check_dpi(args)
    for k, v in (
        ("--starts", args.starts),
        ("--max-steps", args.max_steps),
        ("--draws", args.draws),
    ):
        if v < 1:
            raise o.CliError(f"{k} must be a positive integer, got {v}")
    law_name = args.law or "exponential"
    cls = o._law_class(law_name)
    names = list(cls.parameter_names)
    compare = []
    if args.compare:
        compare = [s.strip() for s in args.compare.split(",") if s.strip()]
        for c in compare:
            o._law_class(c)
    start = _assignments(args.law_param, "--law-param")
    fixed = tuple(s.strip() for s in args.fix.split(",") if s.strip()) if args.fix else ()
    bounds = _bounds(args.bound)
    for what, keys in (("--law-param", start), ("--fix", fixed), ("--bound", bounds)):
        bad = sorted(set(keys) - set(names))
        if bad:
            raise o.CliError(
                f"{what}: unknown parameter(s) {bad} of the {law_name} law; its parameters are "
                f"{names}"
            )
    spec = None
    osc_given = (
        any(getattr(args, k, None) is not None for k in o.UNITS)
        or args.preset
        or args.config
        or args.old_preset
        or args.old_example
    )
    if osc_given:
        spec = o.resolve(args, default_preset=None, use_law_flags=False, law_fallback=law_name)
        if spec["units"] != "physical":
            raise o.CliError(
                "the stability consequences of a fit need a physical oscillator (m, c or omega0, "
                "d or D, N, v0 or V0; e.g. --preset paper)"
            )
    w, mu = jf.load_friction_csv(
        args.csv, w_column=args.w_column, mu_column=args.mu_column, units=args.speed_unit
    )
    out = o.Outputs(args)
    fig_name = o.figure_name(args, "fit")
    out.plan("fit.nc", "fit.json", *(() if args.no_figure or args.figure else (fig_name,)))
    out.check()
    if args.figure is not None and not args.no_figure and os.path.exists(args.figure):
        if not args.overwrite:
            raise o.CliError(f"output {args.figure} exists; use --overwrite")

    law = law_name
    if start:
        law = jf.initial_guess(law_name, w, mu).replace(**start)
    # a failed fit is reported below (and makes the command fail), not as a warning
    kw = dict(
        fixed=fixed,
        bounds=bounds or None,
        starts=args.starts,
        max_steps=args.max_steps,
        throw=False,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", jf.IdentifiabilityWarning)
        with o.phase(args, f"fit {law_name} ({args.starts} starts)"):
            fit = jf.fit_friction(law, w, mu, **kw)
        comparison = None
        if compare:
            with o.phase(args, f"compare {len(compare) + 1} laws"):
                comparison = jf.compare_laws(
                    [law] + compare,
                    w,
                    mu,
                    starts=args.starts,
                    max_steps=args.max_steps,
                    throw=False,
                )
    if not bool(fit.success) or not np.all(np.isfinite(np.asarray(fit.values))):
        print(
            f"jaxfric fit: the fit failed ({fit.result_name} after {int(fit.steps)} steps); "
            "nothing written. Try --law-param with better starting values or more --starts.",
            file=sys.stderr,
        )
        return 1
    text = [
        f"data: {args.csv}: {len(w)} points, speeds {w.min():.6g} .. {w.max():.6g} m/s",
        fit.summary(),
    ]
    for wm in caught:
        if issubclass(wm.category, jf.IdentifiabilityWarning):
            o.log.warning("warning: %s", wm.message)
    if comparison is not None:
        text += ["", "Model comparison (ranked by AIC):", comparison.table()]
    cons = None
    if spec is not None:
        pv = o.physical_values(spec)
        try:
            with o.phase(args, "stability consequences"):
                cons = jf.stability_consequences(fit, **pv, n_samples=args.draws)
            text += ["", cons.summary()]
        except ValueError as e:
            o.log.warning("consequences not computed: %s", e)
    prov = {"command": args.command_line, "spec": o.spec_record(spec) if spec else None}
    ds = jf.to_dataset(fit, w=w, mu=mu, **prov)
    data = {
        "csv": args.csv,
        "law": type(fit.law).__name__,
        "parameters": {
            n: {"value": v, "stderr": s, "ci95": list(ci)}
            for n, v, s, ci in zip(
                fit.names, np.asarray(fit.values), np.asarray(fit.stderr), np.asarray(fit.ci95)
            )
        },
        "fixed": list(fit.fixed),
        "r_squared": fit.r_squared,
        "aic": fit.aic,
        "bic": fit.bic,
        "sigma": fit.sigma,
        "n_points": int(np.asarray(fit.n_points)),
        "comparison": None if comparison is None else comparison.table(),
        "consequences": None if cons is None else cons.summary(),
        "specification": prov["spec"],
        "command": args.command_line,
        "jaxfric_version": jf.__version__,
    }
    paths = []
    if out.folder is not None:
        paths += [out.netcdf(ds, "fit.nc"), out.json(data, "fit.json")]
    if not args.no_figure:
        others = (
            tuple(f for f in comparison.fits if type(f.law) is not type(fit.law))[:4]
            if comparison
            else ()
        )
        jplot = o.plotting()
        fig, _ = jplot.fit_figure(fit, w, mu, others=others)
        if args.figure is not None:
            paths.append(jplot.save_figure(fig, args.figure, dpi=args.dpi))
        else:
            paths.append(out.figure(fig, fig_name))
    if args.json:
        print(o._io.dumps_json(data, indent=2))
    else:
        print("\n".join(text))
        for p in paths:
            print(f"wrote {p}")
    return 0
