"""Tests of the fit results' vocabulary: outcome enumeration, summary() text, to_dict() data,
reprs with values, and the one identifiability definition shared by both fits.

References: numpy's SVD, condition number, matrix rank and inverse for the covariance and the
identifiability diagnosis; the closed-form Jacobian of the exponential law; central finite
differences through `jf.simulate` for the trajectory fit; JSON for the plain-data dicts.
"""

import ast
import json
import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

import jaxfric as jf
from jaxfric._fit._statistics import linearised_covariance, student_t_quantile


TRUE = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)
W = np.linspace(0.0, 3.0, 40)


def _data(seed, w=W, sigma=0.005):
    return np.asarray(TRUE(w)) + sigma * np.random.default_rng(seed).standard_normal(w.shape)


@pytest.fixture(scope="module")
def fit():
    return jf.fit_friction("exponential", W, _data(1))


# --------------------------------------------------------------------------- outcome codes
def test_outcome_is_an_enumeration_item_with_a_message(fit):
    assert fit.result == jf.FIT_RESULTS.successful
    assert bool(fit.success) and fit.result_name == "successful"
    short = jf.fit_friction(
        "exponential", W, _data(1), max_steps=2, starts=1, warn=False, throw=False
    )
    assert not bool(short.success)
    assert short.result != jf.FIT_RESULTS.successful
    assert "max_steps" in short.result_name
    assert "max_steps" in jf.FIT_RESULTS[short.result]  # the message says what to do
    assert short.to_dict()["result"] == short.result_name
    # every entry is listed with its message in the class docstring (the API reference)
    assert "`max_steps_reached`: The maximum number" in jf.FIT_RESULTS.__doc__


def test_batched_outcomes(fit):
    mus = np.stack([_data(s) for s in range(3)])
    fits = jf.fit_friction("exponential", W, mus)
    assert np.asarray(fits.success).shape == (3,) and np.all(np.asarray(fits.success))
    assert fits.to_dict()["result"] == ["successful"] * 3
    assert "successful" in repr(fits)


# --------------------------------------------------------------------------- text and data
def test_summary_is_text_and_to_dict_is_json_data(fit):
    assert isinstance(fit.summary(), str) and "alpha" in fit.summary()
    d = json.loads(json.dumps(fit.to_dict()))
    np.testing.assert_array_equal(d["values"], np.asarray(fit.values))
    np.testing.assert_array_equal(d["covariance"], np.asarray(fit.covariance))
    assert d["names"] == list(fit.names) and d["identifiable"] is True
    law = getattr(jf, d["law"].pop("law"))(**d["law"])
    np.testing.assert_array_equal(np.asarray(law(W)), np.asarray(fit.law(W)))

    cmp = jf.compare_laws(["exponential", "cubic"], W, _data(1))
    assert isinstance(cmp.summary(), str) and cmp.summary() == cmp.table()
    dc = json.loads(json.dumps(cmp.to_dict()))
    assert dc["criterion"] == "aic" and len(dc["fits"]) == 2
    np.testing.assert_allclose(sum(dc["weights"]), 1.0, rtol=1e-12)
    assert dc["fits"][0]["law"]["law"] == "ExponentialDecay"

    osc = jf.BeltOscillator.from_physical(m=1.0, c=4e4, d=2.0, N=100.0, v0=0.5, law=fit.law)
    cons = jf.stability_consequences(fit, osc, n_samples=200, averaging_check=False)
    assert isinstance(cons.summary(), str)
    dcons = json.loads(json.dumps(cons.to_dict()))
    assert dcons["hopf_type"] == cons.hopf_type
    assert dcons["hopf_border"]["value"] == float(cons.hopf_border.value)
    assert dcons["averaging_hopf_border"] is None


def test_reprs_show_values_not_dtypes(fit):
    cons = jf.stability_consequences(
        fit, jf.BeltOscillator.paper_example(D=0.03), n_samples=50, averaging_check=False
    )
    for obj in (fit, cons, cons.slope, jf.compare_laws(["exponential"], W, _data(1))):
        text = repr(obj)
        assert "f64[" not in text and "f32[" not in text, text
    assert f"rss={float(fit.rss):.6g}" in repr(fit)
    assert f"value={float(cons.slope.value):.6g}" in repr(cons.slope)
    assert "result=FIT_RESULTS.successful" in repr(fit)


# --------------------------------------------------------------------------- identifiability
def _numpy_reference(J, s2):
    """Covariance, condition number and rank of the column-normalised J by numpy."""
    Jc = J / np.linalg.norm(J, axis=0)
    rank = np.linalg.matrix_rank(Jc)
    cov = s2 * np.linalg.inv(J.T @ J) if rank == J.shape[1] else None
    return cov, np.linalg.cond(Jc), rank


def test_linearised_covariance_against_numpy():
    rng = np.random.default_rng(0)
    J = rng.standard_normal((30, 4)) * np.array([1.0, 1e3, 1e-2, 5.0])
    cov, cond, null, ident = linearised_covariance(jnp.asarray(J), 0.3, 1e4)
    cov_ref, cond_ref, _ = _numpy_reference(J, 0.3)
    np.testing.assert_allclose(cov, cov_ref, rtol=1e-10)
    np.testing.assert_allclose(cond, cond_ref, rtol=1e-10)
    assert bool(ident)
    # the threshold decides: the same Jacobian is unidentifiable below its condition number
    assert not bool(linearised_covariance(jnp.asarray(J), 0.3, 0.5 * cond_ref)[3])
    # exactly dependent columns: numerical rank < p, so cond = inf and covariance inf,
    # whatever the threshold; the null direction is the dependent combination
    Jd = np.column_stack([J[:, 0], J[:, 1], 2.0 * J[:, 0] - 1e-3 * J[:, 1]])
    assert np.linalg.matrix_rank(Jd / np.linalg.norm(Jd, axis=0)) == 2
    cov, cond, null, ident = linearised_covariance(jnp.asarray(Jd), 1.0, 1e300)
    assert np.isinf(float(cond)) and not bool(ident) and np.all(np.isinf(np.asarray(cov)))
    n = np.asarray(null)
    np.testing.assert_allclose(Jd / np.linalg.norm(Jd, axis=0) @ n, 0.0, atol=1e-12)


def test_curve_fit_condition_number_is_the_numpy_one(fit):
    # closed-form Jacobian of mu_inf + dmu exp(-alpha w) at the fitted values
    a, b, c = (float(x) for x in fit.values)
    e = np.exp(-c * W)
    J = np.column_stack([np.ones_like(W), e, -b * W * e])
    cov_ref, cond_ref, _ = _numpy_reference(J, float(fit.sigma) ** 2)
    np.testing.assert_allclose(float(fit.condition_number), cond_ref, rtol=1e-8)
    np.testing.assert_allclose(fit.covariance, cov_ref, rtol=1e-8)


def test_curve_fit_rank_deficiency_is_unidentifiable_for_any_threshold():
    # mu_inf and dmu are the same column when alpha is fixed at 0: rank 1 < 2
    law = jf.ExponentialDecay(mu_inf=0.2, dmu=0.1, alpha=0.0)
    with pytest.warns(jf.IdentifiabilityWarning, match="mu_inf"):
        f = jf.fit_friction(law, W, _data(2), fixed=("alpha",), cond_threshold=1e300)
    assert not bool(f.identifiable) and np.isinf(float(f.condition_number))
    assert set(f.indistinguishable) == {"mu_inf", "dmu"}


@pytest.mark.slow  # ~20 s: compiles the trajectory kernel
def test_trajectory_fit_uses_the_same_definition():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    y0 = jnp.array([float(osc.steady_state()) + 0.3, 0.0])
    ts = np.linspace(0.25, 5.0, 20)
    kw = dict(dt=0.02, switch="smooth", eps=1e-3)
    xi = np.asarray(jf.simulate(osc, y0, 5.0, saveat=jf.SaveAt(ts=ts), **kw).ys[:, 0])
    xi = xi + 0.002 * np.random.default_rng(3).standard_normal(ts.shape)
    osc0 = osc.replace(mu_inf=0.24, alpha=3.4)
    params = ("mu_inf", "alpha")
    f = jf.fit_trajectory(osc0, ts, xi, y0=y0, params=params, max_steps=30, **kw)
    assert bool(f.success) and bool(f.identifiable)

    # independent Jacobian: central differences of the simulated positions
    def positions(theta):
        o = osc.replace(**dict(zip(params, theta)))
        return np.asarray(jf.simulate(o, y0, 5.0, saveat=jf.SaveAt(ts=ts), **kw).ys[:, 0])

    theta = np.asarray(f.values)
    cols = []
    for j in range(2):
        h = 1e-5 * max(abs(theta[j]), 1.0)
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        cols.append((positions(tp) - positions(tm)) / (2 * h))
    J = np.column_stack(cols)
    cov_ref, cond_ref, _ = _numpy_reference(J, float(f.sigma) ** 2)
    np.testing.assert_allclose(float(f.condition_number), cond_ref, rtol=1e-4)
    np.testing.assert_allclose(f.covariance, cov_ref, rtol=1e-4)
    assert json.loads(json.dumps(f.to_dict()))["result"] == "successful"
    assert "f64[" not in repr(f) and isinstance(f.summary(), str)
    # the threshold on the same condition number decides as in the curve fit
    g = jf.fit_trajectory(
        osc0,
        ts,
        xi,
        y0=y0,
        params=params,
        max_steps=30,
        cond_threshold=0.5 * cond_ref,
        warn=False,
        **kw,
    )
    assert not bool(g.identifiable) and set(g.indistinguishable) <= set(params)


def test_fit_trajectory_rejects_empty_or_repeated_params():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    ts = np.linspace(0.1, 1.0, 10)
    with pytest.raises(ValueError, match="params: give at least one"):
        jf.fit_trajectory(osc, ts, np.zeros(10), params=())
    with pytest.raises(ValueError, match="params: each parameter may appear only once"):
        jf.fit_trajectory(osc, ts, np.zeros(10), params=("D", "D"))
    with pytest.raises(ValueError, match="bounds: unknown"):
        jf.fit_trajectory(osc, ts, np.zeros(10), bounds={"beta": (0, 1)})


# --------------------------------------------------------------------------- structure
def test_fit_package_has_no_function_level_imports():
    # the package's own modules are imported at the top of each file, never lazily
    for path in pathlib.Path(jf._fit.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                inner = [n for n in ast.walk(node) if isinstance(n, ast.Import | ast.ImportFrom)]
                assert not inner, f"{path.name}: import inside {node.name}()"


def test_student_t_quantile_importable_without_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q = student_t_quantile(0.975, 10.0)
    # reference: scipy.stats.t.ppf(0.975, 10)
    np.testing.assert_allclose(float(q), 2.228138851986274, rtol=1e-10)
