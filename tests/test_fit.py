"""Tests of jaxfric._fit: fitting friction laws to data, uncertainties, consequences, CSV, CLI.

References nobody tuned: scipy.optimize.curve_fit (values and covariance), scipy.stats.t,
closed forms of the Hopf border / cubic coefficient, binomial coverage statistics, and the
spread of refits to fresh noise.
"""

import math
import warnings

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import optimize, stats

import jaxfric as jf
from jaxfric._fit._statistics import student_t_quantile


TRUE = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)  # the paper's Fig. 5 fit (m/s)
W = np.linspace(0.0, 3.0, 40)
SIGMA = 0.005


def _curve_fit(f, x, y, **kw):
    """scipy's curve_fit (MINPACK lmdif) with tight tolerances: the reference optimum."""
    return optimize.curve_fit(f, x, y, ftol=1e-14, xtol=1e-14, gtol=1e-14, maxfev=100000, **kw)


def _exp(x, a, b, c):
    return a + b * np.exp(-c * x)


def _data(seed, sigma=SIGMA, law=TRUE, w=W):
    rng = np.random.default_rng(seed)
    return np.asarray(law(w)) + sigma * rng.standard_normal(w.shape)


# --------------------------------------------------------------------------- Student t
def test_student_t_quantile_matches_scipy():
    p = np.array([0.975, 0.995, 0.9, 0.6, 0.025, 0.3, 0.5])
    for df in (1.0, 2.0, 3.5, 7.0, 37.0, 1000.0):
        got = np.asarray(student_t_quantile(p, df))
        np.testing.assert_allclose(got, stats.t.ppf(p, df), rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- recovery and scipy
def test_exponential_recovery_and_curve_fit_agreement():
    mu = _data(1)
    fit = jf.fit_friction("exponential", W, mu)
    assert bool(fit.success) and fit.result_name == "successful"
    assert fit.names == ("mu_inf", "dmu", "alpha")
    truth = np.array([0.25, 0.15, 2.0])
    z = (np.asarray(fit.values) - truth) / np.asarray(fit.stderr)
    assert np.all(np.abs(z) < 4)
    popt, pcov = _curve_fit(_exp, W, mu, p0=[0.2, 0.1, 1.0])
    np.testing.assert_allclose(fit.values, popt, rtol=1e-7)
    np.testing.assert_allclose(fit.covariance, pcov, rtol=1e-5)
    # t intervals: value +- t_{0.975, n-p} se
    tq = stats.t.ppf(0.975, len(W) - 3)
    np.testing.assert_allclose(
        fit.ci95,
        np.stack([popt - tq * np.sqrt(np.diag(pcov)), popt + tq * np.sqrt(np.diag(pcov))], -1),
        rtol=1e-5,
    )
    # residuals, R^2, AIC and BIC from their definitions
    res = _exp(W, *np.asarray(fit.values)) - mu
    np.testing.assert_allclose(fit.residuals, res, atol=1e-9)
    rss = np.sum(res**2)
    n, k = len(W), 4
    np.testing.assert_allclose(fit.r_squared, 1 - rss / np.sum((mu - mu.mean()) ** 2), rtol=1e-9)
    m2ll = n * np.log(2 * np.pi * rss / n) + n
    np.testing.assert_allclose(fit.aic, m2ll + 2 * k, rtol=1e-9)
    np.testing.assert_allclose(fit.bic, m2ll + k * np.log(n), rtol=1e-9)
    assert isinstance(fit.law, jf.ExponentialDecay)
    assert "alpha" in fit.summary()


@pytest.mark.parametrize(
    "name, law, p0",
    [
        ("rational", jf.RationalDecay(0.25, 0.15, 2.0), [0.2, 0.1, 1.0]),
        ("popp-stelter", jf.PoppStelter(0.4, 0.15, 2.0), [0.35, 0.1, 1.5]),
    ],
)
def test_other_laws_match_curve_fit(name, law, p0):
    mu = _data(2, law=law)
    fit = jf.fit_friction(name, W, mu)
    f = lambda x, *th: np.asarray(law.replace(**dict(zip(law.parameter_names, th)))(x))
    popt, pcov = _curve_fit(f, W, mu, p0=p0)
    np.testing.assert_allclose(fit.values, popt, rtol=1e-6)
    np.testing.assert_allclose(fit.covariance, pcov, rtol=1e-4)


def test_cubic_fit_is_linear_least_squares():
    mu = _data(3)
    fit = jf.fit_friction(jf.Cubic(0.3, 0.0, 0.0, 0.0), W, mu)  # zero start: scales default
    c = np.polyfit(W, mu, 3)
    np.testing.assert_allclose(fit.values, c[::-1], rtol=1e-8, atol=1e-10)
    V = np.vander(W, 4, increasing=True)
    s2 = np.sum((V @ c[::-1] - mu) ** 2) / (len(W) - 4)
    np.testing.assert_allclose(fit.covariance, s2 * np.linalg.inv(V.T @ V), rtol=1e-6)


def test_weights_and_absolute_weights_match_curve_fit_sigma():
    rng = np.random.default_rng(4)
    sig = 0.002 + 0.006 * rng.random(W.shape)
    mu = np.asarray(TRUE(W)) + sig * rng.standard_normal(W.shape)
    for absolute in (False, True):
        fit = jf.fit_friction("exponential", W, mu, weights=1 / sig**2, absolute_weights=absolute)
        popt, pcov = _curve_fit(_exp, W, mu, p0=[0.2, 0.1, 1.0], sigma=sig, absolute_sigma=absolute)
        np.testing.assert_allclose(fit.values, popt, rtol=1e-7)
        np.testing.assert_allclose(fit.covariance, pcov, rtol=1e-5)


def test_fixed_parameters():
    mu = _data(5)
    fit = jf.fit_friction(TRUE.replace(mu_inf=0.1), W, mu, fixed=("alpha",))
    assert fit.names == ("mu_inf", "dmu") and fit.fixed == ("alpha",)
    assert float(fit.law.alpha) == 2.0
    popt, pcov = _curve_fit(lambda x, a, b: _exp(x, a, b, 2.0), W, mu, p0=[0.1, 0.1])
    np.testing.assert_allclose(fit.values, popt, rtol=1e-7)
    np.testing.assert_allclose(fit.covariance, pcov, rtol=1e-5)


def test_bounds_hold_by_reparameterisation():
    mu = _data(6)
    # the optimum sits on the bound (at infinity in the unconstrained variable): the optimiser
    # stops at max_steps, reported in .result (throw=False: no warning for it)
    fit = jf.fit_friction(TRUE.replace(alpha=3.0), W, mu, bounds={"alpha": (2.5, 5.0)}, throw=False)
    assert fit.result == jf.FIT_RESULTS.nonlinear_max_steps_reached
    a = float(fit.law.alpha)
    assert 2.5 <= a <= 5.0 and a < 2.52  # pushed to the lower bound (truth is 2.0)
    fit = jf.fit_friction(TRUE, W, mu, bounds={"mu_inf": (None, 0.2)}, throw=False)
    assert float(fit.law.mu_inf) <= 0.2
    # the unconstrained optimum is inside loose bounds: same answer as no bounds
    f0 = jf.fit_friction(TRUE, W, mu)
    f1 = jf.fit_friction(TRUE, W, mu, bounds={"alpha": (0.5, 10.0), "dmu": (0.0, None)})
    np.testing.assert_allclose(f0.values, f1.values, rtol=1e-7)


def test_multistart_escapes_a_bad_start():
    # Popp-Stelter from a start on the wrong side of the minimum
    law = jf.PoppStelter(0.4, 0.15, 2.0)
    mu = _data(7, law=law)
    start = jf.PoppStelter(0.4, -0.05, 8.0)
    fit = jf.fit_friction(start, W, mu)
    popt, _ = _curve_fit(
        lambda x, a, b, c: np.asarray(jf.PoppStelter(a, b, c)(x)), W, mu, p0=[0.4, 0.15, 2.0]
    )
    np.testing.assert_allclose(fit.values, popt, rtol=1e-6)
    assert np.asarray(fit.start_losses).shape == (8,)
    assert float(fit.rss) <= float(np.min(fit.start_losses)) * (1 + 1e-12)
    # explicit starting values (8 of them: the same compiled fit is reused)
    xs = np.array([[0.4, 0.1, 1.5], [0.3, 0.2, 3.0]] * 4)
    fit2 = jf.fit_friction(start, W, mu, starts=xs)
    np.testing.assert_allclose(fit2.values, popt, rtol=1e-6)


def test_float32_dtype_kept():
    mu64 = _data(8)
    mu = mu64.astype(np.float32)
    fit = jf.fit_friction("exponential", W.astype(np.float32), mu)
    assert fit.values.dtype == jnp.float32 and fit.covariance.dtype == jnp.float32
    # the float32 optimum is the float64 one (scipy curve_fit on the same rounded data) to a
    # small fraction of its standard error, and so are the standard errors
    popt, pcov = _curve_fit(
        _exp, W.astype(np.float32).astype(float), mu.astype(float), p0=[0.25, 0.15, 2.0]
    )
    se = np.sqrt(np.diag(pcov))
    np.testing.assert_array_less(np.abs(np.asarray(fit.values, float) - popt), 0.02 * se)
    np.testing.assert_allclose(np.asarray(fit.stderr, float), se, rtol=1e-3)


# --------------------------------------------------------------------------- initial guesses
def test_initial_guess_exponential_close_and_fit_from_it_recovers_truth():
    mu = np.asarray(TRUE(W))
    g = jf.initial_guess("exponential", W, mu)
    assert isinstance(g, jf.ExponentialDecay)
    assert abs(float(g.mu_inf) - 0.25) < 0.01
    assert abs(float(g.dmu) - 0.15) < 0.05
    assert 1.0 < float(g.alpha) < 3.0
    # without data near w = 0 the guess is rougher; from either, the fit reaches the truth
    for w in (W, np.linspace(0.5, 3.0, 30)):
        mu = np.asarray(TRUE(w))
        fit = jf.fit_friction(jf.initial_guess("exponential", w, mu), w, mu)
        np.testing.assert_allclose(np.asarray(fit.values), [0.25, 0.15, 2.0], rtol=1e-7)


def test_initial_guess_cubic_is_the_least_squares_polynomial():
    k = dict(mu0=0.4, k1=-0.3, k2=0.05, k3=0.02)
    mu = np.asarray(jf.Cubic(**k)(W))
    g = jf.initial_guess(jf.Cubic, W, mu)
    for name, v in k.items():
        assert float(getattr(g, name)) == pytest.approx(v, abs=1e-10)


def test_initial_guess_popp_stelter_and_stribeck_levels():
    ps = jf.PoppStelter(mu0=0.4, dmu=0.15, vm=1.2)
    g = jf.initial_guess("popp-stelter", W, np.asarray(ps(W)))
    assert abs(float(g.vm) - 1.2) <= W[1] - W[0]  # the measured minimum, to grid resolution
    fit = jf.fit_friction(g, W, np.asarray(ps(W)))
    np.testing.assert_allclose(np.asarray(fit.values), [0.4, 0.15, 1.2], rtol=1e-6)
    st = jf.Stribeck(mu_c=0.25, mu_s=0.4, v_s=0.4, delta=1.0, viscous=0.01)
    mu = np.asarray(st(W))
    g = jf.initial_guess("stribeck", W, mu)
    assert float(g.mu_c) == pytest.approx(mu.min()) and abs(float(g.mu_s) - 0.4) < 0.05
    assert float(g.viscous) == pytest.approx(0.01, abs=2e-3)


def test_initial_guess_without_heuristic_names_itself():
    with pytest.raises(ValueError, match="initial_guess"):
        jf.initial_guess(jf.Tabulated, W, np.asarray(TRUE(W)))


# --------------------------------------------------------------------------- coverage
def test_coverage_of_95_percent_intervals_over_200_seeds():
    n_seeds = 200
    rng = np.random.default_rng(2024)
    mus = np.asarray(TRUE(W)) + SIGMA * rng.standard_normal((n_seeds, len(W)))
    fits = jf.fit_friction(
        "exponential",
        W,
        mus,
    )  # one batched (vmapped) call
    assert np.all(np.asarray(fits.success))
    truth = np.array([0.25, 0.15, 2.0])
    ci = np.asarray(fits.ci95)
    covered = (ci[..., 0] <= truth) & (truth <= ci[..., 1])  # (n_seeds, 3)
    rate = covered.mean(axis=0)
    # binomial(200, 0.95): sd = 0.0154; accept +- 3 sd (the asymptotic intervals are
    # nearly exact at this noise level)
    sd = math.sqrt(0.95 * 0.05 / n_seeds)
    assert np.all(np.abs(rate - 0.95) < 3 * sd), rate
    # batched == looped
    for i in (0, 17):
        one = jf.fit_friction("exponential", W, mus[i])
        np.testing.assert_allclose(fits.values[i], one.values, rtol=1e-9)
        np.testing.assert_allclose(fits.covariance[i], one.covariance, rtol=1e-7)


# --------------------------------------------------------------------------- identifiability
def test_unidentifiable_cubic_on_short_range_warns_naming_parameters():
    w = np.linspace(0.5, 0.52, 40)
    mu = _data(9, sigma=1e-4, w=w)
    with pytest.warns(jf.IdentifiabilityWarning) as rec:
        fit = jf.fit_friction("cubic", w, mu)
    msg = str(rec[0].message)
    for name in ("mu0", "k1", "k2", "k3"):
        assert name in msg
    assert "cannot be told apart" in msg and "corr(" in msg
    assert not bool(fit.identifiable) and float(fit.condition_number) > 1e4
    assert set(fit.indistinguishable) == {"mu0", "k1", "k2", "k3"}
    # the same law over a wide range is fine (no warning: filterwarnings = error)
    fit = jf.fit_friction("cubic", W, _data(9))
    assert bool(fit.identifiable)


def test_rank_deficient_names_the_degenerate_pair():
    # all points at one speed: mu_inf and dmu enter only as mu_inf + dmu exp(-alpha w)
    w = np.full(40, 0.7)
    mu = 0.3 + 1e-3 * np.random.default_rng(0).standard_normal(40)
    with pytest.warns(jf.IdentifiabilityWarning, match="mu_inf, dmu cannot be told apart"):
        fit = jf.fit_friction(TRUE, w, mu, fixed=("alpha",))
    assert not bool(fit.identifiable)
    assert not np.all(np.isfinite(np.asarray(fit.stderr)))
    assert fit.indistinguishable == ("mu_inf", "dmu") or fit.indistinguishable == ("dmu", "mu_inf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jf.fit_friction(TRUE, w, mu, fixed=("alpha",), warn=False)


# --------------------------------------------------------------------------- comparison
def test_compare_laws_ranks_the_true_law_first():
    mu = _data(10, sigma=0.002)
    cmp = jf.compare_laws(["rational", "exponential", "popp-stelter"], W, mu)
    assert isinstance(cmp.best.law, jf.ExponentialDecay)
    assert np.all(np.diff(cmp.scores) >= 0)
    np.testing.assert_allclose(cmp.weights.sum(), 1.0)
    assert cmp.delta[0] == 0.0
    table = cmp.table()
    assert "ExponentialDecay" in table.splitlines()[1] and "PoppStelter" in table
    cmp_b = jf.compare_laws(["rational", "exponential"], W, mu, criterion="bic")
    assert isinstance(cmp_b.best.law, jf.ExponentialDecay)
    with pytest.raises(ValueError, match="criterion"):
        jf.compare_laws(["exponential"], W, mu, criterion="r2")


# --------------------------------------------------------------------------- consequences
OSC_PHYS = dict(m=1.0, c=25e6, d=400.0, N=9000.0, v0=1.0)  # the paper's example at D = 0.04


def _border_closed_form(mu_inf, dmu, a):
    """D* = -mu~'(V0)/2 for the physical exponential law, dimensionless: the paper's
    gamma alpha / 2 with alpha = a omega0 L, gamma = dmu exp(-a v0)."""
    omega0 = math.sqrt(OSC_PHYS["c"] / OSC_PHYS["m"])
    L = OSC_PHYS["N"] / OSC_PHYS["c"]
    return dmu * np.exp(-a * OSC_PHYS["v0"]) * a * omega0 * L / 2


def test_consequences_closed_form_at_the_paper_example():
    fit = jf.fit_friction("exponential", W, np.asarray(TRUE(W)) + 1e-6 * np.sin(7 * W))
    cons = jf.stability_consequences(fit, averaging_check=False, **OSC_PHYS)
    np.testing.assert_allclose(cons.hopf_border.value, 0.03654, rtol=2e-4)  # THEORY.md 5
    np.testing.assert_allclose(
        cons.hopf_border.value, _border_closed_form(0.25, 0.15, 2.0), rtol=1e-4
    )
    # g3 = -mu'''(V0)/16 = dmu alpha^3 exp(-alpha V0)/16 > 0: subcritical (eq. 22)
    alpha, V0 = 2.0 * 5000 * 3.6e-4, 1.0 / 1.8
    np.testing.assert_allclose(
        cons.cubic_coefficient.value, 0.15 * alpha**3 * np.exp(-alpha * V0) / 16, rtol=1e-4
    )
    assert cons.hopf_type == "subcritical"
    np.testing.assert_allclose(
        cons.physical_hopf_damping.value, 2 * 5000 * cons.hopf_border.value, rtol=1e-10
    )
    assert float(cons.prob_stable) == 1.0  # D = 0.04 is far above a border known to 1e-6


def test_consequences_cubic_law_dimensionless_and_type_probability():
    # a dimensionless cubic law; D* = -(k1 + 2 k2 V0 + 3 k3 V0^2)/2, g3 = -6 k3 / 16 (eq. 34)
    law = jf.Cubic(mu0=0.4, k1=-0.08, k2=0.02, k3=0.004)
    w = np.linspace(0.0, 1.5, 40)
    mu = _data(11, sigma=0.004, law=law, w=w)
    fit = jf.fit_friction("cubic", w, mu)
    osc = jf.BeltOscillator(D=0.03, V0=0.5, law=fit.law)
    cons = jf.stability_consequences(osc=osc, fit=fit, n_samples=20000, averaging_check=False)
    mu0, k1, k2, k3 = np.asarray(fit.values)
    np.testing.assert_allclose(cons.hopf_border.value, -(k1 + k2 + 0.75 * k3) / 2, rtol=1e-10)
    np.testing.assert_allclose(cons.cubic_coefficient.value, -6 * k3 / 16, rtol=1e-10)
    # delta method is exact for these linear functions of theta
    cov = np.asarray(fit.covariance)
    g = np.array([0, -0.5, -0.5, -0.375])
    np.testing.assert_allclose(cons.hopf_border.stderr, np.sqrt(g @ cov @ g), rtol=1e-10)
    np.testing.assert_allclose(
        cons.cubic_coefficient.stderr, 0.375 * np.sqrt(cov[3, 3]), rtol=1e-10
    )
    # the type is uncertain here; the sampled probability matches Phi(g3/se) (exact, linear)
    p_sub = float(cons.prob_subcritical)
    assert 0.02 < p_sub < 0.98, p_sub
    se_p = math.sqrt(p_sub * (1 - p_sub) / 20000)
    assert abs(p_sub - float(cons.prob_subcritical_delta)) < 4 * se_p + 1e-3
    np.testing.assert_allclose(p_sub + float(cons.prob_supercritical), 1.0)
    assert cons.physical_slope is None
    # sampled interval agrees with the delta interval (normal, linear)
    np.testing.assert_allclose(cons.hopf_border.sample_std, cons.hopf_border.stderr, rtol=0.03)


def test_hopf_border_interval_agrees_with_refits_to_fresh_noise():
    mu = _data(12)
    fit = jf.fit_friction("exponential", W, mu)
    cons = jf.stability_consequences(fit, n_samples=4000, averaging_check=False, **OSC_PHYS)
    # refit 300 fresh noisy data sets from the fitted law (parametric bootstrap), batched
    rng = np.random.default_rng(99)
    boot = np.asarray(fit.law(W)) + float(fit.sigma) * rng.standard_normal((200, len(W)))
    refits = jf.fit_friction(fit.law, W, boot)
    v = np.asarray(refits.values)
    borders = _border_closed_form(v[:, 0], v[:, 1], v[:, 2])
    spread = np.std(borders, ddof=1)
    # std of a 200-sample std is ~5 %; allow 15 % (the delta method is first order)
    np.testing.assert_allclose(cons.hopf_border.stderr, spread, rtol=0.15)
    np.testing.assert_allclose(cons.hopf_border.sample_std, spread, rtol=0.15)
    lo, hi = np.quantile(borders, [0.025, 0.975])
    np.testing.assert_allclose(np.asarray(cons.hopf_border.ci95), [lo, hi], atol=0.3 * spread)
    np.testing.assert_allclose(
        np.asarray(cons.hopf_border.sample_ci95), [lo, hi], atol=0.3 * spread
    )


def test_consequences_agree_with_averaging_module():
    fit = jf.fit_friction("exponential", W, _data(13))
    osc = jf.BeltOscillator.paper_example(D=0.04)
    cons = jf.stability_consequences(fit, osc, n_samples=200)
    assert cons.averaging_hopf_type == cons.hopf_type == "subcritical"
    np.testing.assert_allclose(cons.averaging_hopf_border, cons.hopf_border.value, rtol=1e-8)
    np.testing.assert_allclose(
        cons.averaging_cubic_coefficient, cons.cubic_coefficient.value, rtol=1e-6
    )
    assert "Hopf border" in cons.summary()


def test_consequences_bad_input():
    fit = jf.fit_friction("exponential", W, _data(14))
    with pytest.raises(ValueError, match="m, c, d, N, v0"):
        jf.stability_consequences(fit, m=1.0)
    with pytest.raises(ValueError, match="law_units"):
        jf.stability_consequences(
            fit, jf.BeltOscillator(D=0.03, V0=0.5, law=fit.law), law_units="physical"
        )


# --------------------------------------------------------------------------- bad input
def test_fit_friction_bad_input():
    mu = _data(15)
    with pytest.raises(ValueError, match="w must be >= 0"):
        jf.fit_friction("exponential", W - 0.1, mu)
    with pytest.raises(ValueError, match="mu must be finite"):
        jf.fit_friction("exponential", W, np.where(W > 1, np.nan, mu))
    with pytest.raises(ValueError, match="shape"):
        jf.fit_friction("exponential", W, mu[:-1])
    with pytest.raises(ValueError, match="more data points than free parameters"):
        jf.fit_friction("exponential", W[:3], mu[:3])
    with pytest.raises(ValueError, match="fixed: unknown"):
        jf.fit_friction("exponential", W, mu, fixed=("beta",))
    with pytest.raises(ValueError, match="bounds: unknown"):
        jf.fit_friction("exponential", W, mu, bounds={"beta": (0, 1)})
    with pytest.raises(ValueError, match="unknown friction law"):
        jf.fit_friction("coulomb", W, mu)
    with pytest.raises(ValueError, match="Tabulated"):
        jf.fit_friction(jf.Tabulated(W, mu), W, mu)
    with pytest.raises(ValueError, match="weights"):
        jf.fit_friction("exponential", W, mu, weights=-np.ones_like(W))


# --------------------------------------------------------------------------- CSV
def _write(tmp_path, text, name="data.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def _csv_text(w, mu, header="v [mm/s],mu", factor=1e3):
    return header + "\n" + "".join(f"{a * factor:.6f},{b:.8f}\n" for a, b in zip(w, mu))


def test_load_csv_units_and_columns(tmp_path):
    mu = _data(16)
    path = _write(tmp_path, "# measured on the rig\n" + _csv_text(W, mu))
    w2, mu2 = jf.load_friction_csv(path)
    np.testing.assert_allclose(w2, W, atol=1e-9)
    np.testing.assert_allclose(mu2, mu, atol=1e-8)
    path = _write(tmp_path, _csv_text(W, mu, "T;speed (m/s);cof", 1.0).replace(",", ";"), "b.csv")
    # 3 columns with semicolons: rewrite with a leading temperature column
    lines = ["T;speed (m/s);cof"] + [f"20;{a};{b}" for a, b in zip(W, mu)]
    path = _write(tmp_path, "\n".join(lines) + "\n", "b.csv")
    w3, _ = jf.load_friction_csv(path)
    np.testing.assert_allclose(w3, W)
    path = _write(tmp_path, _csv_text(W, mu, "vel,friction", 1e3), "c.csv")
    w4, _ = jf.load_friction_csv(path, w_column="vel", mu_column="friction", units="mm/s")
    np.testing.assert_allclose(w4, W, atol=1e-9)


@pytest.mark.parametrize(
    "text, kwargs, match",
    [
        ("v [mm/s],temp\n1,2\n2,3\n", {}, "no friction coefficient column"),
        ("x [mm/s],mu\n1,0.3\n2,0.3\n", {}, "no velocity column"),
        ("v [mm/s],mu\n1,0.3\n2,0.3\n", {"w_column": "speed"}, "no column 'speed'"),
        ("v [mm/s],mu\n1,0.3\n2,abc\n", {}, "line 3: non-numeric value 'abc'"),
        ("v [mm/s],mu\n1,0.3\nnan,0.2\n", {}, "line 3: non-finite value"),
        ("v [mm/s],mu\n1,0.3\n2,inf\n", {}, "non-finite value 'inf'"),
        ("v [mm/s],mu\n1,0.3\n-2,0.2\n", {}, "line 3: negative speed"),
        ("v,mu\n1,0.3\n2,0.2\n", {}, "speed unit is not stated"),
        ("v [km/h],mu\n1,0.3\n2,0.2\n", {}, "unknown speed unit"),
        ("v [mm/s],mu\n1,0.3\n2,0.2\n", {"units": "m/s"}, "states mm/s but units="),
        ("v,mu\n1,0.3\n2,0.2\n", {"units": "inch/s"}, "units must be"),
        ("v [mm/s],mu\n1,0.3\n", {}, "at least 2 data rows"),
        ("v [mm/s],mu\n1,0.3\n2\n", {}, "line 3: expected 2 columns"),
        ("", {}, "empty"),
    ],
)
def test_load_csv_errors(tmp_path, text, kwargs, match):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=match):
        jf.load_friction_csv(path, **kwargs)


def test_load_csv_missing_file(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        jf.load_friction_csv(tmp_path / "nope.csv")


# --------------------------------------------------------------------------- CLI and figure
def test_cli_fit_prints_intervals_and_writes_figure(tmp_path, capsys):
    from jaxfric.cli import main

    csv_path = _write(tmp_path, _csv_text(W, _data(17)))
    fig = tmp_path / "out" / "fit.png"
    rc = main(["fit", csv_path, "--law", "exponential", "--figure", str(fig)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert fig.exists() and fig.stat().st_size > 1000
    assert "95 % interval" in out and "alpha" in out and "R^2" in out and "AIC" in out


def test_cli_fit_with_oscillator_and_comparison(tmp_path, capsys):
    from jaxfric.cli import main

    csv_path = _write(tmp_path, _csv_text(W, _data(18)))
    args = [
        "fit",
        csv_path,
        "--compare",
        "rational",
        "--no-figure",
        "--draws",
        "200",
        "--out",
        str(tmp_path / "out"),
    ]
    for k, v in OSC_PHYS.items():
        args += [f"--{k}", str(v)]
    rc = main(args)
    out = capsys.readouterr().out
    assert rc == 0
    assert "Model comparison" in out and "Hopf border" in out and "subcritical" in out
    assert not list(tmp_path.glob("*.png"))


def test_cli_writes_nothing_for_a_failed_fit_or_bad_csv(tmp_path, capsys, monkeypatch):
    from jaxfric.cli import main

    monkeypatch.chdir(tmp_path)
    csv_path = _write(tmp_path, _csv_text(W, _data(19)))
    rc = main(["fit", csv_path, "--max-steps", "1", "--starts", "1"])
    err = capsys.readouterr().err
    assert rc == 1 and "the fit failed" in err and "nothing written" in err
    assert not list(tmp_path.glob("*.png"))
    bad = _write(tmp_path, "v [mm/s],mu\n1,0.3\n2,x\n", "bad.csv")
    rc = main(["fit", bad])
    assert rc == 2 and "non-numeric" in capsys.readouterr().err
    few = _write(tmp_path, "v [mm/s],mu\n1,0.3\n2,0.25\n3,0.2\n", "few.csv")
    rc = main(["fit", few, "--law", "exponential"])
    assert rc == 2 and "more data points than free parameters" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.png"))


def test_fit_figure_and_band():
    from jaxfric import plot as jplot

    mu = _data(20)
    fit = jf.fit_friction("exponential", W, mu)
    m, lo, hi = (np.asarray(a) for a in fit.predict(W))
    assert np.all(lo < m) and np.all(m < hi)
    # band half-width = t * sqrt(g^T C g), g by finite differences of the closed form
    th = np.asarray(fit.values)
    eps = 1e-7
    g = np.stack(
        [(_exp(W, *(th + eps * e)) - _exp(W, *(th - eps * e))) / (2 * eps) for e in np.eye(3)], -1
    )
    se = np.sqrt(np.einsum("ni,ij,nj->n", g, np.asarray(fit.covariance), g))
    np.testing.assert_allclose(hi - m, stats.t.ppf(0.975, 37) * se, rtol=1e-5)
    fig, _ = jplot.fit_figure(fit, W, mu)
    assert len(fig.axes) == 2
    import matplotlib.pyplot as plt

    plt.close(fig)


# --------------------------------------------------------------------------- trajectories
def _recording(osc, y0, t1, n, noise, seed, **kw):
    ts = jnp.linspace(t1 / n, t1, n)
    sol = jf.simulate(osc, jnp.asarray(y0), t1, saveat=jf.SaveAt(ts=ts), **kw)
    rng = np.random.default_rng(seed)
    xi = np.asarray(sol.ys[:, 0]) + noise * rng.standard_normal(n)
    return ts, xi, sol


@pytest.mark.slow
def test_trajectory_fit_smooth_switch_short_recording():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    y0 = jnp.array([float(osc.steady_state()) + 0.3, 0.0])
    ts, xi, _ = _recording(osc, y0, 8.0, 60, 0.002, 0, dt=0.02, switch="smooth", eps=1e-3)
    osc0 = osc.replace(mu_inf=0.23, dmu=0.17, alpha=3.0)
    fit = jf.fit_trajectory(osc0, ts, xi, y0=y0, switch="smooth", eps=1e-3, dt=0.02)
    assert bool(fit.result == jf.FIT_RESULTS.successful)
    truth = np.array([0.25, 0.15, 3.6])
    ci = np.asarray(fit.ci95)
    assert np.all((ci[:, 0] <= truth) & (truth <= ci[:, 1])), (fit.values, ci)
    assert abs(float(fit.sigma) - 0.002) < 0.0006
    assert "mu_inf" in fit.summary()
    # with velocities observed as well (noise-free here: they only add information)
    sol_v = jf.simulate(osc, y0, 8.0, dt=0.02, switch="smooth", eps=1e-3, saveat=jf.SaveAt(ts=ts))
    v = np.asarray(sol_v.ys[:, 1]) + 0.002 * np.random.default_rng(5).standard_normal(len(ts))
    fit_v = jf.fit_trajectory(osc0, ts, xi, v=v, y0=y0, switch="smooth", eps=1e-3, dt=0.02)
    ci = np.asarray(fit_v.ci95)
    assert np.all((ci[:, 0] <= truth) & (truth <= ci[:, 1])), (fit_v.values, ci)
    assert np.all(np.asarray(fit_v.stderr) < np.asarray(fit.stderr))


@pytest.mark.slow
def test_trajectory_fit_exact_switch_stick_slip_recording():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    y0 = jnp.array([float(osc.steady_state()) + 0.8, 0.0])
    ts, xi, sol = _recording(osc, y0, 20.0, 150, 0.002, 1, dt=0.005, switch="exact")
    assert int(sol.n_sticks) >= 2  # a stick-slip recording
    osc0 = osc.replace(mu_inf=0.23, dmu=0.17, alpha=3.0, D=0.04)
    fit = jf.fit_trajectory(
        osc0, ts, xi, y0=y0, switch="exact", dt=0.02, params=("mu_inf", "dmu", "alpha", "D")
    )
    assert bool(fit.result == jf.FIT_RESULTS.successful)
    truth = np.array([0.25, 0.15, 3.6, 0.03])
    ci = np.asarray(fit.ci95)
    assert np.all((ci[:, 0] <= truth) & (truth <= ci[:, 1])), (fit.values, ci)


@pytest.mark.slow  # ~13 s: one compilation of the fit kernel
def test_trajectory_fit_second_fit_does_not_recompile(monkeypatch):
    # the optimiser + simulator kernel is traced once for fits that differ only in values:
    # the data, y0, the starting oscillator, the bounds (free vs interval) and eps
    import equinox as eqx

    import jaxfric._fit._trajectory as fitmod

    counted = eqx.debug.assert_max_traces(fitmod._trajectory_solve, max_traces=1)
    monkeypatch.setattr(fitmod, "_trajectory_kernel", eqx.filter_jit(counted))
    osc = jf.BeltOscillator.paper_example(D=0.03)
    ts = np.linspace(0.2, 2.0, 10)
    x_s = float(osc.steady_state())
    kw = dict(switch="smooth", dt=0.02, max_steps=2, params=("mu_inf",), warn=False, throw=False)
    fits = []
    for amp, start, bounds, eps in ((0.3, 0.23, None, 1e-3), (0.2, 0.27, {"mu_inf": (0, 1)}, 2e-3)):
        # slip oscillation about the steady state, near the linearised solution (the fit
        # quality does not matter here, only the tracing)
        xi = x_s + amp * np.cos(ts) * np.exp(-0.03 * ts)
        osc0 = osc.replace(mu_inf=start)
        fits.append(jf.fit_trajectory(osc0, ts, xi, y0=[xi[0], 0.0], bounds=bounds, eps=eps, **kw))
    assert eqx.debug.get_num_traces(counted) == 1
    v0, v1 = (np.asarray(f.values) for f in fits)
    assert np.all(np.isfinite(v0)) and np.all(np.isfinite(v1)) and not np.allclose(v0, v1)


def test_trajectory_fit_bad_input():
    osc = jf.BeltOscillator.paper_example(D=0.03)
    with pytest.raises(ValueError, match="params: unknown"):
        jf.fit_trajectory(osc, np.linspace(0.1, 1, 10), np.zeros(10), params=("beta",))
    with pytest.raises(ValueError, match="strictly increasing"):
        jf.fit_trajectory(osc, np.linspace(1, 0.1, 10), np.zeros(10))
    with pytest.raises(ValueError, match="same length"):
        jf.fit_trajectory(osc, np.linspace(0.1, 1, 10), np.zeros(9))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_trajectory_fit_exact_switch_on_finer_exact_data(seed):
    # data from the exact switch at a 10x finer step than the fit's, noise per seed: the fit
    # is not checked against its own discretisation
    osc = jf.BeltOscillator.paper_example(D=0.03)
    y0 = jnp.array([float(osc.steady_state()) + 0.8, 0.0])
    ts, xi, sol = _recording(osc, y0, 20.0, 150, 0.002, seed, dt=0.001, switch="exact")
    assert int(sol.n_sticks) >= 2
    osc0 = osc.replace(mu_inf=0.23, dmu=0.17, alpha=3.0)
    fit = jf.fit_trajectory(osc0, ts, xi, y0=y0, switch="exact", dt=0.01)
    assert bool(fit.result == jf.FIT_RESULTS.successful)
    truth = np.array([0.25, 0.15, 3.6])
    ci = np.asarray(fit.ci95)
    assert np.all((ci[:, 0] <= truth) & (truth <= ci[:, 1])), (fit.values, ci)
    assert abs(float(fit.sigma) - 0.002) < 0.0004
