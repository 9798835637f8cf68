"""mkdocs hooks: pages generated at build time from the sources, so they cannot drift.

- API reference: one page per area, listing every name that `jaxfric/__init__.py` (and
  `jaxfric/plot/__init__.py`) re-exports, grouped by the private module it comes from.
- Examples: one page per `examples/<name>.py` (its docstring, its figure from
  `docs/gallery/<name>.png` and its source).
- CLI reference: the `<!-- cli-help -->` marker of `cli.md` becomes the output of
  `jaxfric --help` and of `jaxfric COMMAND --help` for every subcommand it lists.
- Docstring check: a public function, class or constant without a docstring is a warning (so
  `mkdocs build --strict` fails); a constant's docstring is the string literal right after its
  assignment (an attribute docstring, as griffe reads it).

The pages are added in `on_files` and put into the nav in `on_config` (the nav entries named
"API reference" and "Examples" are filled in).
"""

from __future__ import annotations

import ast
import logging
import os
import pathlib
import re
import subprocess
import sys
import tomllib

import griffe
from mkdocs.structure.files import File


ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "jaxfric"
EXAMPLES = ROOT / "examples"
GALLERY = ROOT / "docs" / "gallery"

# Titles of the API pages, by the first component of the private module a name comes from;
# modules not listed get a title from their name.
AREAS = {
    "_friction": "Friction laws",
    "_oscillator": "Oscillator",
    "_integrate": "Integration",
    "_averaging": "Averaging",
    "_orbits": "Periodic orbits",
    "_basins": "Basins of attraction",
    "_fit": "Fitting",
    "_cache": "Compilation cache",
    "_io": "Results on disk",
}
ORDER = list(AREAS)
log = logging.getLogger("mkdocs.hooks.jaxfric")


# --------------------------------------------------------------------------- API reference
def _reexports(init: pathlib.Path) -> dict[str, list[str]]:
    """`{private module: [public names]}` of the `from .x import a as a` lines of `init`."""
    groups: dict[str, list[str]] = {}
    for node in ast.parse(init.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            head = node.module.split(".")[0]
            names = [
                a.asname or a.name for a in node.names if not (a.asname or a.name).startswith("_")
            ]
            if names:  # a private helper import (e.g. `_deprecated`) makes no page
                groups.setdefault(head, []).extend(names)
    return groups


# Classes whose documented properties live on a private base class (shown with them).
INHERITED = {"FitResult", "TrajectoryFit"}


def _entry(name: str) -> str:
    """The mkdocstrings block of one public name."""
    if name in INHERITED:
        return f"::: jaxfric.{name}\n    options:\n      inherited_members: true"
    return f"::: jaxfric.{name}"


def _api_pages() -> dict[str, tuple[str, str]]:
    """`{path: (title, markdown)}` of the API reference pages."""
    pages = {}
    groups = _reexports(PACKAGE / "__init__.py")
    for head in sorted(groups, key=lambda h: (ORDER.index(h) if h in ORDER else len(ORDER), h)):
        title = AREAS.get(head, head.strip("_").replace("_", " ").capitalize())
        body = "\n\n".join(_entry(name) for name in sorted(groups[head], key=str.lower))
        pages[f"api/{head.strip('_')}.md"] = (title, f"# {title}\n\n{body}\n")
    plot_init = PACKAGE / "plot" / "__init__.py"
    if plot_init.exists():
        names = sorted((n for ns in _reexports(plot_init).values() for n in ns), key=str.lower)
        body = "\n\n".join(f"::: jaxfric.plot.{name}" for name in names)
        intro = ast.get_docstring(ast.parse(plot_init.read_text())) or ""
        pages["api/plot.md"] = ("Figures (jaxfric.plot)", f"# Figures\n\n{intro}\n\n{body}\n")
    return pages


# --------------------------------------------------------------------------- examples
def _example_pages() -> dict[str, tuple[str, str]]:
    pages = {}
    for path in sorted(EXAMPLES.glob("*.py")):
        if path.name.startswith("_"):
            continue
        name = path.stem
        doc = ast.get_docstring(ast.parse(path.read_text())) or name
        first, _, rest = doc.partition("\n")
        title = first.rstrip(".")
        fig = GALLERY / f"{name}.png"
        figure = f"![{title}](../gallery/{name}.png)\n\n" if fig.exists() else ""
        run = f"Run it with `python examples/{name}.py` (add `--quick` for a short run).\n\n"
        if "Run:" in rest:  # the docstring says how to run it
            run = ""
        md = (
            f"# {_escape(title)}\n\n{_escape(rest.strip())}\n\n{figure}{run}"
            f'```python title="examples/{name}.py"\n{path.read_text().rstrip()}\n```\n'
        )
        pages[f"examples/{name}.md"] = (_short_title(name, title), md)
    return pages


def _escape(text: str) -> str:
    """Plain docstring text as markdown: `<`, `>` and `*` escaped outside code spans and
    `$...$` math (the examples write averages as `<C^2k>` and products with `*`)."""
    parts = re.split(r"(`[^`]*`|\$[^$]+\$)", text)
    for i in range(0, len(parts), 2):
        parts[i] = parts[i].replace("<", "&lt;").replace(">", "&gt;").replace("*", "\\*")
    return "".join(parts)


def _short_title(name: str, title: str) -> str:
    m = re.match(r"fig(\d+)_", name)
    if m:
        return f"Fig. {int(m.group(1))}: " + title.split(":", 1)[-1].strip()[:60]
    return title.split(":", 1)[-1].strip()[:70]


# --------------------------------------------------------------------------- CLI reference
def _cli_command() -> list[str]:
    """The `jaxfric` entry point of pyproject.toml, run with this Python."""
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, func = scripts["jaxfric"].split(":")
    code = f"import sys; from {module} import {func} as main; sys.exit(main())"
    return [sys.executable, "-c", code]


def _help(args: list[str]) -> str:
    env = dict(os.environ, COLUMNS="100", PYTHONPATH=str(ROOT))
    out = subprocess.run(
        _cli_command() + args + ["--help"], capture_output=True, text=True, env=env, check=True
    )
    return out.stdout.replace("usage: -c", "usage: jaxfric").rstrip()


def _subcommands(help_text: str) -> list[str]:
    """The subcommands an argparse help lists (the indented names under its COMMAND entry)."""
    lines = help_text.splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^  [A-Z]+$|^  \{", line):
            names = []
            for follow in lines[i + 1 :]:
                m = re.match(r"^    ([a-z][\w-]*)(\s|$)", follow)
                if m:
                    names.append(m.group(1))
                elif follow.strip() and not follow.startswith("      "):
                    break
            return names
    return []


def _cli_markdown(args: list[str] | None = None, depth: int = 2) -> str:
    args = args or []
    text = _help(args)
    title = " ".join(["jaxfric"] + args)
    parts = [f"{'#' * (depth)} `{title}`\n\n```text\n{text}\n```\n"]
    for cmd in _subcommands(text):
        parts.append(_cli_markdown(args + [cmd], depth + 1))
    return "\n".join(parts)


# --------------------------------------------------------------------------- docstrings
def undocumented() -> list[str]:
    """The public names of `jaxfric` and `jaxfric.plot` (functions, classes and constants)
    without a docstring, as griffe (and so mkdocstrings) reads them."""
    pkg = griffe.load("jaxfric", search_paths=[str(ROOT)], resolve_aliases=True)
    missing = []
    for prefix, init in (
        ("", PACKAGE / "__init__.py"),
        ("plot.", PACKAGE / "plot" / "__init__.py"),
    ):
        if not init.exists():
            continue
        for name in (n for ns in _reexports(init).values() for n in ns):
            obj = pkg[prefix + name]
            if not (obj.docstring and obj.docstring.value.strip()):
                missing.append(f"jaxfric.{prefix}{name}")
    return missing


def _check_docstrings() -> None:
    """Warn for every public name without a docstring (`mkdocs build --strict` then fails)."""
    for name in undocumented():
        log.warning(f"{name} has no docstring")


# --------------------------------------------------------------------------- hooks
def _generated() -> dict[str, tuple[str, str]]:
    return {**_api_pages(), **_example_pages()}


def on_config(config):
    _check_docstrings()
    pages = _generated()
    nav = config["nav"]
    for entry in nav:
        if isinstance(entry, dict) and "API reference" in entry:
            entry["API reference"] = [{t: p} for p, (t, _) in pages.items() if p.startswith("api/")]
        if isinstance(entry, dict) and "Examples" in entry:
            entry["Examples"] = [{t: p} for p, (t, _) in pages.items() if p.startswith("examples/")]
    return config


def on_files(files, config):
    for path, (_, md) in _generated().items():
        files.append(File.generated(config, path, content=md))
    return files


def on_page_markdown(markdown, page, config, files):
    if "<!-- cli-help -->" in markdown:
        markdown = markdown.replace("<!-- cli-help -->", _cli_markdown())
    return markdown
