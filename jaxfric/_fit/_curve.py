r"""Curve fits: a friction law fitted to a measured curve $\mu(w_i)$, with uncertainties.

Statistics follow the usual nonlinear-regression conventions (as `scipy.optimize.curve_fit`
with `absolute_sigma=False`): residuals $r_i = \sqrt{w_i}\,(\mu(w_i;\theta) - \mu_i)$,
$s^2 = \sum r_i^2 / (n - p)$, covariance $\Sigma = s^2 (J^T W J)^{-1}$ with the Jacobian
$J = \partial \mu(w_i;\theta)/\partial\theta$ taken by `jax.jacfwd` in the natural parameters,
and intervals $\hat\theta \pm t_{0.975,\,n-p}\,\sqrt{\Sigma_{jj}}$.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from .._enum import report_failures
from .._friction import AbstractFrictionLaw, Tabulated
from .._oscillator import require_single
from ._initial_guess import resolve_start
from ._reparam import DEFAULT_BOUNDS, law_with, reparameterisation, to_natural
from ._report import FitOutcome, to_data, values_repr
from ._statistics import (
    FIT_RESULTS,
    identifiability_message,
    IdentifiabilityWarning,
    linearised_covariance,
    student_t_quantile,
)


__all__ = ["FitResult", "fit_friction"]


class FitResult(FitOutcome):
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
    - `result`: outcome of the best start, a [`jaxfric.FIT_RESULTS`][] item; `steps`: its
      number of Levenberg-Marquardt steps; `start_losses`: final rss of every start.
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
    result: FIT_RESULTS
    steps: Array
    start_losses: Array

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
            return law_with(base, names, theta)(w)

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
                + identifiability_message(self.names, self.null_direction, self.correlation)
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The fields as plain data (floats and nested lists, the law as a dict, the outcome
        by name), e.g. for JSON; batched results give nested lists."""
        return to_data(self)

    def __repr__(self):
        return values_repr(self)

    def __str__(self):
        if np.ndim(self.values) != 1:  # batched
            return repr(self)
        return self.summary()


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
        return to_natural(u, kinds, spec.lo, spec.hi, spec.scale, spec.ref)

    def resid_theta(theta):
        return sw * (law_with(law0, names, theta)(w) - mu)

    def resid_u(u, _):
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
        return sol.value, loss, FIT_RESULTS.promote(sol.result), sol.stats["num_steps"]

    if p > 0:
        us, losses, results, steps = jax.vmap(solve)(u_starts)
        best = jnp.argmin(losses)
        theta = natural(us[best])
        result = jax.tree.map(lambda c: c[best], results)
        nsteps = steps[best]
    else:
        theta = jnp.zeros((0,), dtype=dtype)
        losses = jnp.sum(resid_theta(theta) ** 2)[None]
        result = FIT_RESULTS.successful
        nsteps = jnp.array(0)

    r = resid_theta(theta)
    rss = jnp.sum(r**2)
    dof = jnp.asarray(n - p, dtype=dtype)
    s2 = jnp.where(spec.absolute_weights, 1.0, rss / dof)
    if p > 0:
        J = jax.jacfwd(resid_theta)(theta)
        cov, cond, null, identifiable = linearised_covariance(J, s2, spec.cond_threshold)
    else:
        cov = jnp.zeros((0, 0), dtype=dtype)
        cond = jnp.array(1.0, dtype=dtype)
        null = jnp.zeros((0,), dtype=dtype)
        identifiable = jnp.array(True)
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
        law=law_with(law0, names, theta) if p else law0,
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
        identifiable=identifiable,
        result=result,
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
    throw: bool | None = None,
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
    parameters at the optimum, with the conventions of `scipy.optimize.curve_fit`
    (`absolute_sigma=False` unless `absolute_weights`; see [`jaxfric.FitResult`][]).

    If the column-normalised Jacobian has condition number above `cond_threshold`
    (or is rank deficient) a [`jaxfric.IdentifiabilityWarning`][] names the parameters that the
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
    - `cond_threshold`: identifiability threshold on the condition number of the
      column-normalised Jacobian (rank deficiency counts as infinite condition number).
    - `warn`: emit the `IdentifiabilityWarning` (the `identifiable` field is set regardless).

    - `throw`: as in [`jaxfric.simulate`][]: `True` raises a `RuntimeError` (with the
      outcome's message) when a fit did not succeed, `False` never; default `None`: a
      `RuntimeWarning` then. The outcome stays in `result` either way.

    **Returns:** a [`jaxfric.FitResult`][].

    !!! example

        ```python
        fit = jf.fit_friction("exponential", w, mu)
        print(fit.summary())
        fit.law, fit.stderr, fit.ci95
        ```
    """
    require_single(
        law,
        "fit_friction",
        name="law",
        hint="it is the starting point of one fit; pass several data sets as mu of shape "
        "(..., len(w)) for one fit each, or loop over the starting laws",
    )
    _check_data(w, mu, weights)
    law0 = resolve_start(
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
    b = dict(DEFAULT_BOUNDS.get(type(law0), {}))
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
    rp = reparameterisation(names, x0, b)

    if isinstance(starts, int | np.integer):
        if starts < 1:
            raise ValueError(f"starts must be >= 1, got {starts}")
        u0 = rp.to_unconstrained(x0)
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
        u_starts = np.stack([rp.to_unconstrained(x) for x in xs])

    if rtol is None:
        rtol = 1e-10 if dtype == jnp.float64 else 1e-5
    if atol is None:
        atol = 1e-12 if dtype == jnp.float64 else 1e-6
    kinds, lo, hi, scale, ref = rp.arrays(dtype)
    spec = _Spec(
        names=names,
        fixed=fixed,
        kinds=kinds,
        max_steps=int(max_steps),
        absolute_weights=jnp.asarray(bool(absolute_weights)),
        lo=lo,
        hi=hi,
        scale=scale,
        ref=ref,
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
    return report_failures(
        "fit_friction", out.result, throw, out, what="fit(s)", field="FitResult.result"
    )


def _maybe_warn(fit: FitResult) -> None:
    ident = np.asarray(fit.identifiable)
    if np.all(ident):
        return
    if ident.ndim == 0:
        msg = (
            f"{type(fit.law).__name__} fit is badly conditioned (condition number "
            f"{float(fit.condition_number):.3g}): "
            + identifiability_message(fit.names, fit.null_direction, fit.correlation)
        )
    else:
        idx = np.argwhere(~ident)
        first = tuple(idx[0])
        one = jax.tree.map(lambda x: x[first], fit)
        msg = (
            f"{int((~ident).sum())} of {ident.size} fits are badly conditioned; e.g. fit "
            f"{first}: " + identifiability_message(one.names, one.null_direction, one.correlation)
        )
    warnings.warn(msg, IdentifiabilityWarning, stacklevel=3)
