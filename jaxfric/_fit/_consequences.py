r"""Stability consequences of a fitted friction law: slope, Hopf border and Hopf type at an
operating point, each with a delta-method interval and a sampling check."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.random as jr
import numpy as np
from jaxtyping import Array, ArrayLike

from .._averaging import averaging, hopf_border
from .._friction import AbstractFrictionLaw
from .._oscillator import BeltOscillator, require_single
from .._report import ResultModule
from ._curve import FitResult
from ._reparam import law_with
from ._report import to_data, values_repr
from ._statistics import normal_cdf, student_t_quantile


__all__ = ["UncertainValue", "StabilityConsequences", "stability_consequences"]


class UncertainValue(ResultModule):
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

    def to_dict(self) -> dict:
        """The fields as plain data (floats and lists)."""
        return to_data(self)

    def __repr__(self):
        return values_repr(self)

    def __str__(self):
        lo, hi = (float(x) for x in self.ci95)
        slo, shi = (float(x) for x in self.sample_ci95)
        return (
            f"{float(self.value):.6g} +- {float(self.stderr):.3g} "
            f"(95 %: [{lo:.6g}, {hi:.6g}]; sampled [{slo:.6g}, {shi:.6g}])"
        )


class StabilityConsequences(ResultModule):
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

    def to_dict(self) -> dict:
        """The fields as plain data (floats, strings and nested dicts), e.g. for JSON."""
        return to_data(self)

    def __repr__(self):
        return values_repr(self)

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
        law_nd = law_with(self.law, self.names, theta).rescale(self.vel)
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
    if np.ndim(fit.values) != 1:
        raise ValueError("stability_consequences: pass one (unbatched) FitResult")
    require_single(osc, "stability_consequences", hint="call it once per oscillator")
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
        prob_subcritical_delta=normal_cdf(qhat[2] / se[2]),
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
    estimate, an independent check by quadrature of the closed forms."""
    law_nd = law_with(base, names, theta).rescale(vel)
    o = BeltOscillator(D=osc.D, V0=osc.V0, law=law_nd, scales=osc.scales)
    av = averaging(o)
    return jnp.asarray(hopf_border(o, "D")), jnp.asarray(av.cubic_coefficient), str(av.hopf_type)
