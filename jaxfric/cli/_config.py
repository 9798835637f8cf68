"""`jaxfric config show [spec flags]`: print the resolved oscillator specification as TOML
(a file `--config` reads back), and `jaxfric config presets`: the shipped presets."""

from __future__ import annotations

import argparse
import json

from . import _options as o


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "config",
        help="print the resolved oscillator specification (TOML) or the presets",
        description="Print the oscillator specification that the other commands would use "
        "with the same flags, as TOML (usable with --config), or list the presets.",
    )
    sub = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    s = sub.add_parser("show", help="the resolved specification as TOML")
    o.add_spec(s)
    s.add_argument("--json", action="store_true", help="JSON instead of TOML")
    _quiet_flags(s)
    s.set_defaults(func=run_show)
    q = sub.add_parser("presets", help="list the presets and their TOML")
    _quiet_flags(q)
    q.set_defaults(func=run_presets)


def _quiet_flags(p):
    p.add_argument("-v", "--verbose", action="store_true", help="debug messages")
    p.add_argument("-q", "--quiet", action="store_true", help="no messages")
    p.add_argument("--no-cache", action="store_true", help=argparse.SUPPRESS)


def run_show(args) -> int:
    osc, spec = o.oscillator(args)
    if args.json:
        print(json.dumps(o.spec_record(spec), indent=1, allow_nan=False))
    else:
        print(o.to_toml(spec, osc), end="")
    return 0


def run_presets(args) -> int:
    for name in o.PRESETS:
        layer = o.preset_layer(name)
        spec = {"oscillator": {}, "law": {}, "sources": [f"preset {name}"]}
        o._merge(spec, layer)
        o._validate(spec)
        print(f"## --preset {name}")
        print(o.to_toml(spec, o.build_oscillator(spec)))
    return 0
