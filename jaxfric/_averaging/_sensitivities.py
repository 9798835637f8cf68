r"""Sensitivities of the averaging results: exact derivatives of $g'(0)$, of the Hopf border
and of a cycle amplitude with respect to every parameter and to the friction slope at the
operating point (`jax.grad`; the implicit function theorem for the roots).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._friction import AbstractFrictionLaw
from .._oscillator import BeltOscillator
from .._report import ResultModule
from ._amplitude import _rate_scalar
from ._common import (
    check_method,
    check_name,
    check_osc,
    dtype_of,
    parameter_names,
    replace,
    require_single,
)
from ._cycles import averaging
from ._hopf import extended_damping as _K1, hopf_border


class _SlopePerturbed(AbstractFrictionLaw):
    r"""$\mu(w) + \varepsilon (w - V_{ref})$: a law whose slope at the operating point is changed
    by $\varepsilon$ while $\mu(V_{ref})$ stays fixed (private; for "friction slope" sensitivities)."""

    base: AbstractFrictionLaw
    eps: Array
    w_ref: Array
    parameter_names: ClassVar[tuple[str, ...]] = ()

    def __call__(self, w):
        return self.base(w) + self.eps * (jnp.asarray(w) - self.w_ref)

    def rescale(self, v_scale):
        return _SlopePerturbed(self.base.rescale(v_scale), self.eps * v_scale, self.w_ref / v_scale)


def _with_slope_perturbation(osc: BeltOscillator, eps) -> BeltOscillator:
    return BeltOscillator(
        D=osc.D, V0=osc.V0, law=_SlopePerturbed(osc.law, jnp.asarray(eps, dtype_of(osc)), osc.V0)
    )


class Sensitivities(ResultModule):
    r"""Derivatives of the averaging results with respect to every parameter (result of
    [`jaxfric.sensitivities`][]).

    Keys of the dicts: `"D"`, `"V0"`, every field of the law, and `"friction_slope"`: the slope
    $\mu'(V_0)$ at the operating point, varied by adding $\varepsilon (w - V_0)$ to $\mu$ (so
    $\mu(V_0)$ and all higher derivatives stay fixed).

    **Fields:**

    - `slope_at_zero`, `d_slope_at_zero`: $g'(0) = -K_1/2$ and its derivatives
      ($\partial/\partial D = -1$, $\partial/\partial(\text{friction slope}) = -1/2$, ...).
    - `border_parameter`, `hopf_border`, `d_hopf_border`: the border $p^*$ of
      [`jaxfric.hopf_border`][] and $dp^*/dq = -(\partial K_1/\partial q)/(\partial K_1/\partial p)$
      for every other parameter $q$ (evaluated at the border).
    - `cycle_amplitude`, `d_cycle_amplitude`: a cycle amplitude $A_2$ (NaN and empty dict if there
      is none) and $dA_2/dq = -(\partial g/\partial q)/(\partial g/\partial A)$ (implicit function
      theorem; exact).
    """

    parameter_names: tuple[str, ...] = eqx.field(static=True)
    slope_at_zero: Array
    d_slope_at_zero: dict
    border_parameter: str = eqx.field(static=True)
    hopf_border: Array
    d_hopf_border: dict
    cycle_amplitude: Array
    d_cycle_amplitude: dict


def _derivative(fun, osc: BeltOscillator, q: str):
    """d fun(osc) / d q for a parameter name or "friction_slope"."""
    if q == "friction_slope":
        return jax.grad(lambda e: fun(_with_slope_perturbation(osc, e)))(
            jnp.zeros((), dtype_of(osc))
        )
    return jax.grad(lambda p: fun(replace(osc, q, p)))(osc.parameter(q))


@eqx.filter_jit
def _sensitivities_core(osc, names, border, p_star, A, with_border, with_cycle, method, n_nodes):
    g1 = lambda o: -_K1(o) / 2
    d_g1 = {q: _derivative(g1, osc, q) for q in names}
    # Hopf border: IFT on K1(p*, q) = 0 at the border point
    d_border = {}
    if with_border:
        osc_b = replace(osc, border, p_star)
        dK_dp = _derivative(_K1, osc_b, border)
        for q in names:
            if q != border:
                d_border[q] = -_derivative(_K1, osc_b, q) / dK_dp
    # cycle amplitude: IFT on g(A*, q) = 0
    d_amp = {}
    if with_cycle:
        g = lambda o: _rate_scalar(o, A, method, n_nodes, None)
        dg_dA = jax.grad(lambda a: _rate_scalar(osc, a, method, n_nodes, None))(A)
        for q in names:
            d_amp[q] = -_derivative(g, osc, q) / dg_dA
    return g1(osc), d_g1, d_border, d_amp


def sensitivities(
    osc: BeltOscillator,
    *,
    border: str = "D",
    amplitude: ArrayLike | None = None,
    method: str = "quadrature",
    n_nodes: int = 64,
) -> Sensitivities:
    r"""Sensitivities of $g'(0)$, of the Hopf border and of a cycle amplitude with respect to
    $D$, $V_0$, every friction parameter and the friction slope at the operating point, by
    `jax.grad` (exact derivatives; implicit function theorem for the roots).

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][].
    - `border`: the parameter whose Hopf border is differentiated (see [`jaxfric.hopf_border`][]).
    - `amplitude`: the cycle amplitude to differentiate (a root of $g$, e.g.
      `av.cycles[0].amplitude`); default: the smallest cycle found by [`jaxfric.averaging`][];
      NaN skips the cycle part.
    - `method`, `n_nodes`: how $g$ is evaluated.

    **Returns:** a [`jaxfric.Sensitivities`][].
    """
    check_osc(osc)
    check_name(osc, border)
    check_method(method, osc, None)
    require_single(osc, "sensitivities", hint="call it once per oscillator")
    names = (*parameter_names(osc), "friction_slope")
    p_star = hopf_border(osc, border)
    if amplitude is None:
        av = averaging(osc, method=method, n_nodes=n_nodes)
        amplitude = av.cycles[0].amplitude if av.cycles else jnp.nan
    A = jnp.asarray(amplitude, dtype_of(osc))
    with_border = bool(jnp.isfinite(p_star))
    with_cycle = bool(jnp.isfinite(A))
    g1, d_g1, d_border, d_amp = _sensitivities_core(
        osc, names, border, p_star, A, with_border, with_cycle, method, n_nodes
    )
    return Sensitivities(
        parameter_names=names,
        slope_at_zero=g1,
        d_slope_at_zero=d_g1,
        border_parameter=border,
        hopf_border=p_star,
        d_hopf_border=d_border,
        cycle_amplitude=A,
        d_cycle_amplitude=d_amp,
    )
