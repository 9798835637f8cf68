"""One vocabulary: deprecated aliases, renamed keywords, the public API and its imports."""

import ast
import dataclasses
import functools
import inspect
import pathlib
import re
import warnings

import jax
import numpy as np
import pytest

import jaxfric as jf
import jaxfric.plot as jp
from jaxfric import _averaging, _basins, _fit, _integrate
from jaxfric._deprecated import renamed_kwargs


ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxfric"

# (module, old name, the object it must give, the new public name or None if now internal)
ALIASES = [
    (jf, "bifurcation_diagram", jf.averaged_bifurcation_diagram, "averaged_bifurcation_diagram"),
    (jf, "BifurcationDiagram", jf.AveragedBifurcationDiagram, "AveragedBifurcationDiagram"),
    (jf, "SlidingCycle", jf.LimitCycle, "LimitCycle"),
    (jf, "StickSlipOrbit", jf.StickSlipCycle, "StickSlipCycle"),
    (jf, "rk_step", _integrate.rk_step, None),
    (jf, "init_lanes", _integrate.init_lanes, None),
    (jf, "lane_step", _integrate.lane_step, None),
    (jf, "LaneState", _integrate.LaneState, None),
    (jf, "smooth_sign", _integrate.smooth_sign, None),
    (jf, "RK4", _integrate.RK4, None),
    (jf, "DP5", _integrate.DP5, None),
    (jf, "student_t_quantile", _fit._statistics.student_t_quantile, None),
    (jf, "label_name", _basins._codes.label_name, None),
    (jf, "QUADRANT_LABELS", _averaging._maps.QUADRANT_LABELS, "QUADRANT"),
    (jp, "bifurcation_diagram", jp.numerical_bifurcation_figure, "numerical_bifurcation_figure"),
    (jp, "phase_portrait", jp.phase_portrait_figure, "phase_portrait_figure"),
    (jp, "time_series", jp.time_series_figure, "time_series_figure"),
    (
        jp,
        "friction_plane_section_figure",
        jp.friction_plane_map_figure,
        "friction_plane_map_figure",
    ),
    (jp, "portrait_section_figure", jp.averaged_section_figure, "averaged_section_figure"),
]


def _id(case):
    return f"{case[0].__name__}.{case[1]}"


@pytest.mark.parametrize("case", ALIASES, ids=_id)
def test_deprecated_alias_warns_and_gives_the_new_object(case):
    module, old, obj, new = case
    with pytest.warns(DeprecationWarning, match=rf"{module.__name__}\.{old} is deprecated") as rec:
        got = getattr(module, old)
    assert got is obj
    msg = str(rec[0].message)
    assert "removed in 0.3" in msg
    if new is not None:
        assert f"{module.__name__}.{new}" in msg
    # old names are not part of the public listing (dir, the API reference)
    assert old not in dir(module)


def test_deprecated_quadrant_labels_keep_their_values():
    # the labels of Fig. 12 as the paper writes them: steady state / cycle (x: no cycle)
    with pytest.warns(DeprecationWarning, match=r"use jaxfric\.QUADRANT \("):
        labels = jf.QUADRANT_LABELS
    assert labels == {0: "S/x", 1: "S/U", 2: "U/S", 3: "U/x"}
    assert {jf.S_X, jf.S_U, jf.U_S, jf.U_X} == {0, 1, 2, 3}
    for code, label in labels.items():
        assert jf.QUADRANT.message_of(code).startswith(label + ":")


@pytest.mark.parametrize("module", [jf, jp], ids=lambda m: m.__name__)
def test_unknown_attribute_is_an_attribute_error(module):
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        module.no_such_name  # noqa: B018
    assert not hasattr(module, "no_such_name")


def test_deprecated_module_attribute_points_to_the_caller():
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        jf.rk_step  # noqa: B018
    assert rec[0].filename == __file__


def test_deprecated_field_names():
    fields = {f.name: 0.0 for f in dataclasses.fields(jf.StickSlipCycle)}
    ss = jf.StickSlipCycle(**{**fields, "stick_position": 0.25})
    with pytest.warns(DeprecationWarning, match="return_xi is deprecated; use .*stick_position"):
        assert ss.return_xi == 0.25

    fields = {f.name: 0.0 for f in dataclasses.fields(jf.Attractors)}
    att = jf.Attractors(**{**fields, "max_time": 123.0})
    with pytest.warns(DeprecationWarning, match="Attractors.t_max is deprecated; use .*max_time"):
        assert att.t_max == 123.0


# --------------------------------------------------------------------------- renamed keywords
@renamed_kwargs(old="new", older="newer")
def _f(x, *, new=1, newer=2):
    """x, new, newer."""
    return (x, new, newer)


def test_renamed_kwargs_maps_the_old_keyword():
    with pytest.warns(DeprecationWarning, match=r"_f\(old=\) is deprecated; use _f\(new=\)"):
        assert _f(0, old=5) == _f(0, new=5) == (0, 5, 2)
    with pytest.warns(DeprecationWarning, match="older="):
        assert _f(0, older=7) == (0, 1, 7)


def test_renamed_kwargs_both_given_is_a_type_error_naming_both():
    with pytest.raises(TypeError, match=r"both old= \(deprecated\) and new="):
        _f(0, old=1, new=2)


def test_renamed_kwargs_keeps_the_signature_and_docstring():
    assert list(inspect.signature(_f).parameters) == ["x", "new", "newer"]
    assert _f.__doc__ == "x, new, newer."
    assert _f.__name__ == "_f"


_PAPER = jf.BeltOscillator.paper_example(D=0.04)


@pytest.mark.parametrize(
    "fn, old, new",
    [
        (jf.find_limit_cycles, "amplitudes", "amplitude_range"),
        (jf.numerical_bifurcation_diagram, "amplitudes", "amplitude_range"),
    ],
    ids=lambda x: getattr(x, "__name__", x),
)
def test_renamed_keyword_of_the_api(fn, old, new):
    assert new in inspect.signature(fn).parameters
    assert old not in inspect.signature(fn).parameters
    args = (_PAPER,) if fn is jf.find_limit_cycles else (_PAPER, "D", (0.03, 0.05))
    with pytest.raises(TypeError, match=f"both {old}= .* and {new}="):
        fn(*args, **{old: (0.1, 0.5), new: (0.1, 0.5)})


def test_find_limit_cycles_old_keyword_reaches_the_new_one():
    # an invalid range passed by the old name is rejected under the new name, after a warning
    with pytest.warns(DeprecationWarning, match="amplitudes="):
        with pytest.raises(ValueError, match=r"amplitude_range\[0\]"):
            jf.find_limit_cycles(_PAPER, amplitudes=(0.0, 0.5))
    with pytest.raises(ValueError, match=r"amplitude_range\[0\]"):
        jf.find_limit_cycles(_PAPER, amplitude_range=(0.0, 0.5))


def test_find_attractors_max_time():
    assert "max_time" in inspect.signature(jf.find_attractors).parameters
    with pytest.raises(TypeError, match="both t_max= .* and max_time="):
        jf.find_attractors(_PAPER, t_max=10.0, max_time=10.0)
    # the old keyword reaches the function (which then rejects the bad method)
    with pytest.warns(DeprecationWarning, match=r"find_attractors\(t_max=\)"):
        with pytest.raises(ValueError, match="method must be"):
            jf.find_attractors(_PAPER, t_max=10.0, method="nope")


def test_basins_max_time_chunk_size_devices():
    sig = inspect.signature(jf.basins).parameters
    assert "max_time" in sig and sig["chunk_size"].default is None
    assert sig["devices"].default is None
    grid = jf.basin_grid(_PAPER, (2, 2))
    with pytest.raises(TypeError, match="both t_max= .* and max_time="):
        jf.basins(_PAPER, grid, t_max=10.0, max_time=10.0)
    with pytest.warns(DeprecationWarning, match=r"basins\(t_max=\)"):
        with pytest.raises(ValueError, match="max_time must be a positive finite number"):
            jf.basins(_PAPER, grid, t_max=-1.0)
    with pytest.raises(ValueError, match="devices must be a non-empty sequence"):
        jf.basins(_PAPER, grid, devices=[])


def test_uniform_samples_key():
    box = dict(n=70000, x_range=(-1.0, 1.0), v_range=(0.0, 2.0))
    s = jf.UniformSamples(**box, key=jax.random.key(3))
    # the documented rule: blocks of 65536 from numpy.random.default_rng([seed, block])
    u = np.concatenate([np.random.default_rng([3, b]).random((65536, 2)) for b in (0, 1)])
    ref = np.stack([-1.0 + 2.0 * u[:, 0], 2.0 * u[:, 1]], -1)[: box["n"]]
    np.testing.assert_array_equal(s.states(0, box["n"]), ref)
    np.testing.assert_array_equal(s.states(65530, 65540), ref[65530:65540])
    with pytest.warns(DeprecationWarning, match=r"UniformSamples\(seed=<int>\) is deprecated"):
        old = jf.UniformSamples(**box, seed=3)
    np.testing.assert_array_equal(old.states(0, 100), ref[:100])
    with pytest.warns(DeprecationWarning, match="UniformSamples.seed is deprecated"):
        assert old.seed == 3
    with pytest.raises(TypeError, match="both seed= .* and key="):
        jf.UniformSamples(**box, seed=3, key=jax.random.key(3))
    # default key: jax.random.key(0), the old default seed 0
    np.testing.assert_array_equal(
        jf.UniformSamples(**box).states(0, 10),
        jf.UniformSamples(**box, key=jax.random.key(0)).states(0, 10),
    )
    # a split key gives other samples
    k1, _ = jax.random.split(jax.random.key(3))
    assert not np.array_equal(jf.UniformSamples(**box, key=k1).states(0, 10), ref[:10])


# --------------------------------------------------------------------------- simulate
_Y0 = np.array([[0.3, 0.0], [0.35, 0.1]])


def _sim(**kw):
    return jf.simulate(_PAPER, _Y0, 5.0, dt=0.05, **kw)


@pytest.mark.parametrize("old, new", [("dp5", "dopri5"), ("dop853", "dopri8")])
def test_old_solver_names_warn_and_give_the_same_tableau(old, new):
    with pytest.warns(
        DeprecationWarning, match=f'solver="{old}" is deprecated; use solver="{new}"'
    ):
        tab = _integrate.get_solver(old)
    assert tab is _integrate.get_solver(new) and tab.name == new
    with pytest.warns(DeprecationWarning, match=f'solver="{old}"'):
        a = _sim(solver=old)
    np.testing.assert_array_equal(a.y1, _sim(solver=new).y1)


def test_solver_names_are_diffrax_names():
    assert set(_integrate.SOLVERS) == {"rk4", "dopri5", "dopri8", "tsit5"}
    with pytest.raises(
        ValueError, match="solver must be one of 'rk4', 'dopri5', 'dopri8', 'tsit5'"
    ):
        _sim(solver="euler")
    # orbits take the accurate ones under the same names
    with pytest.raises(ValueError, match="solver must be one of 'dopri8', 'dopri5', 'tsit5'"):
        jf.limit_cycle(_PAPER, 0.2, solver="rk4")


def test_devices_is_a_sequence_of_devices():
    ref = _sim()
    np.testing.assert_array_equal(_sim(devices=jax.local_devices()).y1, ref.y1)
    np.testing.assert_array_equal(_sim(devices=jax.local_devices()[:1]).y1, ref.y1)
    with pytest.warns(DeprecationWarning, match=r"simulate\(devices=<int>\) is deprecated"):
        np.testing.assert_array_equal(_sim(devices=1).y1, ref.y1)
    with pytest.raises(ValueError, match="devices must be a sequence of jax devices"):
        _sim(devices=0)
    with pytest.raises(ValueError, match="devices must be a non-empty sequence of jax devices"):
        _sim(devices=["cpu"])


def test_throw_default_warns_when_a_trajectory_failed():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok = _sim()  # nothing failed: silent
    assert bool(np.all(ok.success))
    with pytest.warns(FutureWarning, match=r"2 trajectory\(ies\) failed.*throw=False"):
        bad = _sim(max_steps=4)
    assert not bool(np.any(bad.success))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = _sim(max_steps=4, throw=False)
    np.testing.assert_array_equal(quiet.y1, bad.y1)
    with pytest.raises(RuntimeError, match="2 trajectory"):
        _sim(max_steps=4, throw=True)


# --------------------------------------------------------------------------- amplitude ranges
def test_relative_amplitude_range_of_the_maps():
    D = np.array([0.03, 0.04])
    new = jf.averaged_bifurcation_diagram(
        _PAPER, "D", D, method="closed", relative_amplitude_range=(1e-6, 1.5)
    )
    with pytest.warns(
        DeprecationWarning, match="relative to V0 here; pass relative_amplitude_range"
    ):
        old = jf.averaged_bifurcation_diagram(
            _PAPER, "D", D, method="closed", amplitude_range=(1e-6, 1.5)
        )
    np.testing.assert_array_equal(old.amplitudes, new.amplitudes)
    # the cycle of the paper at D = 0.04 (the unstable one) lies inside the range
    assert np.isfinite(np.asarray(new.amplitudes)[1]).any()
    for fn, args in (
        (jf.averaged_bifurcation_diagram, (_PAPER, "D", D)),
        (jf.stability_map, (_PAPER, ("D", D), ("alpha", np.array([1.0, 2.0])))),
    ):
        assert "relative_amplitude_range" in inspect.signature(fn).parameters
        with pytest.raises(
            TypeError, match="both amplitude_range= .* and relative_amplitude_range="
        ):
            fn(*args, amplitude_range=(1e-6, 2.0), relative_amplitude_range=(1e-6, 2.0))
        with pytest.raises(ValueError, match="relative_amplitude_range must satisfy 0 < lo < hi"):
            fn(*args, relative_amplitude_range=(0.5, 0.1))


# --------------------------------------------------------------------------- law_type
@pytest.mark.parametrize(
    "name, cls",
    [
        ("exponential", jf.ExponentialDecay),
        ("ExponentialDecay", jf.ExponentialDecay),
        ("rational", jf.RationalDecay),
        ("cubic", jf.Cubic),
        ("Popp-Stelter", jf.PoppStelter),
        ("popp_stelter", jf.PoppStelter),
        ("stribeck", jf.Stribeck),
    ],
)
def test_law_type(name, cls):
    assert jf.law_type(name) is cls
    params = {k: 0.1 for k in cls.parameter_names}
    assert type(jf.law_from_name(name, **params)) is cls


def test_law_type_unknown_name():
    with pytest.raises(ValueError, match="unknown friction law 'nope'.*'exponential'"):
        jf.law_type("nope")


def test_every_shipped_law_has_a_name():
    named = {
        jf.law_type(n) for n in ("exponential", "rational", "cubic", "popp-stelter", "stribeck")
    }
    # Tabulated is built from data, not from a name and parameters
    assert named == set(jf.all_law_types()) - {jf.Tabulated}


# --------------------------------------------------------------------------- public API
def _public(module):
    return sorted(n for n in dir(module) if not n.startswith("_"))


_SUBMODULES = {"cli", "plot"}  # sub-packages, when imported


def _attribute_docstring_ast(module: str, name: str) -> str | None:
    """The attribute docstring of `module.name` (the string expression right after its
    assignment), following `from .x import name as name` re-exports through the sources."""
    path = ROOT / pathlib.Path(*module.split("."))
    path = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    body = ast.parse(path.read_text()).body
    for i, node in enumerate(body):
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                after = body[i + 1] if i + 1 < len(body) else None
                if isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant):
                    return after.value.value if isinstance(after.value.value, str) else None
                return None
        if isinstance(node, ast.ImportFrom) and node.level:
            for a in node.names:
                if (a.asname or a.name) == name:
                    base = module.split(".")
                    pkg = base if path.name == "__init__.py" else base[:-1]
                    pkg = pkg[: len(pkg) - (node.level - 1)]
                    target = ".".join([*pkg, *(node.module.split(".") if node.module else [])])
                    return _attribute_docstring_ast(target, a.name)
    return None


@functools.cache
def _griffe_package():
    import griffe

    return griffe.load("jaxfric", search_paths=[str(ROOT)], resolve_aliases=True)


def _attribute_docstring(module: str, name: str) -> str | None:
    """As mkdocstrings reads it: griffe when installed (the docs extra), else the AST scan."""
    try:
        pkg = _griffe_package()
    except ImportError:
        return _attribute_docstring_ast(module, name)
    obj = pkg[name if module == "jaxfric" else f"{module.split('.', 1)[1]}.{name}"]
    return obj.docstring.value if obj.docstring else None


@pytest.mark.parametrize("module", [jf, jp], ids=lambda m: m.__name__)
def test_every_public_name_has_a_docstring(module):
    missing = []
    for name in _public(module):
        obj = getattr(module, name)
        if name in _SUBMODULES or name == "__version__":
            continue
        if inspect.isclass(obj) or inspect.isroutine(obj):
            doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
            if not (doc and doc.strip()):
                missing.append(name)
        elif inspect.ismodule(obj):
            missing.append(f"{name} (a module re-exported by accident)")
        else:  # a constant: its attribute docstring, which the API reference shows
            doc = _attribute_docstring(module.__name__, name)
            if not (doc and doc.strip()):
                missing.append(f"{name} (a constant without an attribute docstring)")
    assert not missing, missing


def test_constants_are_documented_by_both_readers():
    # the AST fallback finds the same attribute docstrings as griffe, and misses none
    constants = [
        n
        for n in _public(jf)
        if not (inspect.isclass(getattr(jf, n)) or callable(getattr(jf, n)))
        and not inspect.ismodule(getattr(jf, n))
        and n != "__version__"
    ]
    assert {"STEADY_SLIDING", "STICK", "S_U", "VALID", "CENTER"} <= set(constants)
    for name in constants:
        doc = _attribute_docstring_ast("jaxfric", name)
        assert doc and doc.strip(), name
        assert doc == _attribute_docstring("jaxfric", name), name
    # and a plain assignment without a string after it has none
    assert _attribute_docstring_ast("jaxfric._basins._codes", "_CONTINUE") is None


@pytest.mark.parametrize("module", [jf, jp], ids=lambda m: m.__name__)
def test_no_internal_name_is_public(module):
    internal = {"rk_step", "init_lanes", "lane_step", "LaneState", "smooth_sign", "RK4", "DP5"}
    internal |= {"student_t_quantile", "label_name", "run_lanes", "make_switch", "resume"}
    assert not internal & set(_public(module))


def _function_level_imports(tree):
    """(line, module) of every import inside a function body that names jaxfric."""
    out = []
    for fn in ast.walk(tree):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level > 0 or mod == "jaxfric" or mod.startswith("jaxfric."):
                    out.append((node.lineno, "." * node.level + mod))
            elif isinstance(node, ast.Import):
                out += [
                    (node.lineno, a.name)
                    for a in node.names
                    if a.name == "jaxfric" or a.name.startswith("jaxfric.")
                ]
    return out


def test_function_level_import_scan_finds_one():
    src = "def f():\n    from .. import x\n    import jaxfric.plot as jp\n    import os\n"
    assert _function_level_imports(ast.parse(src)) == [(2, ".."), (3, "jaxfric.plot")]


# the one allowed: the command line loads `jaxfric.plot` (and with it matplotlib) only where a
# command draws, which keeps matplotlib's import out of every command's start
_LAZY_IMPORTS = {("jaxfric/cli/_options.py", "jaxfric.plot")}


def test_no_function_level_imports_of_the_package():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        rel = str(path.relative_to(ROOT))
        found += [
            f"{rel}:{line}: {mod}"
            for line, mod in _function_level_imports(tree)
            if (rel, mod) not in _LAZY_IMPORTS
        ]
    assert not found, found


def test_no_guards_against_the_package_itself():
    # the package's own modules are always there: no hasattr/getattr probes of jaxfric, and no
    # `except ImportError` (the one allowed kind: optional third-party internals, in _cache)
    probe = re.compile(r"\b(hasattr|getattr)\((jf|jp|jaxfric)\b")
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        found += [f"{path.relative_to(ROOT)}: {m.group(0)}" for m in probe.finditer(text)]
        if "except ImportError" in text and path.name != "_cache.py":
            found.append(f"{path.relative_to(ROOT)}: except ImportError")
    assert not found, found


_OLD_USES = re.compile(
    r"\b(jf|jaxfric)\.(bifurcation_diagram|BifurcationDiagram|SlidingCycle|StickSlipOrbit|rk_step"
    r"|init_lanes|lane_step|LaneState|smooth_sign|RK4|DP5|student_t_quantile|label_name"
    r"|QUADRANT_LABELS)\b"
    r"|\b(jp|jplot)\.(bifurcation_diagram|phase_portrait|time_series|friction_plane_section_figure"
    r"|portrait_section_figure)\b"
    r"|find_limit_cycles\([^)]*\bamplitudes="
)


def test_package_examples_tests_and_docs_use_the_new_names():
    paths = [
        *PACKAGE.rglob("*.py"),
        *(ROOT / "examples").glob("*.py"),
        *(ROOT / "docs").rglob("*.md"),
    ]
    paths += [p for p in (ROOT / "tests").glob("*.py") if p.name != "test_names.py"]
    paths += [*(ROOT / "benchmarks").glob("*.py"), ROOT / "README.md"]
    found = []
    for path in sorted(paths):
        if path.name in ("__init__.py",) and path.parent.name in ("jaxfric", "plot"):
            continue  # the alias tables themselves
        for k, line in enumerate(path.read_text().splitlines(), 1):
            if _OLD_USES.search(line) and "deprecated" not in line:
                found.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()}")
    assert not found, found
