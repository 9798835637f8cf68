"""The benchmark tables in README.md and benchmarks/README.md are exactly what
benchmarks/make_tables.py renders from the committed results JSON (so they cannot drift)."""

import importlib.util
import os


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _make_tables():
    spec = importlib.util.spec_from_file_location(
        "make_tables", os.path.join(ROOT, "benchmarks", "make_tables.py")
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_readme_tables_match_the_results_json():
    mt = _make_tables()
    rendered = mt.blocks()
    for rel, names in mt.READMES.items():
        with open(os.path.join(ROOT, rel)) as f:
            text = f.read()
        for name in names:
            assert text.count(f"<!-- bench:{name}:start -->") == 1, (rel, name)
            assert text.count(f"<!-- bench:{name}:end -->") == 1, (rel, name)
        again = mt.render(text, {k: rendered[k] for k in names})
        assert again == text, f"{rel} is out of date: run python benchmarks/make_tables.py"


def test_render_replaces_only_inside_the_markers():
    mt = _make_tables()
    text = "a\n<!-- bench:x:start -->\nold 1.23\n<!-- bench:x:end -->\nb 4.56\n"
    out = mt.render(text, {"x": ["new"]})
    assert out.startswith("a\n<!-- bench:x:start -->\n") and out.endswith(
        "<!-- bench:x:end -->\nb 4.56\n"
    )
    assert "old 1.23" not in out and "\nnew\n" in out


def test_ratios_in_the_json_are_their_two_measurements():
    # every stored ratio is numerator / denominator of the measurements stored with it
    mt = _make_tables()

    def walk(x):
        if isinstance(x, dict):
            if {"value", "of", "numerator", "denominator"} <= x.keys() and x["value"] is not None:
                a = x["numerator"][x["of"]]
                b = x["denominator"][x.get("denominator_of", x["of"])]
                assert abs(x["value"] - a / b) <= 1e-12 * abs(a / b)
                assert x["numerator"].get("valid", True) and x["denominator"].get("valid", True)
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    n = 0
    for stem in ("integrator", "basins", "latency"):
        r, _ = mt.load(stem)
        if r is not None:
            walk(r)
            n += 1
    assert n >= 1
