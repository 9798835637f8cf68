"""`jaxfric fit data.csv --law exponential`: fit a friction law to a measured curve.

A thin layer over the public API (`load_friction_csv`, `fit_friction`, `compare_laws`,
`stability_consequences`, `jaxfric.plot.fit_figure`); no numerics here.
"""

from __future__ import annotations

import os
import sys
import warnings


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "fit",
        help="fit a friction law mu(v) to a CSV file, with intervals and a figure",
        description=(
            "Fit a friction law to measured (speed, mu) points read from a CSV file with a "
            "header. Prints the parameters with 95 % intervals, R^2, AIC and BIC; with the "
            "oscillator flags (--m --c --d --N --v0, SI units) also the friction slope, Hopf "
            "border and Hopf type with their uncertainty. Writes a figure unless --no-figure. "
            "Nothing is written when the fit fails."
        ),
    )
    p.add_argument("csv", help="CSV file with a header row (e.g. 'v [mm/s],mu')")
    p.add_argument(
        "--law",
        default="exponential",
        help="exponential (default), rational, cubic, popp-stelter, stribeck",
    )
    p.add_argument(
        "--compare",
        default=None,
        help="comma-separated further laws to fit and rank by AIC (e.g. rational,cubic)",
    )
    p.add_argument("--w-column", default=None, help="name of the speed column")
    p.add_argument("--mu-column", default=None, help="name of the friction column")
    p.add_argument(
        "--units", default=None, help="speed unit if the header states none: m/s or mm/s"
    )
    p.add_argument(
        "--start",
        default=None,
        help="starting values, e.g. 'mu_inf=0.2,dmu=0.1,alpha=2' (others from the data)",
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
    p.add_argument(
        "--figure",
        default=None,
        help="figure path (default: <csv name>_fit.png in the current folder)",
    )
    p.add_argument("--no-figure", action="store_true", help="do not write a figure")
    for name, what in (
        ("m", "mass [kg]"),
        ("c", "stiffness [N/m]"),
        ("d", "damping [N s/m]"),
        ("N", "normal force [N]"),
        ("v0", "belt speed [m/s]"),
    ):
        p.add_argument(f"--{name}", type=float, default=None, help=f"oscillator {what}")
    p.add_argument(
        "--samples", type=int, default=4000, help="parameter draws of the sampling check"
    )
    p.set_defaults(func=run)


def _parse_assignments(text: str, what: str) -> dict[str, float]:
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise ValueError(f"{what}: expected name=value, got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise ValueError(f"{what}: value of {k.strip()!r} is not a number: {v!r}") from None
    return out


def _parse_bounds(items: list[str]) -> dict:
    out = {}
    for item in items:
        if "=" not in item or ":" not in item.split("=", 1)[1]:
            raise ValueError(f"--bound: expected NAME=LO:HI, got {item!r}")
        k, rng = item.split("=", 1)
        lo, hi = rng.split(":", 1)
        try:
            out[k.strip()] = (float(lo) if lo.strip() else None, float(hi) if hi.strip() else None)
        except ValueError:
            raise ValueError(f"--bound: bounds must be numbers, got {item!r}") from None
    return out


def run(args) -> int:
    import numpy as np

    import jaxfric as jf

    w, mu = jf.load_friction_csv(
        args.csv, w_column=args.w_column, mu_column=args.mu_column, units=args.units
    )
    law = args.law
    if args.start:
        start = _parse_assignments(args.start, "--start")
        guess = jf.initial_guess(args.law, w, mu)
        unknown = set(start) - set(guess.parameter_names)
        if unknown:
            raise ValueError(
                f"--start: unknown parameter(s) {sorted(unknown)} for {type(guess).__name__}; "
                f"its parameters are {list(guess.parameter_names)}"
            )
        law = guess.replace(**start)
    fixed = tuple(s.strip() for s in args.fix.split(",") if s.strip()) if args.fix else ()
    kw = dict(
        fixed=fixed,
        bounds=_parse_bounds(args.bound) or None,
        starts=args.starts,
        max_steps=args.max_steps,
    )
    osc_flags = [args.m, args.c, args.d, args.N, args.v0]
    if any(x is not None for x in osc_flags) and not all(x is not None for x in osc_flags):
        raise ValueError("the oscillator needs all of --m --c --d --N --v0 (SI units)")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", jf.IdentifiabilityWarning)
        fit = jf.fit_friction(law, w, mu, **kw)
        comparison = None
        if args.compare:
            names = [args.law] + [s.strip() for s in args.compare.split(",") if s.strip()]
            laws = [law] + names[1:]
            comparison = jf.compare_laws(laws, w, mu, starts=args.starts, max_steps=args.max_steps)
    values_ok = np.all(np.isfinite(np.asarray(fit.values)))
    if not bool(fit.success) or not values_ok:
        print(
            f"jaxfric fit: the fit failed ({fit.result_name} after {int(fit.steps)} steps); "
            "nothing written. Try --start with better starting values or more --starts.",
            file=sys.stderr,
        )
        return 1
    print(f"data: {args.csv}: {len(w)} points, speeds {w.min():.6g} .. {w.max():.6g} m/s")
    print(fit.summary())
    for wm in caught:
        if issubclass(wm.category, jf.IdentifiabilityWarning):
            print(f"warning: {wm.message}", file=sys.stderr)
    if comparison is not None:
        print()
        print("Model comparison (ranked by AIC):")
        print(comparison.table())
    if all(x is not None for x in osc_flags):
        print()
        try:
            cons = jf.stability_consequences(
                fit, m=args.m, c=args.c, d=args.d, N=args.N, v0=args.v0, n_samples=args.samples
            )
            print(cons.summary())
        except ValueError as e:
            print(f"consequences not computed: {e}", file=sys.stderr)
    if not args.no_figure:
        from jaxfric import plot as jplot

        path = args.figure
        if path is None:
            stem = os.path.splitext(os.path.basename(args.csv))[0]
            path = f"{stem}_fit.png"
        others = (
            tuple(f for f in comparison.fits if type(f.law) is not type(fit.law))[:4]
            if comparison
            else ()
        )
        fig = jplot.fit_figure(fit, w, mu, others=others)
        jplot.save_figure(fig, path)
        print(f"figure: {path}")
    return 0
