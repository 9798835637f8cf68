"""Options shared by every command: the oscillator specification, presets, ranges, outputs,
progress bars and logging.

The oscillator specification is built in layers, each overriding exactly the quantities it
names: a preset (a TOML file shipped in `jaxfric/cli/presets/`), then `--config FILE.toml`,
then the flags. A quantity replaces its alternative (`c` <-> `omega0`, `d` <-> `D`,
`v0` <-> `V0`) from an earlier layer, so `--preset paper --m 2` keeps `c` and `d`, while
`--preset paper --D 0.03` replaces `d`. Physical specifications have the law in m/s.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.resources
import logging
import math
import os
import sys
import time
import tomllib

from tqdm import tqdm

import jaxfric as jf
from jaxfric import _io


log = logging.getLogger("jaxfric")


def pyplot():
    """`matplotlib.pyplot` on the Agg backend (the commands only write figures to files).
    Imported where a command first draws: the import is a good part of a command's start."""
    import matplotlib

    matplotlib.use("Agg")  # fine after pyplot's import as long as no figure exists yet
    import matplotlib.pyplot as plt

    return plt


def plotting():
    """`jaxfric.plot`, with pyplot on the Agg backend (see `pyplot`)."""
    pyplot()
    import jaxfric.plot

    return jaxfric.plot


UNITS = {
    "m": "kg",
    "c": "N/m",
    "omega0": "rad/s",
    "d": "N s/m",
    "N": "N",
    "v0": "m/s",
    "D": "1",
    "V0": "1",
}
PHYSICAL = ("m", "c", "omega0", "d", "N", "v0")
ALTERNATIVES = {"c": "omega0", "omega0": "c", "d": "D", "D": "d", "v0": "V0", "V0": "v0"}
PRESETS = ("paper", "belt", "cubic")
FORMATS = ("png", "pdf", "svg")
_LAW_ALIASES = {
    "exponential": "exponentialdecay",
    "rational": "rationaldecay",
    "popp-stelter": "poppstelter",
    "popp_stelter": "poppstelter",
}


class CliError(Exception):
    """A user mistake: reported as `jaxfric <command>: error: <message>`, exit status 2."""


# ----------------------------------------------------------------------------- arguments
def add_common(p, *, seed: bool = False, files: bool = True, figures: bool = True) -> None:
    """The flags every command has (same names, same meaning)."""
    g = p.add_argument_group("output")
    if files:
        g.add_argument(
            "--out", default="jaxfric-output", metavar="DIR", help="output folder (jaxfric-output)"
        )
        g.add_argument("--overwrite", action="store_true", help="replace existing output files")
    else:
        g.add_argument(
            "--out", default=None, metavar="DIR", help="also write the JSON summary to DIR"
        )
        g.add_argument("--overwrite", action="store_true", help="replace an existing summary")
    g.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    g.add_argument("--quick", action="store_true", help="coarse grids and short runs (for CI)")
    if seed:
        g.add_argument("--seed", type=int, default=0, help="random seed (0)")
    if figures:
        g.add_argument("--format", choices=FORMATS, default="png", help="figure format (png)")
        g.add_argument("--dpi", type=int, default=130, help="figure resolution (130)")
    g.add_argument("-v", "--verbose", action="store_true", help="debug messages on stderr")
    g.add_argument("-q", "--quiet", action="store_true", help="no progress bars or messages")
    g.add_argument(
        "--no-cache",
        action="store_true",
        help="do not use the persistent compilation cache (also JAXFRIC_NO_CACHE=1)",
    )


def add_spec(p, *, law_help: str | None = None) -> None:
    """The oscillator specification flags."""
    g = p.add_argument_group(
        "oscillator (a preset, then --config, then flags; a flag overrides exactly its quantity)"
    )
    g.add_argument(
        "--preset", choices=PRESETS, help="a shipped configuration: " + ", ".join(PRESETS)
    )
    g.add_argument("--config", metavar="FILE.toml", help="TOML file with [oscillator] and [law]")
    for k in PHYSICAL:
        g.add_argument(f"--{k}", type=float, metavar="X", help=f"{k} in {UNITS[k]}")
    g.add_argument("--D", type=float, metavar="X", help="damping ratio D = d / (2 m omega0)")
    g.add_argument("--V0", type=float, metavar="X", help="dimensionless belt speed")
    g.add_argument(
        "--law",
        help=law_help
        or "friction law: exponential, rational, cubic, popp-stelter, stribeck (m/s for a "
        "physical spec)",
    )
    g.add_argument(
        "--law-param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a friction-law parameter (repeat)",
    )
    # deprecated aliases of --preset
    g.add_argument(
        "--paper", action="store_const", const="paper", dest="old_preset", help=argparse.SUPPRESS
    )
    g.add_argument("--example", choices=PRESETS, dest="old_example", help=argparse.SUPPRESS)


def add_range(p, help_text: str) -> None:
    p.add_argument(
        "--range", action="append", default=[], metavar="NAME=LO:HI:COUNT", help=help_text
    )


# ----------------------------------------------------------------------------- spec
def _canonical_law(name: str) -> str:
    key = str(name).lower().replace(" ", "")
    return _LAW_ALIASES.get(key, key)


def _law_class(name: str):
    key = _canonical_law(name)
    for cls in jf.all_law_types():
        if cls.__name__.lower() == key:
            return cls
    names = "exponential, rational, cubic, popp-stelter, stribeck"
    raise CliError(f"unknown friction law {name!r}; choose one of {names}")


def _number(what: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CliError(f"{what} must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise CliError(f"{what} must be finite, got {v}")
    return v


def read_toml(path: str, what: str) -> dict:
    """A specification layer `{"oscillator": {...}, "law": {...}, "preset": ...}` from TOML."""
    if not os.path.isfile(path):
        raise CliError(f"{what}: file not found: {path}")
    try:
        with open(path, "rb") as f:
            cfg = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise CliError(f"{what} {path}: not valid TOML ({e})") from None
    except OSError as e:
        raise CliError(f"{what} {path}: cannot read ({e.strerror})") from None
    unknown = set(cfg) - {"units", "preset", "oscillator", "law"}
    if unknown:
        raise CliError(
            f"{what} {path}: unknown top-level key(s) {sorted(unknown)}; allowed are "
            "'preset', 'units', [oscillator], [law]"
        )
    osc = cfg.get("oscillator", {})
    law = cfg.get("law", {})
    if not isinstance(osc, dict) or not isinstance(law, dict):
        raise CliError(f"{what} {path}: [oscillator] and [law] must be tables")
    bad = set(osc) - set(UNITS)
    if bad:
        raise CliError(
            f"{what} {path}: unknown [oscillator] key(s) {sorted(bad)}; allowed are {list(UNITS)}"
        )
    layer = {"oscillator": {}, "law": {}}
    for k, v in osc.items():
        layer["oscillator"][k] = _number(f"{what} {path}: [oscillator] {k}", v)
    for k, v in law.items():
        if k == "name":
            if not isinstance(v, str):
                raise CliError(f"{what} {path}: [law] name must be a string, got {v!r}")
            layer["law"]["name"] = v
        else:
            layer["law"][k] = _number(f"{what} {path}: [law] {k}", v)
    if "units" in cfg:
        if cfg["units"] not in ("physical", "dimensionless"):
            raise CliError(
                f"{what} {path}: units must be 'physical' or 'dimensionless', got {cfg['units']!r}"
            )
        layer["units"] = cfg["units"]
    if "preset" in cfg:
        if cfg["preset"] not in PRESETS:
            raise CliError(f"{what} {path}: unknown preset {cfg['preset']!r}; choose {PRESETS}")
        layer["preset"] = cfg["preset"]
    return layer


def preset_layer(name: str) -> dict:
    if name not in PRESETS:
        raise CliError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    ref = importlib.resources.files("jaxfric.cli") / "presets" / f"{name}.toml"
    with importlib.resources.as_file(ref) as path:
        return read_toml(str(path), f"preset {name}")


def _merge(spec: dict, layer: dict) -> None:
    osc = spec["oscillator"]
    for k, v in layer.get("oscillator", {}).items():
        alt = ALTERNATIVES.get(k)
        if alt in osc and alt not in layer.get("oscillator", {}):
            del osc[alt]
        osc[k] = v
    law = layer.get("law", {})
    if "name" in law and (
        "name" not in spec["law"]
        or _canonical_law(law["name"]) != _canonical_law(spec["law"]["name"])
    ):
        spec["law"] = {}
    spec["law"].update(law)
    if "units" in layer:
        spec["units"] = layer["units"]


def _flag_layer(args) -> dict:
    layer = {"oscillator": {}, "law": {}}
    for k in UNITS:
        v = getattr(args, k, None)
        if v is not None:
            layer["oscillator"][k] = _number(f"--{k}", v)
    for k, alt in ALTERNATIVES.items():
        if k in layer["oscillator"] and alt in layer["oscillator"] and k < alt:
            raise CliError(f"give either --{k} or --{alt}, not both (they set the same quantity)")
    if getattr(args, "law", None) is not None:
        layer["law"]["name"] = args.law
    for item in getattr(args, "law_param", []) or []:
        if "=" not in item:
            raise CliError(f"--law-param: expected NAME=VALUE, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        try:
            x = float(v)
        except ValueError:
            raise CliError(f"--law-param {k}: expected a number, got {v!r}") from None
        layer["law"][k] = _number(f"--law-param {k}", x)
    return layer


def resolve(
    args,
    *,
    default_preset: str | None = "paper",
    use_law_flags: bool = True,
    law_fallback: str | None = None,
) -> dict:
    """The resolved specification `{"units", "oscillator", "law", "sources"}` (validated)."""
    preset = getattr(args, "preset", None)
    for old, flag in (("old_preset", "--paper"), ("old_example", "--example")):
        val = getattr(args, old, None)
        if val is not None:
            log.warning("%s is deprecated; use --preset %s", flag, val)
            if preset is not None and preset != val:
                raise CliError(f"{flag} {val} contradicts --preset {preset}")
            preset = val
    spec = {"oscillator": {}, "law": {}, "sources": []}
    cfg = read_toml(args.config, "--config") if getattr(args, "config", None) else None
    if preset is None and cfg is not None:
        preset = cfg.get("preset")
    if preset is None and cfg is None:
        flags_osc = any(getattr(args, k, None) is not None for k in UNITS)
        law_given = use_law_flags and getattr(args, "law", None) is not None
        if not flags_osc and not law_given and default_preset is not None:
            preset = default_preset
    if preset is not None:
        _merge(spec, preset_layer(preset))
        spec["sources"].append(f"preset {preset}")
    if cfg is not None:
        _merge(spec, cfg)
        spec["sources"].append(f"config {args.config}")
    flags = _flag_layer(args)
    if not use_law_flags:
        flags["law"] = {}
    if flags["oscillator"] or flags["law"]:
        spec["sources"].append("flags")
    _merge(spec, flags)
    if law_fallback is not None and "name" not in spec["law"]:
        spec["law"] = {"name": law_fallback}
    _validate(spec)
    return spec


def _validate(spec: dict) -> None:
    o = spec["oscillator"]
    phys = [k for k in PHYSICAL if k in o]
    units = "physical" if phys else "dimensionless"
    if "units" in spec and spec["units"] != units:
        raise CliError(
            f"units = {spec['units']!r}, but the parameters {sorted(o)} are {units} "
            "(physical: m, c or omega0, d or D, N, v0 or V0; dimensionless: D, V0)"
        )
    spec["units"] = units
    if units == "dimensionless":
        for k in ("D", "V0"):
            if k not in o:
                raise CliError(
                    f"the oscillator needs {k} (dimensionless: --D and --V0; or physical "
                    "--m --c --d --N --v0; or --preset)"
                )
    else:
        for k in ("m", "N"):
            if k not in o:
                raise CliError(f"a physical oscillator needs --{k} ({UNITS[k]}); given: {phys}")
        for a, b in (("c", "omega0"), ("d", "D"), ("v0", "V0")):
            if (a in o) == (b in o):
                raise CliError(
                    f"a physical oscillator needs exactly one of {a} ({UNITS[a]}) and {b} "
                    f"({UNITS[b]})"
                )
    for k, v in o.items():
        if k in ("d", "D"):
            if v < 0:
                what = "damping d" if k == "d" else "damping ratio D"
                raise CliError(f"{k} ({what}) must be >= 0, got {v:g}")
        elif v <= 0:
            raise CliError(f"{k} must be > 0 ({UNITS[k]}), got {v:g}")
    law = spec["law"]
    if "name" not in law:
        raise CliError(
            "no friction law given; use --law NAME --law-param K=V, a [law] table or --preset"
        )
    cls = _law_class(law["name"])
    names = tuple(cls.parameter_names)
    unknown = sorted(set(law) - {"name"} - set(names))
    if unknown:
        raise CliError(
            f"unknown parameter(s) {unknown} of the {law['name']} law; its parameters are "
            f"{list(names)}"
        )


def physical_values(spec: dict) -> dict:
    """m, c, d, N, v0 of a physical specification (alternatives converted)."""
    o = spec["oscillator"]
    m, N = o["m"], o["N"]
    c = o["c"] if "c" in o else m * o["omega0"] ** 2
    d = o["d"] if "d" in o else 2 * o["D"] * math.sqrt(c * m)
    v0 = o["v0"] if "v0" in o else o["V0"] * math.sqrt(c / m) * N / c
    return {"m": m, "c": c, "d": d, "N": N, "v0": v0}


def build_law(spec: dict):
    law = dict(spec["law"])
    name = law.pop("name")
    try:
        return jf.law_from_name(name, **law)
    except (ValueError, TypeError) as e:
        msg = str(e)
        raise CliError(msg if msg.startswith("law") else f"law {name!r}: {msg}") from None


def build_oscillator(spec: dict):
    """The `BeltOscillator` of a resolved specification."""
    law = build_law(spec)
    try:
        if spec["units"] == "physical":
            return jf.BeltOscillator.from_physical(**physical_values(spec), law=law)
        o = spec["oscillator"]
        osc = jf.BeltOscillator(D=o["D"], V0=o["V0"], law=law)
        law.check_nonnegative(o["V0"], name="law (on w in [0, V0])")
        return osc
    except (ValueError, TypeError) as e:
        raise CliError(str(e)) from None


def oscillator(args, **kw):
    """`(osc, spec)` from the parsed arguments."""
    spec = resolve(args, **kw)
    return build_oscillator(spec), spec


def spec_record(spec: dict) -> dict:
    """The specification as stored in result files: canonical keys and the full law."""
    if spec["units"] == "physical":
        osc = physical_values(spec)
    else:
        osc = {k: spec["oscillator"][k] for k in ("D", "V0")}
    lawd = {"name": spec["law"]["name"]}
    try:
        lawd.update({k: float(v) for k, v in build_law(spec).parameters().items()})
    except CliError:  # `fit`: the law is the one being fitted, its parameters still unknown
        lawd.update({k: v for k, v in spec["law"].items() if k != "name"})
    return {"units": spec["units"], "oscillator": osc, "law": lawd}


def to_toml(spec: dict, osc=None) -> str:
    rec = spec_record(spec)
    lines = [f"# resolved from: {', '.join(spec['sources']) or 'nothing'}"]
    if osc is not None:
        lines.append(f"# dimensionless: D = {float(osc.D):.10g}, V0 = {float(osc.V0):.10g}")
    lines.append("[oscillator]")
    for k, v in rec["oscillator"].items():
        lines.append(f"{k} = {float(v)!r}" + (f"  # {UNITS[k]}" if UNITS[k] != "1" else ""))
    lines.append("")
    unit = "m/s" if rec["units"] == "physical" else "dimensionless"
    lines.append(f"[law]  # speeds {unit}")
    lines.append(f'name = "{rec["law"]["name"]}"')
    for k, v in rec["law"].items():
        if k != "name":
            lines.append(f"{k} = {float(v)!r}")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- ranges
def parse_ranges(args, allowed, *, max_count: int = 10_000_000) -> dict:
    """`{name: (lo, hi, count)}` from `--range NAME=LO:HI:COUNT` flags."""
    out = {}
    for item in getattr(args, "range", []) or []:
        if "=" not in item:
            raise CliError(f"--range: expected NAME=LO:HI:COUNT, got {item!r}")
        name, rest = (s.strip() for s in item.split("=", 1))
        if name not in allowed:
            raise CliError(f"--range {item}: unknown name {name!r}; allowed are {list(allowed)}")
        if name in out:
            raise CliError(f"--range {name} given twice")
        parts = rest.split(":")
        if len(parts) != 3:
            raise CliError(f"--range {item}: expected LO:HI:COUNT (three fields), got {rest!r}")
        try:
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise CliError(f"--range {item}: LO and HI must be numbers") from None
        try:
            n = int(parts[2])
        except ValueError:
            raise CliError(f"--range {item}: COUNT must be an integer, got {parts[2]!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise CliError(f"--range {item}: LO and HI must be finite")
        if n < 1 or n > max_count:
            raise CliError(f"--range {item}: COUNT must be in 1..{max_count}, got {n}")
        if n > 1 and not lo < hi:
            raise CliError(f"--range {item}: LO must be below HI, got {lo:g} >= {hi:g}")
        out[name] = (lo, hi, n)
    return out


# ----------------------------------------------------------------------------- outputs
class Outputs:
    """The files a command will write: checked before the work, written atomically after."""

    def __init__(self, args):
        self.args = args
        self.folder = getattr(args, "out", None)
        self.files: dict[str, str] = {}

    def plan(self, *names: str) -> list[str]:
        if self.folder is None:
            return []
        paths = []
        for n in names:
            p = os.path.join(self.folder, n)
            self.files[n] = p
            paths.append(p)
        return paths

    def check(self) -> None:
        """Refuse a folder that cannot be written and files that exist (unless --overwrite)."""
        if self.folder is None:
            return
        folder = os.path.abspath(self.folder)
        probe = folder
        while not os.path.exists(probe):
            probe = os.path.dirname(probe)
        if not os.path.isdir(probe):
            raise CliError(f"--out {self.folder}: {probe} is not a folder")
        if not os.access(probe, os.W_OK | os.X_OK):
            raise CliError(f"--out {self.folder}: folder {probe} is not writable")
        if os.path.isdir(folder) and not os.access(folder, os.W_OK | os.X_OK):
            raise CliError(f"--out {self.folder}: folder is not writable")
        if not self.args.overwrite:
            for p in self.files.values():
                if os.path.exists(p):
                    raise CliError(f"output {p} exists; use --overwrite or another --out")

    def path(self, name: str) -> str:
        os.makedirs(self.folder, exist_ok=True)
        return self.files[name]

    def netcdf(self, ds, name: str) -> str:
        return _io.save_result(ds, self.path(name), overwrite=True)

    def json(self, data, name: str) -> str:
        return _io.write_json(data, self.path(name), overwrite=True)

    def figure(self, fig, name: str) -> str:
        p = self.path(name)
        fig.savefig(p, dpi=self.args.dpi)
        pyplot().close(fig)
        os.chmod(p, 0o666 & ~_io._umask())
        return p


def figure_name(args, stem: str) -> str:
    return f"{stem}.{args.format}"


def check_dpi(args) -> None:
    dpi = getattr(args, "dpi", None)
    if dpi is not None and not 10 <= dpi <= 2400:
        raise CliError(f"--dpi must be in 10..2400, got {dpi}")


# ----------------------------------------------------------------------------- progress
def progress_enabled(args) -> bool:
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def bar(args, total, desc: str, unit: str = "it"):
    """A tqdm bar on stderr (disabled when stderr is not a terminal or with --quiet)."""
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=not progress_enabled(args),
        leave=False,
        file=sys.stderr,
    )


@contextlib.contextmanager
def phase(args, desc: str):
    """A one-step bar (elapsed time) around a library call without a progress hook."""
    t0 = time.perf_counter()
    log.debug("%s ...", desc)
    with bar(args, 1, desc, unit="phase") as b:
        yield b
        b.update(1)
    log.debug("%s: %.2f s", desc, time.perf_counter() - t0)


def setup_logging(args, command: str) -> None:
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"jaxfric {command}: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False


def provenance_kwargs(args, spec) -> dict:
    return {"command": args.command_line, "spec": spec_record(spec) if spec else None}
