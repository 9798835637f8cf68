r"""Starting laws for the curve fit: rough heuristics per law type from the data."""

from __future__ import annotations

import numpy as np
from jaxtyping import ArrayLike

from .._friction import (
    AbstractFrictionLaw,
    Cubic,
    ExponentialDecay,
    law_type,
    PoppStelter,
    RationalDecay,
    Stribeck,
)


__all__ = ["initial_guess", "resolve_start"]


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
    """The law class of a law, a law class or a law name."""
    if isinstance(law, str):
        return law_type(law)
    if isinstance(law, type) and issubclass(law, AbstractFrictionLaw):
        return law
    if isinstance(law, AbstractFrictionLaw):
        return type(law)
    raise TypeError(f"law must be a friction law, a law class or a name, got {law!r}")


def resolve_start(law, w, mu) -> AbstractFrictionLaw:
    """The starting law itself, or `initial_guess` for a law class or name."""
    if isinstance(law, AbstractFrictionLaw):
        return law
    return initial_guess(law, w, mu)
