r"""Trajectory fits: friction-law parameters (and optionally `D`, `V0`) from a recorded motion,
by differentiating through the simulator."""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike

from .._enum import report_failures
from .._integrate import SaveAt, simulate
from .._oscillator import BeltOscillator, check_state, require_single
from ._reparam import DEFAULT_BOUNDS, reparameterisation, to_natural
from ._report import FitOutcome, to_data, values_repr
from ._statistics import (
    FIT_RESULTS,
    identifiability_message,
    IdentifiabilityWarning,
    linearised_covariance,
    student_t_quantile,
)


__all__ = ["TrajectoryFit", "fit_trajectory"]


class TrajectoryFit(FitOutcome):
    r"""The result of [`jaxfric.fit_trajectory`][].

    **Fields:**

    - `osc`: the oscillator with the fitted parameters.
    - `names`: the fitted parameter names (static); `values`: their fitted values `(p,)`.
    - `covariance`: $s^2 (J^TJ)^{-1}$ with $J$ by forward-mode differentiation through the
      simulator (inf where not identifiable); `stderr`, `ci95` (Student $t$), `correlation`.
    - `residuals`: model minus data, flattened over the observed components.
    - `sigma`: $s = \sqrt{\mathrm{rss}/\mathrm{dof}}$; `dof`: observations minus parameters.
    - `result`: the optimiser's outcome, a [`jaxfric.FIT_RESULTS`][] item; `steps`: its number
      of Levenberg-Marquardt steps.
    - `condition_number`, `null_direction`, `identifiable`: the identifiability diagnosis,
      defined as for [`jaxfric.FitResult`][] (column-normalised Jacobian, numerical rank).
    """

    osc: BeltOscillator
    names: tuple[str, ...] = eqx.field(static=True)
    values: Array
    covariance: Array
    stderr: Array
    ci95: Array
    correlation: Array
    residuals: Array
    sigma: Array
    dof: Array
    result: FIT_RESULTS
    steps: Array
    condition_number: Array
    null_direction: Array
    identifiable: Array

    def summary(self) -> str:
        """A readable table of the fit."""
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
        if not bool(self.identifiable):
            lines.append(
                f"  WARNING: badly conditioned (condition number {float(self.condition_number):.3g}); "
                + identifiability_message(self.names, self.null_direction, self.correlation)
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The fields as plain data (floats and lists, the outcome by name); the oscillator
        as its parameters `D`, `V0` and the law."""
        out = to_data({f: getattr(self, f) for f in _DATA_FIELDS})
        out["osc"] = {
            "D": to_data(self.osc.D),
            "V0": to_data(self.osc.V0),
            "law": to_data(self.osc.law),
        }
        return out

    def __repr__(self):
        return values_repr(self)

    def __str__(self):
        return self.summary()


_DATA_FIELDS = (
    "names",
    "values",
    "covariance",
    "stderr",
    "ci95",
    "correlation",
    "residuals",
    "sigma",
    "dof",
    "result",
    "steps",
    "condition_number",
    "null_direction",
    "identifiable",
)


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
    saveat = SaveAt(ts=ts)

    def resid_theta(theta):
        o = osc0.replace(**{k: theta[i] for i, k in enumerate(params)})
        # a failed trajectory enters the residual; the fit reports its own outcome
        sol = simulate(
            o,
            y0,
            t1,
            dt=dt,
            switch=switch,
            eps=eps,
            solver=solver,
            saveat=saveat,
            kind="lax",
            throw=False,
        )
        ys = sol.ys
        r = ys[..., 0] - data
        if vdata is not None:
            r = jnp.concatenate([r, lam * (ys[..., 1] - vdata)])
        return r

    def natural(u):
        return to_natural(u, kinds, lo, hi, scale, ref)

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
    return theta, r, J, FIT_RESULTS.promote(sol.result), sol.stats["num_steps"]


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
    throw: bool | None = None,
) -> TrajectoryFit:
    r"""Recover friction-law parameters (and optionally `D`, `V0`) from a recorded motion.

    Least squares on the sampled positions (and velocities, if given):
    $\min_\theta \sum_k (\xi(t_k;\theta) - \xi_k)^2 + \lambda^2 (\xi'(t_k;\theta) - v_k)^2$,
    with $\xi(t;\theta)$ from [`jaxfric.simulate`][] (dimensionless), solved by optimistix's
    Levenberg-Marquardt with forward-mode Jacobians through the simulator. Positivity and bounds
    by the same reparameterisation as [`jaxfric.fit_friction`][] (default: `D >= 0`,
    `V0 >= 0`, decay rates `>= 0`). The covariance is $s^2 (J^TJ)^{-1}$ at the optimum in the
    natural parameters ($J$ by `jax.jacfwd`), intervals with Student $t$; identifiability is
    decided as in the curve fit (one definition, see `cond_threshold`).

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
    - `rtol`, `atol`: Levenberg-Marquardt tolerances (default 1e-6 / 1e-8); `max_steps`: its
      step limit.
    - `cond_threshold`: identifiability threshold on the condition number of the
      column-normalised Jacobian (the definition of [`jaxfric.FitResult`][]; a trajectory
      Jacobian is less well scaled than a curve's, hence the larger default).
    - `warn`: emit an [`jaxfric.IdentifiabilityWarning`][] naming the parameters the data
      cannot tell apart (the `identifiable` field is set regardless).

    - `throw`: as in [`jaxfric.simulate`][]: `True` raises a `RuntimeError` (with the
      outcome's message) when the fit did not succeed, `False` never; default `None`: a
      `RuntimeWarning` then. The outcome stays in `result` either way.

    **Returns:** a [`jaxfric.TrajectoryFit`][].
    """
    require_single(
        osc0,
        "fit_trajectory",
        name="osc0",
        hint="loop over the parameter sets (one fit per parameter set)",
    )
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
    if not params:
        raise ValueError(f"params: give at least one parameter to fit among {list(allowed)}")
    if len(set(params)) != len(params):
        raise ValueError(f"params: each parameter may appear only once, got {list(params)}")
    if y0 is None:
        y0 = np.array([xi[0], 0.0 if v is None else float(np.asarray(v)[0])])
    dtype = jnp.result_type(float)
    b = {"D": (0.0, None), "V0": (0.0, None)}
    b.update(DEFAULT_BOUNDS.get(type(osc0.law), {}))
    if bounds:
        unknown = [k for k in bounds if k not in allowed]
        if unknown:
            raise ValueError(f"bounds: unknown parameter(s) {unknown}; allowed are {list(allowed)}")
        b.update(bounds)
    x0 = np.array([float(np.asarray(osc0.parameter(k))) for k in params])
    rp = reparameterisation(params, x0, b)
    kinds, lo, hi, scale, ref = rp.arrays(dtype)
    u0 = jnp.asarray(rp.to_unconstrained(x0), dtype)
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
    theta, r, J, result, steps = _trajectory_kernel(
        osc0,
        u0,
        jnp.asarray(ts, dtype),
        jnp.asarray(xi, dtype),
        None if v is None else jnp.asarray(v, dtype),
        jnp.asarray(y0, dtype),
        jnp.asarray(velocity_weight, dtype),
        kinds,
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
    cov, cond, null, identifiable = linearised_covariance(J, s2, cond_threshold)
    se = jnp.sqrt(jnp.diagonal(cov))
    tq = student_t_quantile(jnp.asarray(0.975, dtype), dof)
    out = TrajectoryFit(
        osc=osc0.replace(**{k: theta[i] for i, k in enumerate(params)}),
        names=params,
        values=theta,
        covariance=cov,
        stderr=se,
        ci95=jnp.stack([theta - tq * se, theta + tq * se], axis=-1),
        correlation=cov / (se[:, None] * se[None, :]),
        residuals=r,
        sigma=jnp.sqrt(s2),
        dof=dof,
        result=result,
        steps=jnp.asarray(steps),
        condition_number=cond,
        null_direction=null,
        identifiable=identifiable,
    )
    if warn and not bool(out.identifiable):
        warnings.warn(
            f"trajectory fit is badly conditioned (condition number {float(cond):.3g}): "
            + identifiability_message(params, null, out.correlation),
            IdentifiabilityWarning,
            stacklevel=2,
        )
    return report_failures(
        "fit_trajectory", out.result, throw, out, what="fit(s)", field="TrajectoryFit.result"
    )
