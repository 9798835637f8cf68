r"""Fitting friction laws to measured data, with uncertainties and their consequences.

The public entry points:

- [`jaxfric.fit_friction`][]: nonlinear weighted least squares of a friction law to a measured
  curve $\mu(w_i)$ (as in the paper's Fig. 5a), by Levenberg-Marquardt (optimistix) on the
  law's parameters, with positivity and bounds imposed by reparameterisation and several
  starting points. Returns a [`jaxfric.FitResult`][] with covariance, standard errors, 95 %
  intervals (Student $t$), $R^2$, AIC/BIC and an identifiability diagnosis.
- [`jaxfric.compare_laws`][]: several laws fitted to the same data, ranked by AIC or BIC.
- [`jaxfric.stability_consequences`][]: for a fitted law and an oscillator, the friction slope
  $\mu'(V_0)$, the Hopf border $D^* = -\mu'(V_0)/2$ (eqs. (9), (22), (41)) and the cubic
  coefficient of the amplitude equation $g_3 = -\mu'''(V_0)/16$ (eq. (34) with
  $K_3 = \mu'''(V_0)/6$), each with a delta-method interval and a sampling check, and the
  probability of each Hopf type.
- [`jaxfric.fit_trajectory`][]: friction-law parameters (and optionally `D`) from a recorded
  time series, by differentiating through [`jaxfric.simulate`][].
- [`jaxfric.load_friction_csv`][]: read a measured curve from a CSV file with units.

Statistics follow the usual nonlinear-regression conventions (as `scipy.optimize.curve_fit`
with `absolute_sigma=False`): residuals $r_i = \sqrt{w_i}\,(\mu(w_i;\theta) - \mu_i)$,
$s^2 = \sum r_i^2 / (n - p)$, covariance $\Sigma = s^2 (J^T W J)^{-1}$ with the Jacobian
$J = \partial \mu(w_i;\theta)/\partial\theta$ taken by `jax.jacfwd` in the natural parameters,
and intervals $\hat\theta \pm t_{0.975,\,n-p}\,\sqrt{\Sigma_{jj}}$.
"""

from __future__ import annotations

import csv
import math
import os
import re
import warnings
from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from ._friction import (
    AbstractFrictionLaw,
    Cubic,
    ExponentialDecay,
    law_from_name,
    PoppStelter,
    RationalDecay,
    Stribeck,
    Tabulated,
)
from ._oscillator import check_state


__all__ = [
    "IdentifiabilityWarning",
    "FitResult",
    "fit_friction",
    "LawComparison",
    "compare_laws",
    "UncertainValue",
    "StabilityConsequences",
    "stability_consequences",
    "TrajectoryFit",
    "fit_trajectory",
    "load_friction_csv",
    "student_t_quantile",
    "initial_guess",
]


class IdentifiabilityWarning(UserWarning):
    """The data cannot tell some fitted parameters apart (rank-deficient or badly
    conditioned Jacobian). The message names the parameters."""


# Names of the optimistix result codes, indexed by their integer value.
_OPTX_RESULT_NAMES = tuple(
    name for name, _ in sorted(optx.RESULTS._name_to_item.items(), key=lambda kv: int(kv[1]._value))
)


def _result_name(code) -> str:
    code = int(np.asarray(code))
    return _OPTX_RESULT_NAMES[code] if 0 <= code < len(_OPTX_RESULT_NAMES) else f"code {code}"


# --------------------------------------------------------------------------- Student t
@jax.jit
def student_t_quantile(p: ArrayLike, df: ArrayLike) -> Array:
    r"""Quantile (inverse CDF) of Student's $t$ distribution with `df` degrees of freedom.

    Solves $F_\nu(t) = p$ with $1 - F_\nu(t) = \tfrac12 I_{\nu/(\nu+t^2)}(\nu/2, 1/2)$ for
    $t \ge 0$ (regularised incomplete beta function, `jax.scipy.special.betainc`) by bisection
    on $x = \nu/(\nu + t^2) \in (0, 1]$, then mirrors for $p < 1/2$. Jittable and vmappable;
    no scipy needed. Accurate to a few ulps of $x$ (about 1e-12 relative in $t$ in float64).

    **Arguments:**

    - `p`: probability in (0, 1).
    - `df`: degrees of freedom, > 0 (need not be an integer).

    **Returns:** the quantile $t_{p,\nu}$, broadcast over `p` and `df`.
    """
    p = jnp.asarray(p)
    df = jnp.asarray(df)
    dtype = jnp.result_type(p, df, float)
    p = p.astype(dtype)
    df = df.astype(dtype)
    p, df = jnp.broadcast_arrays(p, df)
    q = jnp.where(p < 0.5, p, 1.0 - p)  # upper tail of |t|: 1 - F(|t|) = q
    target = 2.0 * q  # I_x(df/2, 1/2) = 2 q, increasing in x

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        val = jax.scipy.special.betainc(0.5 * df, 0.5, mid)
        below = val < target
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo0 = jnp.zeros_like(df)
    hi0 = jnp.ones_like(df)
    # bisection on log-spaced x would help for extreme tails; 200 halvings suffice for float64
    lo, hi = jax.lax.fori_loop(0, 200, body, (lo0, hi0))
    x = 0.5 * (lo + hi)
    t = jnp.sqrt(df * (1.0 - x) / x)
    t = jnp.where(p < 0.5, -t, t)
    return jnp.where(p == 0.5, jnp.zeros_like(t), t)


# --------------------------------------------------------------------------- transforms
_KINDS = ("free", "lower", "upper", "interval")


def _softplus(u):
    return jax.nn.softplus(u)


def _softplus_inv(y):
    y = np.maximum(y, 1e-12)
    return np.where(y > 30.0, y, np.log(np.expm1(np.minimum(y, 30.0))))


def _to_natural(u, kinds, lo, hi, scale, ref):
    """Map the unconstrained vector `u` to natural parameter values.

    `kinds` may be a tuple of names (static) or an integer array of codes (0 free, 1 lower,
    2 upper, 3 interval; traced, so that one compiled fit serves every choice of bounds).
    All branches are evaluated with finite `lo`/`hi` (0 where absent), so gradients stay finite.
    """
    if isinstance(kinds, tuple):
        kinds = jnp.asarray([_KINDS.index(k) for k in kinds], dtype=jnp.int32)
    sp = scale * _softplus(u)
    return jnp.select(
        [kinds == 0, kinds == 1, kinds == 2],
        [ref + scale * u, lo + sp, hi - sp],
        lo + (hi - lo) * jax.nn.sigmoid(u),
    )


def _to_unconstrained(x, kinds, lo, hi, scale, ref):
    """Inverse of `_to_natural` (NumPy; starting values are nudged inside open bounds)."""
    u = np.zeros(len(kinds))
    for i, kind in enumerate(kinds):
        if kind == "free":
            u[i] = (x[i] - ref[i]) / scale[i]
        elif kind == "lower":
            u[i] = _softplus_inv(max((x[i] - lo[i]) / scale[i], 1e-3))
        elif kind == "upper":
            u[i] = _softplus_inv(max((hi[i] - x[i]) / scale[i], 1e-3))
        else:
            f = np.clip((x[i] - lo[i]) / (hi[i] - lo[i]), 1e-4, 1 - 1e-4)
            u[i] = np.log(f / (1 - f))
    return u


# Bounds every law needs for its constructor (or for physical sense); users may tighten them.
_DEFAULT_BOUNDS: dict[type, dict[str, tuple[float | None, float | None]]] = {
    ExponentialDecay: {"alpha": (0.0, None)},
    RationalDecay: {"alpha": (0.0, None)},
    PoppStelter: {"vm": (0.0, None)},
    Stribeck: {"v_s": (0.0, None), "delta": (0.0, None)},
    Cubic: {},
}


def _law_with(law: AbstractFrictionLaw, names: Sequence[str], theta) -> AbstractFrictionLaw:
    return law.replace(**{n: theta[i] for i, n in enumerate(names)})


# --------------------------------------------------------------------------- initial guesses
def initial_guess(law: str | type[AbstractFrictionLaw], w: ArrayLike, mu: ArrayLike):
    r"""A rough starting law of the given type for the data `(w, mu)` (heuristics).

    - exponential / rational: $\mu_\infty$ = smallest measured $\mu$ at the fast end,
      $\Delta\mu$ = first value minus it, $\alpha$ from the speed of the half drop;
    - cubic: the linear least-squares polynomial (then the fit is exact in one step);
    - Popp-Stelter: $v_m$ at the measured minimum; Stribeck: levels from the ends, $v_s$ from
      the half drop, $\delta = 1$, linear viscous term from the fast end.

    **Arguments:** `law`: a law class or a name accepted by [`jaxfric.law_from_name`][];
    `w`, `mu`: 1-D data.

    **Returns:** a friction law of that type.
    """
    cls = _law_class(law)
    w = np.asarray(w, dtype=float)
    mu = np.asarray(mu, dtype=float)
    order = np.argsort(w)
    w, mu = w[order], mu[order]
    n = len(w)
    k = max(1, n // 10)
    mu_lo_end = float(np.mean(mu[:k]))
    span = float(w[-1] - w[0]) if n > 1 else 1.0
    span = span if span > 0 else 1.0

    def half_drop_speed():
        top, bottom = mu_lo_end, float(np.min(mu))
        half = 0.5 * (top + bottom)
        below = np.nonzero(mu <= half)[0]
        wh = float(w[below[0]]) if below.size else w[-1]
        return max(wh, 0.05 * span, 1e-12)

    if cls in (ExponentialDecay, RationalDecay):
        mu_inf = float(np.min(mu[-k:]))
        # extrapolate the first value back to w = 0 roughly: use the first measured value
        dmu = mu_lo_end - mu_inf
        if abs(dmu) < 1e-12:
            dmu = 1e-3 * max(abs(mu_inf), 1e-3)
        wh = half_drop_speed()
        alpha = (np.log(2.0) if cls is ExponentialDecay else 1.0) / wh
        if w[0] > 0 and cls is ExponentialDecay:
            dmu = dmu * float(np.exp(alpha * w[0]))
        return cls(mu_inf=mu_inf, dmu=dmu, alpha=alpha)
    if cls is Cubic:
        deg = min(3, n - 1)
        c = np.polyfit(w, mu, deg) if n >= 2 else np.array([mu[0]])
        c = np.concatenate([np.zeros(3 - deg), c])
        return Cubic(mu0=c[3], k1=c[2], k2=c[1], k3=c[0])
    if cls is PoppStelter:
        i = int(np.argmin(mu))
        vm = float(w[i]) if 0 < i else float(w[-1])
        vm = max(vm, 0.05 * span, 1e-12)
        mu0 = mu_lo_end
        return PoppStelter(mu0=mu0, dmu=max(mu0 - float(mu[i]), 1e-6), vm=vm)
    if cls is Stribeck:
        mu_s = mu_lo_end
        mu_c = float(np.min(mu))
        tail = max(2, n // 4)
        slope = float(np.polyfit(w[-tail:], mu[-tail:], 1)[0]) if n >= 4 else 0.0
        viscous = max(slope, 0.0)
        return Stribeck(mu_c=mu_c, mu_s=mu_s, v_s=half_drop_speed(), delta=1.0, viscous=viscous)
    raise ValueError(f"initial_guess: no heuristic for {cls.__name__}; pass a starting law instead")


def _law_class(law) -> type[AbstractFrictionLaw]:
    if isinstance(law, str):
        return type(law_from_name(law, **_dummy_params(law)))
    if isinstance(law, type) and issubclass(law, AbstractFrictionLaw):
        return law
    if isinstance(law, AbstractFrictionLaw):
        return type(law)
    raise TypeError(f"law must be a friction law, a law class or a name, got {law!r}")


def _dummy_params(name: str) -> dict:
    key = name.lower().replace(" ", "")
    if key in ("exponential", "exponentialdecay", "rational", "rationaldecay"):
        return dict(mu_inf=0.2, dmu=0.1, alpha=1.0)
    if key == "cubic":
        return dict(mu0=0.3, k1=0.0, k2=0.0, k3=0.0)
    if key in ("popp-stelter", "poppstelter", "popp_stelter"):
        return dict(mu0=0.3, dmu=0.1, vm=1.0)
    if key == "stribeck":
        return dict(mu_c=0.2, mu_s=0.3, v_s=1.0)
    law_from_name(name)  # raises the standard error for an unknown name
    return {}


def _resolve_start(law, w, mu) -> AbstractFrictionLaw:
    if isinstance(law, AbstractFrictionLaw):
        return law
    return initial_guess(law, w, mu)


# --------------------------------------------------------------------------- result
class FitResult(eqx.Module):
    r"""The result of [`jaxfric.fit_friction`][].

    Array fields refer to the *free* (fitted) parameters, in the order of `names`; when several
    data sets were fitted at once (`mu` of shape `(..., n)`), every array field has those
    leading batch dimensions too.

    **Fields:**

    - `law`: the fitted law (fixed parameters kept at their starting values).
    - `names`: tuple of the fitted parameter names (static); `fixed`: names held fixed.
    - `values`: fitted values $\hat\theta$, shape `(p,)`.
    - `covariance`: $s^2 (J^T W J)^{-1}$, shape `(p, p)` (inf/nan where not identifiable).
    - `stderr`: standard errors $\sqrt{\Sigma_{jj}}$, `(p,)`.
    - `ci95`: 95 % intervals $\hat\theta \pm t_{0.975,n-p}\,\mathrm{se}$, `(p, 2)`.
    - `correlation`: correlation matrix `(p, p)`.
    - `residuals`: $\mu(w_i;\hat\theta) - \mu_i$ (unweighted), `(n,)`.
    - `rss`: weighted residual sum of squares; `sigma`: $s = \sqrt{\mathrm{rss}/(n-p)}$.
    - `dof`: $n - p$; `n_points`: $n$.
    - `r_squared`: weighted coefficient of determination $1 - \mathrm{rss}/\mathrm{tss}$.
    - `aic`, `bic`: Gaussian-likelihood criteria with $k = p + 1$ estimated parameters
      (the noise variance counts): $-2\ln L = n \ln(2\pi\,\mathrm{rss}/n) + n - \sum\ln w_i$,
      AIC $= -2\ln L + 2k$, BIC $= -2\ln L + k \ln n$.
    - `condition_number`: condition number of the column-normalised Jacobian.
    - `null_direction`: right singular vector of its smallest singular value, `(p,)`.
    - `identifiable`: `condition_number` below the threshold (bool).
    - `result`: optimistix result code of the best start (0 = success); `steps`: its number
      of Levenberg-Marquardt steps; `start_losses`: final rss of every start.
    """

    law: AbstractFrictionLaw
    names: tuple[str, ...] = eqx.field(static=True)
    fixed: tuple[str, ...] = eqx.field(static=True)
    values: Array
    covariance: Array
    stderr: Array
    ci95: Array
    correlation: Array
    residuals: Array
    rss: Array
    sigma: Array
    dof: Array
    n_points: Array
    r_squared: Array
    aic: Array
    bic: Array
    condition_number: Array
    null_direction: Array
    identifiable: Array
    result: Array
    steps: Array
    start_losses: Array

    @property
    def success(self) -> Array:
        """True where the optimiser reported success for the best start."""
        return self.result == 0

    @property
    def result_name(self) -> str:
        """Name of the optimistix result code (unbatched results only)."""
        return _result_name(self.result)

    @property
    def indistinguishable(self) -> tuple[str, ...]:
        """Names of the parameters the data cannot tell apart (empty when identifiable):
        the large components (>= 1/4 of the largest) of `null_direction`. Unbatched only."""
        if bool(self.identifiable):
            return ()
        v = np.abs(np.asarray(self.null_direction))
        return tuple(self.names[i] for i in np.argsort(-v) if v[i] >= 0.25 * v.max())

    def parameter(self, name: str) -> tuple[Array, Array, Array]:
        """`(value, stderr, ci95)` of one fitted parameter by name."""
        if name not in self.names:
            raise ValueError(f"parameter {name!r} was not fitted; fitted are {list(self.names)}")
        i = self.names.index(name)
        return self.values[..., i], self.stderr[..., i], self.ci95[..., i, :]

    def predict(self, w: ArrayLike, *, level: float = 0.95) -> tuple[Array, Array, Array]:
        r"""The fitted curve with a pointwise confidence band by the delta method.

        $\operatorname{se}(\hat\mu(w)) = \sqrt{g^T \Sigma g}$ with
        $g = \partial\mu(w;\theta)/\partial\theta$ (`jax.jacfwd`), band
        $\hat\mu \pm t_{(1+\mathrm{level})/2,\,n-p}\,\operatorname{se}$ (unbatched results).

        **Returns:** `(mu, lower, upper)`, each of the shape of `w`.
        """
        w = jnp.asarray(w, dtype=self.values.dtype)
        names, base = self.names, self.law

        def curve(theta):
            return _law_with(base, names, theta)(w)

        mu = base(w)
        if not names:
            return mu, mu, mu
        g = jax.jacfwd(curve)(self.values)  # (..., p)
        var = jnp.einsum("...i,ij,...j->...", g, self.covariance, g)
        se = jnp.sqrt(jnp.maximum(var, 0.0))
        tq = student_t_quantile(0.5 + level / 2, self.dof)
        return mu, mu - tq * se, mu + tq * se

    def summary(self) -> str:
        """A readable table of the fit (unbatched results)."""
        lines = [
            f"{type(self.law).__name__} fit: n = {int(self.n_points)}, p = {len(self.names)}, "
            f"optimiser: {self.result_name} after {int(self.steps)} steps"
        ]
        lines.append(f"  {'parameter':<10} {'value':>13} {'std. error':>12}   95 % interval")
        for i, n in enumerate(self.names):
            v, s = float(self.values[i]), float(self.stderr[i])
            lo, hi = (float(x) for x in self.ci95[i])
            lines.append(f"  {n:<10} {v:>13.6g} {s:>12.4g}   [{lo:.6g}, {hi:.6g}]")
        for n in self.fixed:
            lines.append(f"  {n:<10} {float(getattr(self.law, n)):>13.6g} {'(fixed)':>12}")
        lines.append(
            f"  R^2 = {float(self.r_squared):.6f}, s = {float(self.sigma):.4g}, "
            f"AIC = {float(self.aic):.4f}, BIC = {float(self.bic):.4f}"
        )
        if not bool(self.identifiable):
            lines.append(
                f"  WARNING: badly conditioned (condition number {float(self.condition_number):.3g}); "
                + _identifiability_message(self)
            )
        return "\n".join(lines)

    def __str__(self):
        if np.ndim(self.values) != 1:  # batched
            return repr(self)
        return self.summary()


def _identifiability_message(fit: FitResult, corr_threshold: float = 0.99) -> str:
    names = fit.names
    v = np.asarray(fit.null_direction)
    big = [names[i] for i in np.argsort(-np.abs(v)) if abs(v[i]) >= 0.25 * np.max(np.abs(v))]
    corr = np.asarray(fit.correlation)
    pairs = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            c = corr[i, j]
            if np.isfinite(c) and abs(c) >= corr_threshold:
                pairs.append(f"corr({names[i]}, {names[j]}) = {c:+.4f}")
    combo = " ".join(
        f"{'+' if v[i] >= 0 else '-'} {abs(v[i]):.3f} {names[i]}"
        for i in range(len(names))
        if abs(v[i]) >= 0.05
    )
    msg = (
        f"parameters {', '.join(big)} cannot be told apart by these data "
        f"(near-null direction of the column-scaled Jacobian: {combo.lstrip('+ ')}"
    )
    if pairs:
        msg += "; " + ", ".join(pairs)
    return msg + ")"


# --------------------------------------------------------------------------- the fit
class _Spec(eqx.Module):
    """Static description of the parameterisation (one per call of fit_friction)."""

    names: tuple[str, ...] = eqx.field(static=True)
    fixed: tuple[str, ...] = eqx.field(static=True)
    kinds: Array
    max_steps: int = eqx.field(static=True)
    absolute_weights: Array
    lo: Array
    hi: Array
    scale: Array
    ref: Array
    rtol: Array
    atol: Array
    cond_threshold: Array


def _fit_one(spec: _Spec, law0, w, mu, sw, u_starts):
    """Fit one data set from several starts; returns a FitResult (jittable, vmappable)."""
    names, kinds = spec.names, spec.kinds
    dtype = mu.dtype
    n = mu.shape[0]
    p = len(names)

    def natural(u):
        return _to_natural(u, kinds, spec.lo, spec.hi, spec.scale, spec.ref)

    def resid_theta(theta):
        return sw * (_law_with(law0, names, theta)(w) - mu)

    def resid_u(u, args):
        return resid_theta(natural(u))

    solver = optx.LevenbergMarquardt(rtol=spec.rtol, atol=spec.atol)

    def solve(u0):
        sol = optx.least_squares(
            resid_u,
            solver,
            u0,
            None,
            throw=False,
            max_steps=spec.max_steps,
            options={"jac": "fwd"},
        )
        r = resid_u(sol.value, None)
        loss = jnp.sum(r**2)
        loss = jnp.where(jnp.isfinite(loss), loss, jnp.inf)
        return sol.value, loss, sol.result._value, sol.stats["num_steps"]

    if p > 0:
        us, losses, codes, steps = jax.vmap(solve)(u_starts)
        best = jnp.argmin(losses)
        theta = natural(us[best])
        code, nsteps = codes[best], steps[best]
    else:
        theta = jnp.zeros((0,), dtype=dtype)
        losses = jnp.sum(resid_theta(theta) ** 2)[None]
        code = jnp.array(0, dtype=jnp.int32)
        nsteps = jnp.array(0)

    r = resid_theta(theta)
    rss = jnp.sum(r**2)
    dof = jnp.asarray(n - p, dtype=dtype)
    s2 = jnp.where(spec.absolute_weights, 1.0, rss / dof)
    J = jax.jacfwd(resid_theta)(theta) if p > 0 else jnp.zeros((n, 0), dtype=dtype)
    colnorm = jnp.linalg.norm(J, axis=0)
    safe_norm = jnp.where(colnorm > 0, colnorm, 1.0)
    Jc = J / safe_norm
    if p > 0:
        _, sv, vt = jnp.linalg.svd(Jc, full_matrices=False)
        # numerical rank as in numpy.linalg.matrix_rank: singular values below
        # max(n, p) * eps * s_max count as zero (then cond = inf, covariance inf)
        rank_tol = max(n, p) * jnp.finfo(dtype).eps * sv[0]
        tiny = jnp.finfo(dtype).tiny
        cond = jnp.where(sv[-1] > rank_tol, sv[0] / jnp.maximum(sv[-1], tiny), jnp.inf)
        cond = jnp.where(jnp.all(colnorm > 0), cond, jnp.inf)
        null = vt[-1]
        null = null * jnp.sign(null[jnp.argmax(jnp.abs(null))])
        # (J^T J)^-1 = D^-1 V S^-2 V^T D^-1 with D = diag(colnorm): stable in scaled form
        vs = vt.T / sv  # (p, p), inf where singular
        inv_c = vs @ vs.T
        cov = s2 * inv_c / (safe_norm[:, None] * safe_norm[None, :])
        cov = jnp.where(jnp.isfinite(cond), cov, jnp.inf)
    else:
        cond = jnp.array(1.0, dtype=dtype)
        null = jnp.zeros((0,), dtype=dtype)
        cov = jnp.zeros((0, 0), dtype=dtype)
    se = jnp.sqrt(jnp.diagonal(cov))
    corr = cov / (se[:, None] * se[None, :])
    ci = jnp.stack([theta, theta], axis=-1)  # filled in by fit_friction (t quantile)
    wts = sw**2
    mean = jnp.sum(wts * mu) / jnp.sum(wts)
    tss = jnp.sum(wts * (mu - mean) ** 2)
    r2 = 1.0 - rss / tss
    k = p + 1
    m2logl = n * jnp.log(2 * jnp.pi * rss / n) + n - jnp.sum(jnp.log(wts))
    aic = m2logl + 2 * k
    bic = m2logl + k * jnp.log(jnp.asarray(n, dtype))
    return FitResult(
        law=_law_with(law0, names, theta) if p else law0,
        names=names,
        fixed=spec.fixed,
        values=theta,
        covariance=cov,
        stderr=se,
        ci95=ci,
        correlation=corr,
        residuals=r / sw,
        rss=rss,
        sigma=jnp.sqrt(rss / dof),
        dof=dof,
        n_points=jnp.asarray(n),
        r_squared=r2,
        aic=aic,
        bic=bic,
        condition_number=cond,
        null_direction=null,
        identifiable=cond < spec.cond_threshold,
        result=jnp.asarray(code, dtype=jnp.int32),
        steps=jnp.asarray(nsteps),
        start_losses=losses,
    )


@eqx.filter_jit
def _fit_batched(spec, law0, w, mu, sw, u_starts):
    batch = mu.shape[:-1]
    if not batch:
        return _fit_one(spec, law0, w, mu, sw, u_starts)
    n = mu.shape[-1]
    mu2 = mu.reshape(-1, n)
    sw2 = jnp.broadcast_to(sw, mu.shape).reshape(-1, n)
    out = jax.vmap(lambda m, s: _fit_one(spec, law0, w, m, s, u_starts))(mu2, sw2)
    return jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), out)


def _check_data(w, mu, weights):
    w = np.asarray(w)
    mu = np.asarray(mu)
    if w.ndim != 1:
        raise ValueError(f"w must be a 1-D array of speeds, got shape {w.shape}")
    if mu.shape[-1:] != w.shape:
        raise ValueError(f"mu must have shape (..., {w.shape[0]}) to match w, got shape {mu.shape}")
    for name, a in (("w", w), ("mu", mu)):
        if not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"{name} must be numeric, got dtype {a.dtype}")
        if not np.all(np.isfinite(a)):
            i = int(np.argmax(~np.isfinite(a.reshape(-1))))
            raise ValueError(f"{name} must be finite, but entry {i} is {a.reshape(-1)[i]}")
    if np.any(w < 0):
        i = int(np.argmax(w < 0))
        raise ValueError(
            f"w must be >= 0 (relative sliding speeds; pass |w|), but w[{i}] = {w[i]:g}"
        )
    if weights is not None:
        wt = np.asarray(weights)
        if not np.all(np.isfinite(wt)) or np.any(wt <= 0):
            raise ValueError("weights must be finite and > 0 (inverse variances, relative)")
        try:
            np.broadcast_to(wt, mu.shape)
        except ValueError:
            raise ValueError(
                f"weights must broadcast to mu's shape {mu.shape}, got shape {wt.shape}"
            ) from None


def fit_friction(
    law: AbstractFrictionLaw | str | type[AbstractFrictionLaw],
    w: ArrayLike,
    mu: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    fixed: Sequence[str] = (),
    bounds: dict[str, tuple[float | None, float | None]] | None = None,
    starts: int | ArrayLike = 8,
    jitter: float = 0.5,
    key: Array | None = None,
    absolute_weights: bool = False,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 256,
    cond_threshold: float = 1e4,
    warn: bool = True,
) -> FitResult:
    r"""Fit a friction law $\mu(w;\theta)$ to measured points $(w_i, \mu_i)$.

    Minimises $\sum_i w_i\,(\mu(w_i;\theta) - \mu_i)^2$ with optimistix's Levenberg-Marquardt
    over an unconstrained vector $u$: each free parameter is $\theta_j = \theta^0_j + s_j u_j$
    (no bounds), $\ell_j + s_j\,\mathrm{softplus}(u_j)$ (lower bound),
    $h_j - s_j\,\mathrm{softplus}(u_j)$ (upper bound) or
    $\ell_j + (h_j - \ell_j)\,\sigma(u_j)$ (both), with $s_j$ the magnitude of the start, so
    that bounds hold by construction and all $u_j$ are of order one. The fit runs from the
    starting law and from `starts - 1` jittered copies of it ($u_j + \mathrm{jitter}\cdot z$,
    $z \sim N(0,1)$, a fixed key by default), all at once (`vmap`), and keeps the best.
    Covariance, standard errors and Student-$t$ intervals are computed in the natural
    parameters at the optimum (see the module docstring and [`jaxfric.FitResult`][]).

    If the column-normalised Jacobian has condition number above `cond_threshold`
    (or is rank deficient) an [`jaxfric.IdentifiabilityWarning`][] names the parameters that the
    data cannot tell apart (the large components of the near-null singular vector, and
    correlations beyond +-0.99).

    **Arguments:**

    - `law`: the starting law (its type decides the model; its values are the first start), or
      a law class / name (`"exponential"`, ...), in which case [`jaxfric.initial_guess`][]
      provides the start. Its velocity unit is that of `w`.
    - `w`: 1-D array of relative speeds $\ge 0$, shape `(n,)`.
    - `mu`: measured friction coefficients, shape `(n,)`, or `(..., n)` to fit several data
      sets on the same speeds at once (batched with `vmap`; the result has batch dimensions).
    - `weights`: optional positive weights (inverse variances up to a common factor),
      broadcastable to `mu`.
    - `fixed`: names of parameters held at their starting values.
    - `bounds`: `{name: (lower, upper)}`, either side `None`; defaults make the decay rates,
      `vm`, `v_s` and `delta` non-negative.
    - `starts`: number of starts (int), or an array `(n_starts, p)` of starting values of the
      free parameters (natural units).
    - `jitter`: spread of the jittered starts in the unconstrained coordinates.
    - `key`: PRNG key for the jitter (default `jax.random.key(0)`: reproducible).
    - `absolute_weights`: if True the weights are exact inverse variances and the covariance
      is $(J^T W J)^{-1}$ (as curve_fit's `absolute_sigma=True`).
    - `rtol`, `atol`: Levenberg-Marquardt tolerances (default by dtype: 1e-10 / 1e-12 in
      float64, 1e-5 / 1e-6 in float32); `max_steps`: per start.
    - `cond_threshold`: identifiability threshold on the condition number.
    - `warn`: emit the `IdentifiabilityWarning` (the `identifiable` field is set regardless).

    **Returns:** a [`jaxfric.FitResult`][].

    !!! example

        ```python
        fit = jf.fit_friction("exponential", w, mu)
        print(fit.summary())
        fit.law, fit.stderr, fit.ci95
        ```
    """
    _check_data(w, mu, weights)
    law0 = _resolve_start(
        law, np.asarray(w, dtype=float), np.asarray(mu, dtype=float).reshape(-1, np.shape(w)[0])[0]
    )
    if isinstance(law0, Tabulated):
        raise ValueError(
            "fit_friction: a Tabulated law has no parametric form to fit; it already "
            "interpolates the data"
        )
    names_all = tuple(law0.parameter_names)
    fixed = tuple(fixed)
    bad = [f for f in fixed if f not in names_all]
    if bad:
        raise ValueError(
            f"fixed: unknown parameter(s) {bad}; the law's parameters are {list(names_all)}"
        )
    names = tuple(n for n in names_all if n not in fixed)
    p = len(names)
    n = np.shape(w)[0]
    if n <= p:
        raise ValueError(
            f"fit_friction: need more data points than free parameters, got {n} points for "
            f"{p} parameters ({', '.join(names)})"
        )
    b = dict(_DEFAULT_BOUNDS.get(type(law0), {}))
    if bounds:
        unknown = [k for k in bounds if k not in names_all]
        if unknown:
            raise ValueError(
                f"bounds: unknown parameter(s) {unknown}; the law's parameters are {list(names_all)}"
            )
        b.update(bounds)

    dtype = jnp.result_type(jnp.asarray(mu).dtype, float)
    if not jnp.issubdtype(jnp.asarray(mu).dtype, jnp.floating):
        dtype = jnp.result_type(float)
    out_dtype = dtype
    if dtype == jnp.float32 and jax.config.jax_enable_x64:
        # optimistix 0.1's Levenberg-Marquardt mixes in float64 damping when x64 is on;
        # compute in float64 then and return float32 results (dtypes still follow inputs)
        dtype = jnp.float64
    x0 = np.array([float(np.asarray(getattr(law0, k))) for k in names])
    kinds, lo, hi, scale = [], [], [], []
    for i, k in enumerate(names):
        lb, ub = b.get(k, (None, None))
        lb = None if lb is None or not np.isfinite(lb) else float(lb)
        ub = None if ub is None or not np.isfinite(ub) else float(ub)
        if lb is not None and ub is not None and not lb < ub:
            raise ValueError(f"bounds[{k!r}]: need lower < upper, got ({lb}, {ub})")
        if lb is not None and ub is not None:
            kinds.append("interval")
            s = ub - lb
        elif lb is not None:
            kinds.append("lower")
            s = abs(x0[i] - lb)
        elif ub is not None:
            kinds.append("upper")
            s = abs(ub - x0[i])
        else:
            kinds.append("free")
            s = abs(x0[i])
        if not s > 0:
            s = max(abs(x0[i]), 1.0)
        lo.append(lb if lb is not None else 0.0)
        hi.append(ub if ub is not None else 0.0)
        scale.append(s)
    lo, hi, scale = np.array(lo), np.array(hi), np.array(scale)

    if isinstance(starts, int | np.integer):
        if starts < 1:
            raise ValueError(f"starts must be >= 1, got {starts}")
        u0 = _to_unconstrained(x0, kinds, lo, hi, scale, x0)
        key = jr.key(0) if key is None else key
        z = np.asarray(jr.normal(key, (int(starts) - 1, p), dtype=jnp.float32), dtype=float)
        u_starts = np.concatenate([u0[None], u0[None] + jitter * z], axis=0)
    else:
        xs = np.asarray(starts, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != p:
            raise ValueError(
                f"starts: an array of starting values must have shape (n_starts, {p}) for "
                f"the free parameters {list(names)}, got shape {xs.shape}"
            )
        u_starts = np.stack([_to_unconstrained(x, kinds, lo, hi, scale, x0) for x in xs])

    if rtol is None:
        rtol = 1e-10 if dtype == jnp.float64 else 1e-5
    if atol is None:
        atol = 1e-12 if dtype == jnp.float64 else 1e-6
    spec = _Spec(
        names=names,
        fixed=fixed,
        kinds=jnp.asarray([_KINDS.index(k) for k in kinds], dtype=jnp.int32),
        max_steps=int(max_steps),
        absolute_weights=jnp.asarray(bool(absolute_weights)),
        lo=jnp.asarray(lo, dtype),
        hi=jnp.asarray(hi, dtype),
        scale=jnp.asarray(scale, dtype),
        ref=jnp.asarray(x0, dtype),
        rtol=jnp.asarray(rtol, dtype),
        atol=jnp.asarray(atol, dtype),
        cond_threshold=jnp.asarray(cond_threshold, dtype),
    )
    law0 = jax.tree.map(lambda a: jnp.asarray(a, dtype), law0)
    w_ = jnp.asarray(w, dtype)
    mu_ = jnp.asarray(mu, dtype)
    sw = jnp.sqrt(jnp.asarray(1.0 if weights is None else weights, dtype))
    sw = jnp.broadcast_to(sw, mu_.shape[-1:]) if jnp.ndim(sw) <= 1 else sw
    out = _fit_batched(spec, law0, w_, mu_, sw, jnp.asarray(u_starts, dtype))
    tq = student_t_quantile(jnp.asarray(0.975, dtype), out.dof)[..., None]
    ci = jnp.stack([out.values - tq * out.stderr, out.values + tq * out.stderr], axis=-1)
    out = eqx.tree_at(lambda f: f.ci95, out, ci)
    if out_dtype != dtype:
        out = jax.tree.map(
            lambda x: x.astype(out_dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, out
        )
    if warn:
        _maybe_warn(out)
    return out


def _maybe_warn(fit: FitResult) -> None:
    ident = np.asarray(fit.identifiable)
    if np.all(ident):
        return
    if ident.ndim == 0:
        msg = (
            f"{type(fit.law).__name__} fit is badly conditioned (condition number "
            f"{float(fit.condition_number):.3g}): " + _identifiability_message(fit)
        )
    else:
        idx = np.argwhere(~ident)
        first = tuple(idx[0])
        one = jax.tree.map(lambda x: x[first], fit)
        msg = (
            f"{int((~ident).sum())} of {ident.size} fits are badly conditioned; e.g. fit "
            f"{first}: " + _identifiability_message(one)
        )
    warnings.warn(msg, IdentifiabilityWarning, stacklevel=3)


# --------------------------------------------------------------------------- comparison
class LawComparison(eqx.Module):
    r"""Several laws fitted to the same data, ranked by an information criterion.

    **Fields:**

    - `fits`: tuple of [`jaxfric.FitResult`][], best first.
    - `criterion`: `"aic"` or `"bic"` (static).

    The Akaike-type weights are $e^{-\Delta_i/2} / \sum_j e^{-\Delta_j/2}$ with $\Delta_i$ the
    criterion minus the best one.
    """

    fits: tuple[FitResult, ...]
    criterion: str = eqx.field(static=True)

    @property
    def best(self) -> FitResult:
        """The best-ranked fit."""
        return self.fits[0]

    @property
    def scores(self) -> np.ndarray:
        """The criterion of each fit, in ranked order."""
        return np.array([float(getattr(f, self.criterion)) for f in self.fits])

    @property
    def delta(self) -> np.ndarray:
        """Criterion minus the best criterion."""
        s = self.scores
        return s - s[0]

    @property
    def weights(self) -> np.ndarray:
        """Akaike (or Schwarz) weights of the ranked fits."""
        e = np.exp(-0.5 * self.delta)
        return e / e.sum()

    def table(self) -> str:
        """A ranked table: law, p, R^2, AIC, BIC, Delta and weight."""
        c = self.criterion.upper()
        lines = [
            f"{'rank':<5}{'law':<18}{'p':>3}{'R^2':>12}{'AIC':>13}{'BIC':>13}"
            f"{'Delta ' + c:>12}{'weight':>9}  parameters"
        ]
        for i, (f, d, wt) in enumerate(zip(self.fits, self.delta, self.weights)):
            params = ", ".join(f"{n}={float(v):.4g}" for n, v in zip(f.names, f.values))
            flag = "" if bool(f.identifiable) else "  (not identifiable)"
            if not bool(f.success):
                flag += f"  (optimiser: {f.result_name})"
            lines.append(
                f"{i + 1:<5}{type(f.law).__name__:<18}{len(f.names):>3}"
                f"{float(f.r_squared):>12.6f}{float(f.aic):>13.4f}{float(f.bic):>13.4f}"
                f"{d:>12.4f}{wt:>9.4f}  {params}{flag}"
            )
        return "\n".join(lines)

    def __str__(self):
        return self.table()


def compare_laws(
    laws: Sequence[AbstractFrictionLaw | str | type[AbstractFrictionLaw]],
    w: ArrayLike,
    mu: ArrayLike,
    *,
    criterion: str = "aic",
    **fit_kwargs: Any,
) -> LawComparison:
    r"""Fit several friction laws to the same data and rank them by AIC or BIC.

    **Arguments:**

    - `laws`: starting laws, law classes or names (see [`jaxfric.fit_friction`][]).
    - `w`, `mu`: the data (1-D).
    - `criterion`: `"aic"` (default) or `"bic"`.
    - `fit_kwargs`: passed to every `fit_friction` call (`weights`, `starts`, ...).

    **Returns:** a [`jaxfric.LawComparison`][] (`.fits` best first, `.table()`).
    """
    if criterion not in ("aic", "bic"):
        raise ValueError(f"criterion must be 'aic' or 'bic', got {criterion!r}")
    if len(laws) == 0:
        raise ValueError("compare_laws: give at least one law")
    if np.ndim(mu) != 1:
        raise ValueError("compare_laws: mu must be 1-D (one data set)")
    fits = [fit_friction(law, w, mu, **fit_kwargs) for law in laws]
    score = [float(getattr(f, criterion)) for f in fits]
    score = [s if np.isfinite(s) else np.inf for s in score]
    order = np.argsort(score, kind="stable")
    return LawComparison(fits=tuple(fits[i] for i in order), criterion=criterion)


# --------------------------------------------------------------------------- consequences
class UncertainValue(eqx.Module):
    r"""A derived quantity with its uncertainty.

    **Fields:**

    - `value`: the estimate at the fitted parameters.
    - `stderr`: delta-method standard error $\sqrt{g^T\Sigma g}$, $g = \nabla_\theta q$
      (`jax.jacfwd`).
    - `ci95`: delta-method interval `value +- t_{0.975, n-p} stderr`, shape `(2,)`.
    - `sample_median`, `sample_std`, `sample_ci95` (2.5 % and 97.5 % quantiles): the same
      quantity over parameter draws $\theta \sim N(\hat\theta, \Sigma)$.
    """

    value: Array
    stderr: Array
    ci95: Array
    sample_median: Array
    sample_std: Array
    sample_ci95: Array

    def __str__(self):
        lo, hi = (float(x) for x in self.ci95)
        slo, shi = (float(x) for x in self.sample_ci95)
        return (
            f"{float(self.value):.6g} +- {float(self.stderr):.3g} "
            f"(95 %: [{lo:.6g}, {hi:.6g}]; sampled [{slo:.6g}, {shi:.6g}])"
        )


class StabilityConsequences(eqx.Module):
    r"""Stability consequences of a fitted friction law, with uncertainties
    (see [`jaxfric.stability_consequences`][]).

    **Fields:**

    - `V0`: dimensionless operating speed; `D`: the oscillator's damping ratio.
    - `slope`: $\mu'(V_0)$, dimensionless friction slope (an [`jaxfric.UncertainValue`][]).
    - `hopf_border`: $D^* = -\mu'(V_0)/2$ (eqs. (9), (22): $K_1 = 2D + \mu'(V_0) = 0$); it is
      the averaging border for every law.
    - `cubic_coefficient`: $g_3 = -\mu'''(V_0)/16$, the cubic coefficient of the amplitude
      equation $A' = -K_1 A/2 + g_3 A^3$ (eq. (34), $K_3 = \mu'''(V_0)/6$); $g_3 > 0$:
      subcritical Hopf bifurcation (unstable cycle), $g_3 < 0$: supercritical.
    - `hopf_type`: type at the estimate (`"subcritical"`, `"supercritical"`, `"degenerate"`).
    - `prob_subcritical`, `prob_supercritical`: fractions of the parameter draws;
      `prob_subcritical_delta`: $\Phi(g_3/\mathrm{se})$ by the delta method.
    - `prob_stable`: fraction of draws with $D > D^*$ (steady sliding linearly stable).
    - `physical_slope`, `physical_hopf_damping`: $\mu'(v_0)$ in s/m and the border damping
      $d^* = -N\mu'(v_0)$ in N s/m, when the oscillator has physical scales (else None).
    - `averaging_hopf_border`, `averaging_cubic_coefficient`, `averaging_hopf_type`: the same
      from [`jaxfric.hopf_border`][] / [`jaxfric.averaging`][] at the estimate (an independent
      check by quadrature; None when `averaging_check=False`).
    - `n_samples`: number of parameter draws.
    """

    V0: Array
    D: Array
    slope: UncertainValue
    hopf_border: UncertainValue
    cubic_coefficient: UncertainValue
    hopf_type: str = eqx.field(static=True)
    prob_subcritical: Array
    prob_supercritical: Array
    prob_subcritical_delta: Array
    prob_stable: Array
    physical_slope: UncertainValue | None
    physical_hopf_damping: UncertainValue | None
    averaging_hopf_border: Array | None
    averaging_cubic_coefficient: Array | None
    averaging_hopf_type: str | None = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)

    def summary(self) -> str:
        """A readable report."""
        lines = [
            f"Consequences at V0 = {float(self.V0):.6g} (D = {float(self.D):.6g}):",
            f"  friction slope mu'(V0)      = {self.slope}",
        ]
        if self.physical_slope is not None:
            lines.append(f"  friction slope mu'(v0) [s/m] = {self.physical_slope}")
        lines.append(f"  Hopf border D* = -mu'(V0)/2 = {self.hopf_border}")
        if self.physical_hopf_damping is not None:
            lines.append(f"  Hopf border d* [N s/m]      = {self.physical_hopf_damping}")
        lines += [
            f"  cubic coefficient g3        = {self.cubic_coefficient}",
            f"  Hopf type: {self.hopf_type}  (P(subcritical) = {float(self.prob_subcritical):.4f}"
            f", P(supercritical) = {float(self.prob_supercritical):.4f}; delta method "
            f"{float(self.prob_subcritical_delta):.4f})",
            f"  P(steady sliding linearly stable at D) = {float(self.prob_stable):.4f}",
        ]
        if self.averaging_hopf_type is not None:
            lines.append(
                f"  averaging check: hopf_border = {float(self.averaging_hopf_border):.6g}, "
                f"g3 = {float(self.averaging_cubic_coefficient):.6g}, "
                f"hopf_type = {self.averaging_hopf_type}"
            )
        return "\n".join(lines)

    def __str__(self):
        return self.summary()


class _Quantities(eqx.Module):
    """q(theta) = (mu'(V0), D*, g3[, mu'(v0) in s/m, d* in N s/m]) for a fitted law."""

    law: AbstractFrictionLaw
    names: tuple[str, ...] = eqx.field(static=True)
    physical: bool = eqx.field(static=True)
    V0: Array
    vel: Array
    N: Array

    def __call__(self, theta):
        law_nd = _law_with(self.law, self.names, theta).rescale(self.vel)
        der = law_nd.derivatives(self.V0, 3)
        slope = der[1]
        out = [slope, -slope / 2, -der[3] / 16]
        if self.physical:
            out += [slope / self.vel, -self.N * slope / self.vel]
        return jnp.stack(out)


@eqx.filter_jit
def _propagate(qf: _Quantities, theta, cov, draws):
    q = qf(theta)
    G = jax.jacfwd(qf)(theta)
    se = jnp.sqrt(jnp.maximum(jnp.einsum("ki,ij,kj->k", G, cov, G), 0.0))
    return q, se, jax.vmap(qf)(draws)


def _hopf_type(g3: float) -> str:
    if not np.isfinite(g3):
        return "undetermined"
    if g3 > 0:
        return "subcritical"
    if g3 < 0:
        return "supercritical"
    return "degenerate"


def _normal_cdf(x):
    return 0.5 * (1.0 + jax.scipy.special.erf(x / jnp.sqrt(2.0)))


def stability_consequences(
    fit: FitResult,
    osc=None,
    *,
    m: ArrayLike | None = None,
    c: ArrayLike | None = None,
    d: ArrayLike | None = None,
    N: ArrayLike | None = None,
    v0: ArrayLike | None = None,
    law_units: str | None = None,
    n_samples: int = 4000,
    key: Array | None = None,
    averaging_check: bool = True,
) -> StabilityConsequences:
    r"""The friction slope, Hopf border and Hopf type implied by a fitted law, with intervals.

    For the dimensionless oscillator $\xi'' + 2D\xi' + \xi = \mu(V_0 - \xi')$ the extended
    damping is $K_1 = 2D + \mu'(V_0)$ (eq. 9), so the Hopf border is
    $D^* = -\mu'(V_0)/2$; first-order averaging of the Taylor-expanded friction (eqs. (32)-(34)
    with $K_3 = \mu'''(V_0)/6$) gives $A' = -K_1 A/2 - \mu'''(V_0) A^3/16$, so the bifurcation
    is subcritical when $g_3 = -\mu'''(V_0)/16 > 0$ (the exponential law always: eq. (22)) and
    supercritical when $g_3 < 0$.

    Each quantity $q(\theta)$ gets a delta-method standard error $\sqrt{g^T\Sigma g}$ with
    $g = \nabla_\theta q$ by `jax.jacfwd` through the law, and a sampling check: `n_samples`
    draws $\theta \sim N(\hat\theta, \Sigma)$, $q$ evaluated for each (vmapped), quantiles.

    **Arguments:**

    - `fit`: an unbatched [`jaxfric.FitResult`][].
    - `osc`: a [`jaxfric.BeltOscillator`][] giving `D`, `V0` (and scales). Or, instead, the
      physical values `m, c, d, N, v0` (SI; the fitted law is then in m/s).
    - `law_units`: `"physical"` (law in m/s, rescaled by the oscillator's velocity scale) or
      `"dimensionless"`; default physical if the oscillator has scales, else dimensionless.
    - `n_samples`, `key`: the sampling check (default key `jax.random.key(0)`).
    - `averaging_check`: also evaluate [`jaxfric.hopf_border`][] and [`jaxfric.averaging`][] at
      the estimate (slower: their first call compiles).

    **Returns:** a [`jaxfric.StabilityConsequences`][].
    """
    from ._oscillator import BeltOscillator

    if np.ndim(fit.values) != 1:
        raise ValueError("stability_consequences: pass one (unbatched) FitResult")
    phys = (m, c, d, N, v0)
    if osc is None:
        if any(x is None for x in phys):
            raise ValueError(
                "stability_consequences: give an oscillator `osc` or all of m, c, d, N, v0"
            )
        osc = BeltOscillator.from_physical(m=m, c=c, d=d, N=N, v0=v0, law=fit.law)
    elif any(x is not None for x in phys):
        raise ValueError("stability_consequences: give either `osc` or m, c, d, N, v0, not both")
    if law_units is None:
        law_units = "physical" if osc.scales is not None else "dimensionless"
    if law_units not in ("physical", "dimensionless"):
        raise ValueError(f"law_units must be 'physical' or 'dimensionless', got {law_units!r}")
    if law_units == "physical" and osc.scales is None:
        raise ValueError(
            "law_units='physical' needs an oscillator with scales (BeltOscillator.from_physical)"
        )
    if n_samples < 2:
        raise ValueError(f"n_samples must be >= 2, got {n_samples}")
    dtype = fit.values.dtype
    vel = osc.scales.velocity if law_units == "physical" else jnp.asarray(1.0, dtype)
    V0 = jnp.asarray(osc.V0, dtype)
    qf = _Quantities(
        law=fit.law,
        names=fit.names,
        physical=bool(osc.scales is not None and law_units == "physical"),
        V0=V0,
        vel=jnp.asarray(vel, dtype),
        N=jnp.asarray(osc.scales.N if osc.scales is not None else 1.0, dtype),
    )
    theta = fit.values
    cov = fit.covariance
    cov_np = np.asarray(cov)
    if not np.all(np.isfinite(cov_np)):
        raise ValueError(
            "stability_consequences: the fit's covariance is not finite (parameters not "
            "identifiable); fix some parameters or collect data over a wider speed range"
        )
    key = jr.key(0) if key is None else key
    # draws by an eigen-decomposition (robust for nearly singular covariances)
    evals, evecs = np.linalg.eigh(cov_np)
    root = evecs * np.sqrt(np.clip(evals, 0.0, None))
    z = jr.normal(key, (n_samples, len(fit.names)), dtype=dtype)
    draws = theta + z @ jnp.asarray(root.T, dtype)
    qhat, se, qs = _propagate(qf, theta, cov, draws)
    tq = student_t_quantile(jnp.asarray(0.975, dtype), fit.dof)
    qs = np.asarray(qs)
    finite = np.all(np.isfinite(qs), axis=1)
    qs_f = qs[finite]

    def uv(k):
        return UncertainValue(
            value=qhat[k],
            stderr=se[k],
            ci95=jnp.stack([qhat[k] - tq * se[k], qhat[k] + tq * se[k]]),
            sample_median=jnp.asarray(np.median(qs_f[:, k]), dtype),
            sample_std=jnp.asarray(np.std(qs_f[:, k], ddof=1), dtype),
            sample_ci95=jnp.asarray(np.quantile(qs_f[:, k], [0.025, 0.975]), dtype),
        )

    g3 = float(qhat[2])
    D = jnp.asarray(osc.D, dtype)
    if averaging_check:
        av_border, av_g3, av_type = _averaging_check(osc, fit.law, fit.names, theta, vel)
    else:
        av_border, av_g3, av_type = None, None, None
    return StabilityConsequences(
        V0=V0,
        D=D,
        slope=uv(0),
        hopf_border=uv(1),
        cubic_coefficient=uv(2),
        hopf_type=_hopf_type(g3),
        prob_subcritical=jnp.asarray(np.mean(qs_f[:, 2] > 0), dtype),
        prob_supercritical=jnp.asarray(np.mean(qs_f[:, 2] < 0), dtype),
        prob_subcritical_delta=_normal_cdf(qhat[2] / se[2]),
        prob_stable=jnp.asarray(np.mean(float(D) > qs_f[:, 1]), dtype),
        physical_slope=uv(3) if qs.shape[1] > 3 else None,
        physical_hopf_damping=uv(4) if qs.shape[1] > 3 else None,
        averaging_hopf_border=av_border,
        averaging_cubic_coefficient=av_g3,
        averaging_hopf_type=av_type,
        n_samples=int(n_samples),
    )


def _averaging_check(osc, base, names, theta, vel):
    """`jaxfric.hopf_border`, `averaging(osc).cubic_coefficient` and `.hopf_type` at the
    estimate; `(None, None, None)` if the averaging module is unavailable or fails."""
    try:
        from ._averaging import averaging, hopf_border
    except ImportError:
        return None, None, None
    from ._oscillator import BeltOscillator

    law_nd = _law_with(base, names, theta).rescale(vel)
    o = BeltOscillator(D=osc.D, V0=osc.V0, law=law_nd, scales=osc.scales)
    try:
        border = jnp.asarray(hopf_border(o, "D"))
        av = averaging(o)
        g3, kind = jnp.asarray(av.cubic_coefficient), str(av.hopf_type)
    except Exception as e:  # the check must never break the main result
        warnings.warn(f"averaging check failed: {e}", RuntimeWarning, stacklevel=3)
        return None, None, None
    return border, g3, kind


# --------------------------------------------------------------------------- trajectories
class TrajectoryFit(eqx.Module):
    r"""The result of [`jaxfric.fit_trajectory`][].

    **Fields:** `osc` (the oscillator with the fitted parameters), `names`, `values`,
    `covariance` ($s^2 (J^TJ)^{-1}$ with $J$ by forward-mode differentiation through the
    simulator), `stderr`, `ci95` (Student $t$), `residuals` (model minus data, flattened over
    the observed components), `sigma`, `dof`, `result` / `steps` of the optimiser,
    `condition_number`, `identifiable`.
    """

    osc: Any
    names: tuple[str, ...] = eqx.field(static=True)
    values: Array
    covariance: Array
    stderr: Array
    ci95: Array
    residuals: Array
    sigma: Array
    dof: Array
    result: Array
    steps: Array
    condition_number: Array
    identifiable: Array

    @property
    def result_name(self) -> str:
        """Name of the optimistix result code."""
        return _result_name(self.result)

    def summary(self) -> str:
        """A readable table."""
        lines = [
            f"trajectory fit: {len(self.residuals)} observations, optimiser {self.result_name} "
            f"after {int(self.steps)} steps, s = {float(self.sigma):.4g}"
        ]
        for i, n in enumerate(self.names):
            lo, hi = (float(x) for x in self.ci95[i])
            lines.append(
                f"  {n:<8} {float(self.values[i]):>13.6g} +- {float(self.stderr[i]):.3g}"
                f"   [{lo:.6g}, {hi:.6g}]"
            )
        return "\n".join(lines)


def _trajectory_solve(
    osc0,
    u0,
    ts,
    data,
    vdata,
    y0,
    lam,
    kinds,
    lo,
    hi,
    scale,
    ref,
    eps,
    *,
    params,
    t1,
    dt,
    switch,
    solver,
    rtol,
    atol,
    max_steps,
):
    """The compiled part of `fit_trajectory` (jitted as `_trajectory_kernel`): Levenberg-Marquardt
    in the unconstrained parameters, then the residuals and the forward-mode Jacobian at the
    optimum.

    Module level, so that repeated fits share one compilation: everything that varies from fit
    to fit (the oscillator's values, the data, `y0`, the weight, the reparameterisation arrays,
    `eps`) is a traced array; only the structure is static (the parameter names, `switch`,
    `solver`, whether velocities are observed, the optimiser settings, and `t1` / `dt`, which
    `jaxfric.simulate` needs as concrete values to size its loop).
    """
    import jaxfric as jf

    saveat = jf.SaveAt(ts=ts)

    def resid_theta(theta):
        o = osc0.replace(**{k: theta[i] for i, k in enumerate(params)})
        sol = jf.simulate(
            o, y0, t1, dt=dt, switch=switch, eps=eps, solver=solver, saveat=saveat, kind="lax"
        )
        ys = sol.ys
        r = ys[..., 0] - data
        if vdata is not None:
            r = jnp.concatenate([r, lam * (ys[..., 1] - vdata)])
        return r

    def natural(u):
        return _to_natural(u, kinds, lo, hi, scale, ref)

    sol = optx.least_squares(
        lambda u, _: resid_theta(natural(u)),
        optx.LevenbergMarquardt(rtol=rtol, atol=atol),
        u0,
        None,
        throw=False,
        max_steps=max_steps,
        options={"jac": "fwd"},
    )
    theta = natural(sol.value)
    r = resid_theta(theta)
    J = jax.jacfwd(resid_theta)(theta)
    return theta, r, J, sol.result._value, sol.stats["num_steps"]


_trajectory_kernel = eqx.filter_jit(_trajectory_solve)


def fit_trajectory(
    osc0,
    ts: ArrayLike,
    xi: ArrayLike,
    *,
    v: ArrayLike | None = None,
    y0: ArrayLike | None = None,
    params: Sequence[str] | None = None,
    bounds: dict[str, tuple[float | None, float | None]] | None = None,
    switch: str = "smooth",
    eps: float = 1e-3,
    dt: float = 0.01,
    solver: str = "rk4",
    velocity_weight: float = 1.0,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = 100,
    cond_threshold: float = 1e6,
    warn: bool = True,
) -> TrajectoryFit:
    r"""Recover friction-law parameters (and optionally `D`, `V0`) from a recorded motion.

    Least squares on the sampled positions (and velocities, if given):
    $\min_\theta \sum_k (\xi(t_k;\theta) - \xi_k)^2 + \lambda^2 (\xi'(t_k;\theta) - v_k)^2$,
    with $\xi(t;\theta)$ from [`jaxfric.simulate`][] (dimensionless), solved by optimistix's
    Levenberg-Marquardt with forward-mode Jacobians through the simulator. Positivity and bounds
    by the same reparameterisation as [`jaxfric.fit_friction`][] (default: `D >= 0`,
    decay rates `>= 0`). The covariance is $s^2 (J^TJ)^{-1}$ at the optimum in the natural
    parameters ($J$ by `jax.jacfwd`), intervals with Student $t$.

    The smooth switch (`switch="smooth"`, width `eps`) is differentiable everywhere and is the
    natural choice here; `switch="exact"` differentiates through the exact (Filippov)
    integrator, whose event times depend smoothly on the parameters between topology changes.

    **Arguments:**

    - `osc0`: starting oscillator (dimensionless; its values start the fit).
    - `ts`: observation times (dimensionless, increasing, `ts[0] >= 0`; convert a physical
      recording with `osc.from_physical_time` and `osc.from_physical_state`).
    - `xi`: observed positions at `ts`; `v`: optional observed velocities.
    - `y0`: initial state `(xi, xi')` at time 0 (default: the first observation, with `v[0]`
      or 0 velocity).
    - `params`: names to fit among `"D"`, `"V0"` and the law's parameters (default all of the
      law's parameters).
    - `bounds`: `{name: (lower, upper)}`.
    - `switch`, `eps`, `dt`, `solver`: passed to [`jaxfric.simulate`][].
    - `velocity_weight`: $\lambda$, weight of velocity residuals.

    **Returns:** a [`jaxfric.TrajectoryFit`][].
    """
    import jaxfric as jf

    if not hasattr(jf, "simulate"):
        raise ValueError("fit_trajectory needs jaxfric.simulate (the integrator) to be available")
    ts = np.asarray(ts, dtype=float)
    xi = np.asarray(xi, dtype=float)
    if ts.ndim != 1 or xi.shape != ts.shape:
        raise ValueError(f"ts and xi must be 1-D of the same length, got {ts.shape}, {xi.shape}")
    if v is not None and np.shape(v) != ts.shape:
        raise ValueError(f"v must have the shape of ts {ts.shape}, got {np.shape(v)}")
    for name, a in (("ts", ts), ("xi", xi)) + ((("v", np.asarray(v)),) if v is not None else ()):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    if np.any(np.diff(ts) <= 0) or ts[0] < 0:
        raise ValueError("ts must be strictly increasing and >= 0")
    law_names = tuple(osc0.law.parameter_names)
    params = tuple(law_names if params is None else params)
    allowed = ("D", "V0") + law_names
    unknown = [p for p in params if p not in allowed]
    if unknown:
        raise ValueError(f"params: unknown {unknown}; allowed are {list(allowed)}")
    if y0 is None:
        y0 = np.array([xi[0], 0.0 if v is None else float(np.asarray(v)[0])])
    dtype = jnp.result_type(float)
    b = {"D": (0.0, None), "V0": (0.0, None)}
    b.update(_DEFAULT_BOUNDS.get(type(osc0.law), {}))
    if bounds:
        b.update(bounds)
    x0 = np.array([float(np.asarray(osc0.parameter(k))) for k in params])
    kinds, lo, hi, scale = [], [], [], []
    for i, k in enumerate(params):
        lb, ub = b.get(k, (None, None))
        if lb is not None and ub is not None:
            kinds.append("interval")
            s = ub - lb
        elif lb is not None:
            kinds.append("lower")
            s = abs(x0[i] - lb)
        elif ub is not None:
            kinds.append("upper")
            s = abs(ub - x0[i])
        else:
            kinds.append("free")
            s = abs(x0[i])
        s = s if s > 0 else 1.0
        lo.append(0.0 if lb is None else float(lb))
        hi.append(0.0 if ub is None else float(ub))
        scale.append(s)
    kinds = tuple(kinds)
    lo, hi, scale = (jnp.asarray(a, dtype) for a in (lo, hi, scale))
    ref = jnp.asarray(x0, dtype)
    u0 = jnp.asarray(
        _to_unconstrained(x0, kinds, np.asarray(lo), np.asarray(hi), np.asarray(scale), x0), dtype
    )
    n_obs = ts.size * (1 if v is None else 2)
    p = len(params)
    if n_obs <= p:
        raise ValueError(f"need more observations ({n_obs}) than parameters ({p})")
    if switch == "smooth" and not float(np.asarray(eps)) > 0:
        raise ValueError(f"eps must be > 0 for the smoothed switch, got {float(np.asarray(eps)):g}")
    # the kernel gets y0 as a traced argument, so simulate cannot check its values there
    check_state(y0, "y0")
    if rtol is None:
        rtol = 1e-6
    if atol is None:
        atol = 1e-8
    theta, r, J, code, steps = _trajectory_kernel(
        osc0,
        u0,
        jnp.asarray(ts, dtype),
        jnp.asarray(xi, dtype),
        None if v is None else jnp.asarray(v, dtype),
        jnp.asarray(y0, dtype),
        jnp.asarray(velocity_weight, dtype),
        jnp.asarray([_KINDS.index(k) for k in kinds], jnp.int32),
        lo,
        hi,
        scale,
        ref,
        jnp.asarray(eps, dtype),
        params=params,
        t1=float(ts[-1]),
        dt=float(np.asarray(dt)),
        switch=switch,
        solver=solver,
        rtol=float(rtol),
        atol=float(atol),
        max_steps=int(max_steps),
    )
    dof = jnp.asarray(n_obs - p, dtype)
    rss = jnp.sum(r**2)
    s2 = rss / dof
    colnorm = jnp.linalg.norm(J, axis=0)
    safe = jnp.where(colnorm > 0, colnorm, 1.0)
    _, sv, vt = jnp.linalg.svd(J / safe, full_matrices=False)
    cond = jnp.where(sv[-1] > 0, sv[0] / sv[-1], jnp.inf)
    vs = vt.T / sv
    cov = s2 * (vs @ vs.T) / (safe[:, None] * safe[None, :])
    se = jnp.sqrt(jnp.diagonal(cov))
    tq = student_t_quantile(jnp.asarray(0.975, dtype), dof)
    out = TrajectoryFit(
        osc=osc0.replace(**{k: theta[i] for i, k in enumerate(params)}),
        names=params,
        values=theta,
        covariance=cov,
        stderr=se,
        ci95=jnp.stack([theta - tq * se, theta + tq * se], axis=-1),
        residuals=r,
        sigma=jnp.sqrt(s2),
        dof=dof,
        result=jnp.asarray(code, jnp.int32),
        steps=jnp.asarray(steps),
        condition_number=cond,
        identifiable=cond < cond_threshold,
    )
    if warn and not bool(out.identifiable):
        warnings.warn(
            f"trajectory fit is badly conditioned (condition number {float(cond):.3g}); "
            f"near-null direction over {list(params)}: {np.round(np.asarray(vt[-1]), 3)}",
            IdentifiabilityWarning,
            stacklevel=2,
        )
    return out


# --------------------------------------------------------------------------- CSV
_UNIT_FACTORS = {"m/s": 1.0, "mm/s": 1e-3}
_V_NAMES = ("v", "w", "speed", "velocity", "vrel", "v_rel", "sliding_speed", "relative_speed")
_MU_NAMES = ("mu", "cof", "friction", "friction_coefficient", "coefficient", "mu_mean")


def _split_header(name: str) -> tuple[str, str | None]:
    """`"v [mm/s]"` -> `("v", "mm/s")`; `"mu"` -> `("mu", None)`."""
    m = re.match(r"^\s*(.*?)\s*(?:\[\s*([^\]]*?)\s*\]|\(\s*([^)]*?)\s*\))\s*$", name)
    if m:
        return m.group(1), (m.group(2) if m.group(2) is not None else m.group(3))
    return name.strip(), None


def _norm_unit(u: str) -> str:
    u2 = u.strip().lower().replace(" ", "").replace("·", "").replace("^-1", "/s")
    aliases = {"m/s": "m/s", "ms-1": "m/s", "mps": "m/s", "mm/s": "mm/s", "mms-1": "mm/s"}
    return aliases.get(u2.replace("m/s/s", "m/s"), u2)


def load_friction_csv(
    path: str | os.PathLike,
    *,
    w_column: str | None = None,
    mu_column: str | None = None,
    units: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Read a measured friction curve $\mu(w)$ from a CSV file with a header row.

    Columns are found by name: the speed column is `w_column` or the first column named like
    `v`, `w`, `speed`, `velocity` (case-insensitive), the friction column `mu_column` or one
    named `mu`, `cof`, `friction`, `coefficient`. The speed unit is written in the header,
    `v [mm/s]` or `v (m/s)`, or given by `units`; `m/s` and `mm/s` are understood, and speeds
    are returned in m/s. Lines starting with `#` are comments; the delimiter (comma, semicolon,
    tab) is detected.

    **Arguments:**

    - `path`: the CSV file.
    - `w_column`, `mu_column`: column names (with or without the bracketed unit).
    - `units`: `"m/s"` or `"mm/s"`: the speed unit when the header does not state it (if both
      are given they must agree).

    **Returns:** `(w, mu)`: float64 NumPy arrays, speeds in m/s, in file order.

    **Raises:** `ValueError` for a missing file or column, no unit, an unknown unit,
    non-numeric or non-finite values (naming the line), negative speeds, or fewer than 2 rows.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    with open(path, newline="", encoding="utf-8-sig") as f:
        raw = f.read()
    lines = [(i + 1, ln) for i, ln in enumerate(raw.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: the file is empty (need a header row and data rows)")
    try:
        dialect = csv.Sniffer().sniff(lines[0][1], delimiters=",;\t")
        delim = dialect.delimiter
    except csv.Error:
        delim = ","
    rows = list(csv.reader([ln for _, ln in lines], delimiter=delim))
    header = [h.strip() for h in rows[0]]
    parsed = [_split_header(h) for h in header]
    keys = [p[0].lower() for p in parsed]

    def find(col, candidates, what):
        if col is not None:
            want = _split_header(col)[0].lower()
            if want in keys:
                return keys.index(want)
            raise ValueError(f"{path}: no column {col!r} ({what}); the header has columns {header}")
        for cand in candidates:
            if cand in keys:
                return keys.index(cand)
        for i, k in enumerate(keys):
            if any(k.startswith(c) for c in candidates):
                return i
        raise ValueError(
            f"{path}: no {what} column found; the header has columns {header}; name one "
            f"{' / '.join(candidates[:4])} or pass the column name"
        )

    iw = find(w_column, _V_NAMES, "velocity")
    imu = find(mu_column, _MU_NAMES, "friction coefficient")
    if iw == imu:
        raise ValueError(f"{path}: velocity and friction columns are the same ({header[iw]!r})")
    head_unit = parsed[iw][1]
    if head_unit is not None:
        head_unit = _norm_unit(head_unit)
        if head_unit not in _UNIT_FACTORS:
            raise ValueError(
                f"{path}: unknown speed unit {parsed[iw][1]!r} in column {header[iw]!r}; "
                "use m/s or mm/s"
            )
    flag_unit = None
    if units is not None:
        flag_unit = _norm_unit(units)
        if flag_unit not in _UNIT_FACTORS:
            raise ValueError(f"units must be 'm/s' or 'mm/s', got {units!r}")
    if head_unit and flag_unit and head_unit != flag_unit:
        raise ValueError(
            f"{path}: column {header[iw]!r} states {head_unit} but units={units!r} was given"
        )
    unit = head_unit or flag_unit
    if unit is None:
        raise ValueError(
            f"{path}: the speed unit is not stated; write it in the header (e.g. 'v [mm/s]') "
            "or pass units='m/s' / 'mm/s' (--units)"
        )
    w_list, mu_list = [], []
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        if len(row) <= max(iw, imu):
            raise ValueError(
                f"{path}, line {lineno}: expected {len(header)} columns, got {len(row)}"
            )
        vals = []
        for idx in (iw, imu):
            s = row[idx].strip()
            try:
                x = float(s)
            except ValueError:
                raise ValueError(
                    f"{path}, line {lineno}: non-numeric value {s!r} in column {header[idx]!r}"
                ) from None
            if not math.isfinite(x):
                raise ValueError(
                    f"{path}, line {lineno}: non-finite value {s!r} in column {header[idx]!r}"
                )
            vals.append(x)
        if vals[0] < 0:
            raise ValueError(
                f"{path}, line {lineno}: negative speed {vals[0]:g} in column {header[iw]!r}; "
                "relative sliding speeds must be >= 0"
            )
        w_list.append(vals[0])
        mu_list.append(vals[1])
    if len(w_list) < 2:
        raise ValueError(f"{path}: need at least 2 data rows, got {len(w_list)}")
    return np.asarray(w_list) * _UNIT_FACTORS[unit], np.asarray(mu_list)
