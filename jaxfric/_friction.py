r"""Friction laws $\mu(w)$ for the relative sliding speed $w \ge 0$ (the paper's eqs. (2)-(4)
and (29)-(31), plus the Stribeck and tabulated laws).

Every law is a final `equinox.Module` under [`jaxfric.AbstractFrictionLaw`][]. Parameters
are array fields, so `jax.grad`, `jax.jacfwd` and `jax.vmap` reach them. A law is written in
whatever velocity unit its parameters carry (m/s for a physical law, the velocity scale
$\omega_0 L$ for a dimensionless one); [`jaxfric.AbstractFrictionLaw.rescale`][] converts
exactly.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ._checks import check_finite, check_positive, is_concrete


def _asarray(x):
    return jnp.asarray(x) if not isinstance(x, jax.Array) else x


def _float_array(x):
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    return x


class AbstractFrictionLaw(eqx.Module):
    r"""Base class of all friction laws.

    A friction law maps the magnitude of the relative velocity $w = v_0 - \dot x \ge 0$
    to a friction coefficient $\mu(w)$. Callers pass $|w|$; the direction of the friction
    force (`sign(w)`) is the oscillator's business.

    Subclasses implement `__call__` and `rescale`, and list their parameter fields in
    `parameter_names` (the fields `jaxfric.fit_friction` may adjust).
    """

    parameter_names: ClassVar[tuple[str, ...]] = ()

    @abc.abstractmethod
    def __call__(self, w: ArrayLike) -> Array:
        """Friction coefficient at relative speed `w >= 0` (any shape; broadcasts)."""

    @abc.abstractmethod
    def rescale(self, v_scale: ArrayLike) -> AbstractFrictionLaw:
        """The same curve in a new velocity unit.

        Returns the law `new` with `new(w / v_scale) == self(w)` exactly: for a physical law
        in m/s and `v_scale = omega0 * L` this is the dimensionless law of the paper's eq. (11).
        """

    def static_friction(self) -> Array:
        r"""Static friction coefficient $\mu(0)$ (the stick limit)."""
        return self(jnp.zeros((), dtype=self._dtype()))

    def slope(self, w: ArrayLike) -> Array:
        r"""Friction slope $d\mu/dw$ at `w` (elementwise, by forward-mode autodiff)."""
        w = _float_array(w)
        f = lambda s: self(s)  # noqa: E731
        return jnp.vectorize(jax.grad(f))(w)

    def derivatives(self, w: ArrayLike, order: int = 3) -> Array:
        r"""Taylor derivatives $[\mu(w), \mu'(w), ..., \mu^{(order)}(w)]$ at a scalar `w`."""
        w = _float_array(w)
        out = [self(w)]
        f = self.__call__
        for _ in range(order):
            f = jax.grad(f)
            out.append(f(w))
        return jnp.stack(out)

    def parameters(self) -> dict[str, Array]:
        """The law's parameters as a dict `{name: array}`."""
        return {name: getattr(self, name) for name in self.parameter_names}

    def replace(self, **changes) -> AbstractFrictionLaw:
        """A copy with some parameters replaced (validated as in the constructor)."""
        kwargs = self.parameters()
        kwargs.update(changes)
        return type(self)(**kwargs)

    def check_nonnegative(self, w_max: ArrayLike, *, name: str = "law", n: int = 513) -> None:
        """Raise `ValueError` if the law is negative or non-finite on `[0, w_max]`.

        Does nothing when called under a JAX transformation (values not concrete).
        """
        if not (is_concrete(w_max) and all(is_concrete(p) for p in jax.tree.leaves(self))):
            return
        w_max = float(np.asarray(w_max))
        w = np.linspace(0.0, w_max, n)
        # numpy leaves: weakly and strongly typed laws share one compiled evaluation
        law = jax.tree.map(lambda x: np.asarray(x) if eqx.is_array(x) else x, self)
        mu = np.asarray(_law_values(law, np.asarray(w, dtype=self._dtype())))
        if not np.all(np.isfinite(mu)):
            bad = w[~np.isfinite(mu)][0]
            raise ValueError(f"{name}: friction coefficient is not finite at w = {bad:g}")
        if np.any(mu < 0):
            bad = w[mu < 0][0]
            raise ValueError(
                f"{name}: friction coefficient must be >= 0 on the range used, "
                f"w in [0, {w_max:g}], but mu({bad:g}) = {mu[mu < 0][0]:g}"
            )

    def _dtype(self):
        leaves = [x for x in jax.tree.leaves(self) if hasattr(x, "dtype")]
        return jnp.result_type(*leaves) if leaves else jnp.result_type(float)

    def __repr__(self):  # compact, readable
        def fmt(x):
            a = np.asarray(x) if is_concrete(x) else None
            if a is None:
                return "<traced>"
            return f"{a.item():.6g}" if a.ndim == 0 else f"array{a.shape}"

        body = ", ".join(f"{k}={fmt(v)}" for k, v in self.parameters().items())
        return f"{type(self).__name__}({body})"


@eqx.filter_jit
def _law_values(law, w):
    """`law(w)` in one compiled kernel per law type (eagerly, every operation compiles)."""
    return law(w)


def _check_params(cls_name: str, **params) -> None:
    for k, v in params.items():
        check_finite(v, f"{cls_name}.{k}")


class ExponentialDecay(AbstractFrictionLaw):
    r"""Exponentially decaying friction, eq. (2):
    $\mu(w) = \mu_\infty + \Delta\mu\, e^{-\alpha w}$.

    **Arguments:**

    - `mu_inf`: kinetic friction at high speed, $\mu_\infty \ge 0$.
    - `dmu`: $\Delta\mu = \mu(0) - \mu_\infty$ (positive for a falling characteristic).
    - `alpha`: decay rate $\alpha \ge 0$ (s/m for a physical law, $a\,\omega_0 L$ dimensionless).

    !!! example

        ```python
        law = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)   # the paper's Fig. 5 fit
        law(0.0)   # 0.4
        ```
    """

    mu_inf: Array = eqx.field(converter=_float_array)
    dmu: Array = eqx.field(converter=_float_array)
    alpha: Array = eqx.field(converter=_float_array)
    parameter_names: ClassVar[tuple[str, ...]] = ("mu_inf", "dmu", "alpha")

    def __check_init__(self):
        _check_params("ExponentialDecay", mu_inf=self.mu_inf, dmu=self.dmu, alpha=self.alpha)
        check_positive(self.alpha, "ExponentialDecay.alpha", allow_zero=True)

    def __call__(self, w):
        w = _asarray(w)
        return self.mu_inf + self.dmu * jnp.exp(-self.alpha * w)

    def rescale(self, v_scale):
        return ExponentialDecay(self.mu_inf, self.dmu, self.alpha * v_scale)


class RationalDecay(AbstractFrictionLaw):
    r"""First-order (rational) truncation of the exponential law, eq. (3):
    $\mu(w) = \mu_\infty + \Delta\mu / (1 + \alpha w)$.

    **Arguments:** as [`jaxfric.ExponentialDecay`][] (`alpha >= 0`).
    """

    mu_inf: Array = eqx.field(converter=_float_array)
    dmu: Array = eqx.field(converter=_float_array)
    alpha: Array = eqx.field(converter=_float_array)
    parameter_names: ClassVar[tuple[str, ...]] = ("mu_inf", "dmu", "alpha")

    def __check_init__(self):
        _check_params("RationalDecay", mu_inf=self.mu_inf, dmu=self.dmu, alpha=self.alpha)
        check_positive(self.alpha, "RationalDecay.alpha", allow_zero=True)

    def __call__(self, w):
        w = _asarray(w)
        return self.mu_inf + self.dmu / (1.0 + self.alpha * w)

    def rescale(self, v_scale):
        return RationalDecay(self.mu_inf, self.dmu, self.alpha * v_scale)


class Cubic(AbstractFrictionLaw):
    r"""Cubic polynomial friction, eqs. (4)/(29):
    $\mu(w) = \mu_0 + k_1 w + k_2 w^2 + k_3 w^3$.

    **Arguments:**

    - `mu0`: static friction $\mu(0)$.
    - `k1`, `k2`, `k3`: polynomial coefficients (units (s/m)^j for a physical law,
      $(\omega_0 L)^j k_j$ dimensionless).
    """

    mu0: Array = eqx.field(converter=_float_array)
    k1: Array = eqx.field(converter=_float_array)
    k2: Array = eqx.field(converter=_float_array)
    k3: Array = eqx.field(converter=_float_array)
    parameter_names: ClassVar[tuple[str, ...]] = ("mu0", "k1", "k2", "k3")

    def __check_init__(self):
        _check_params("Cubic", mu0=self.mu0, k1=self.k1, k2=self.k2, k3=self.k3)

    def __call__(self, w):
        w = _asarray(w)
        return self.mu0 + w * (self.k1 + w * (self.k2 + w * self.k3))

    def rescale(self, v_scale):
        s = _float_array(v_scale)
        return Cubic(self.mu0, self.k1 * s, self.k2 * s**2, self.k3 * s**3)

    @classmethod
    def from_exponential(cls, law: ExponentialDecay) -> Cubic:
        r"""Third-order Taylor series of an exponential law about $w = 0$, eq. (30):
        $k_1 = -\Delta\mu\,\alpha$, $k_2 = \Delta\mu\,\alpha^2/2$, $k_3 = -\Delta\mu\,\alpha^3/6$."""
        if not isinstance(law, ExponentialDecay):
            raise TypeError(
                f"Cubic.from_exponential: law must be an ExponentialDecay, got {type(law).__name__}"
            )
        a, d = law.alpha, law.dmu
        return cls(law.mu_inf + d, -d * a, d * a**2 / 2, -d * a**3 / 6)


class PoppStelter(AbstractFrictionLaw):
    r"""Falling-then-rising friction with a viscous influence (Popp/Stelter type), eq. (31):
    $\mu(w) = \mu_0 - \Delta\mu\,(3 w / (2 v_m) - w^3 / (2 v_m^3))$.

    Minimum $\mu_0 - \Delta\mu$ at $w = v_m$, rising again beyond it.

    **Arguments:**

    - `mu0`: static friction $\mu(0)$.
    - `dmu`: drop to the minimum.
    - `vm`: speed of the minimum, `vm > 0`.
    """

    mu0: Array = eqx.field(converter=_float_array)
    dmu: Array = eqx.field(converter=_float_array)
    vm: Array = eqx.field(converter=_float_array)
    parameter_names: ClassVar[tuple[str, ...]] = ("mu0", "dmu", "vm")

    def __check_init__(self):
        _check_params("PoppStelter", mu0=self.mu0, dmu=self.dmu, vm=self.vm)
        check_positive(self.vm, "PoppStelter.vm")

    def __call__(self, w):
        s = _asarray(w) / self.vm
        return self.mu0 - self.dmu * (1.5 * s - 0.5 * s**3)

    def rescale(self, v_scale):
        return PoppStelter(self.mu0, self.dmu, self.vm / v_scale)


class Stribeck(AbstractFrictionLaw):
    r"""General Stribeck curve:
    $\mu(w) = \mu_c + (\mu_s - \mu_c)\, e^{-(w / v_s)^\delta} + \mu_v\, w$.

    **Arguments:**

    - `mu_c`: Coulomb (kinetic) level $\mu_c$.
    - `mu_s`: static friction $\mu_s = \mu(0)$.
    - `v_s`: Stribeck speed, `v_s > 0`.
    - `delta`: shape exponent, `delta > 0` (1: exponential law, 2: Gaussian).
    - `viscous`: viscous coefficient $\mu_v$ (per unit speed), default 0.

    For `delta < 1` the curve has an infinite slope at `w = 0`; its autodiff derivative there
    is reported as the finite one-sided value of the safe branch (0), never NaN.
    """

    mu_c: Array = eqx.field(converter=_float_array)
    mu_s: Array = eqx.field(converter=_float_array)
    v_s: Array = eqx.field(converter=_float_array)
    delta: Array = eqx.field(converter=_float_array)
    viscous: Array = eqx.field(converter=_float_array)
    parameter_names: ClassVar[tuple[str, ...]] = ("mu_c", "mu_s", "v_s", "delta", "viscous")

    def __init__(self, mu_c, mu_s, v_s, delta=1.0, viscous=0.0):
        self.mu_c = mu_c
        self.mu_s = mu_s
        self.v_s = v_s
        self.delta = delta
        self.viscous = viscous

    def __check_init__(self):
        _check_params(
            "Stribeck",
            mu_c=self.mu_c,
            mu_s=self.mu_s,
            v_s=self.v_s,
            delta=self.delta,
            viscous=self.viscous,
        )
        check_positive(self.v_s, "Stribeck.v_s")
        check_positive(self.delta, "Stribeck.delta")

    def __call__(self, w):
        w = _asarray(w)
        pos = w > 0
        w_safe = jnp.where(pos, w, jnp.ones_like(w))
        power = jnp.where(pos, jnp.exp(self.delta * jnp.log(w_safe / self.v_s)), 0.0)
        return self.mu_c + (self.mu_s - self.mu_c) * jnp.exp(-power) + self.viscous * w

    def rescale(self, v_scale):
        return Stribeck(
            self.mu_c, self.mu_s, self.v_s / v_scale, self.delta, self.viscous * v_scale
        )


def _pchip_slopes(x: Array, y: Array) -> Array:
    """Fritsch-Carlson (PCHIP) knot slopes: monotone-preserving, as scipy's PchipInterpolator."""
    h = jnp.diff(x)
    delta = jnp.diff(y) / h
    if x.shape[0] == 2:
        return jnp.stack([delta[0], delta[0]])
    d0, d1 = delta[:-1], delta[1:]
    h0, h1 = h[:-1], h[1:]
    w1 = 2 * h1 + h0
    w2 = h1 + 2 * h0
    same = (d0 * d1) > 0
    d0s = jnp.where(same, d0, 1.0)
    d1s = jnp.where(same, d1, 1.0)
    interior = jnp.where(same, (w1 + w2) / (w1 / d0s + w2 / d1s), 0.0)

    def end(h0, h1, m0, m1):
        d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
        d = jnp.where(jnp.sign(d) != jnp.sign(m0), 0.0, d)
        d = jnp.where((jnp.sign(m0) != jnp.sign(m1)) & (jnp.abs(d) > 3 * jnp.abs(m0)), 3 * m0, d)
        return d

    first = end(h[0], h[1], delta[0], delta[1])
    last = end(h[-1], h[-2], delta[-1], delta[-2])
    return jnp.concatenate([first[None], interior, last[None]])


class Tabulated(AbstractFrictionLaw):
    r"""A measured friction curve $\mu(w_i)$, interpolated smoothly and monotonically.

    Piecewise-cubic Hermite interpolation with Fritsch-Carlson (PCHIP) slopes: $C^1$,
    differentiable in `w` and in the tabulated values, and monotone wherever the data are.
    Beyond the last point the curve continues linearly with the end slope.

    **Arguments:**

    - `w`: 1-D array of speeds, `w[0] >= 0`, strictly increasing, at least 2 points.
    - `mu`: friction coefficients at `w`, same shape.
    """

    w: Array = eqx.field(converter=_float_array)
    mu: Array = eqx.field(converter=_float_array)
    parameter_names: ClassVar[tuple[str, ...]] = ("mu",)

    def __check_init__(self):
        if self.w.ndim != 1 or self.w.shape != self.mu.shape:
            raise ValueError(
                f"Tabulated: w and mu must be 1-D arrays of the same length, got shapes "
                f"{self.w.shape} and {self.mu.shape}"
            )
        if self.w.shape[0] < 2:
            raise ValueError("Tabulated: need at least 2 points (w, mu)")
        check_finite(self.w, "Tabulated.w")
        check_finite(self.mu, "Tabulated.mu")
        if is_concrete(self.w):
            w = np.asarray(self.w)
            if np.any(np.diff(w) <= 0):
                i = int(np.argmax(np.diff(w) <= 0))
                raise ValueError(
                    "Tabulated.w must be strictly increasing, but "
                    f"w[{i}] = {w[i]:g} >= w[{i + 1}] = {w[i + 1]:g}"
                )
            if w[0] < 0:
                raise ValueError(f"Tabulated.w must be >= 0 (relative speeds), got w[0] = {w[0]:g}")

    def parameters(self):
        return {"mu": self.mu}

    def replace(self, **changes):
        return Tabulated(changes.get("w", self.w), changes.get("mu", self.mu))

    def __call__(self, w):
        w = _asarray(w)
        x, y = self.w, self.mu
        d = _pchip_slopes(x, y)
        n = x.shape[0]
        i = jnp.clip(jnp.searchsorted(x, w, side="right") - 1, 0, n - 2)
        x0, x1 = x[i], x[i + 1]
        y0, y1 = y[i], y[i + 1]
        d0, d1 = d[i], d[i + 1]
        h = x1 - x0
        # no clip here: jnp.clip has a half gradient at its bounds, i.e. at the knots
        t_in = (w - x0) / h
        h00 = (1 + 2 * t_in) * (1 - t_in) ** 2
        h10 = t_in * (1 - t_in) ** 2
        h01 = t_in**2 * (3 - 2 * t_in)
        h11 = t_in**2 * (t_in - 1)
        inside = h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1
        below = y[0] + d[0] * (w - x[0])
        above = y[-1] + d[-1] * (w - x[-1])
        return jnp.where(w < x[0], below, jnp.where(w > x[-1], above, inside))

    def rescale(self, v_scale):
        return Tabulated(self.w / v_scale, self.mu)


def all_law_types() -> tuple[type[AbstractFrictionLaw], ...]:
    """Every concrete friction-law class jaxfric ships."""
    return (ExponentialDecay, RationalDecay, Cubic, PoppStelter, Stribeck, Tabulated)


_LAW_NAMES: dict[str, type[AbstractFrictionLaw]] = {
    "exponential": ExponentialDecay,
    "exponentialdecay": ExponentialDecay,
    "rational": RationalDecay,
    "rationaldecay": RationalDecay,
    "cubic": Cubic,
    "popp-stelter": PoppStelter,
    "poppstelter": PoppStelter,
    "popp_stelter": PoppStelter,
    "stribeck": Stribeck,
}


def law_type(name: str) -> type[AbstractFrictionLaw]:
    """The friction-law class called `name` (`"exponential"`, `"rational"`, `"cubic"`,
    `"popp-stelter"`, `"stribeck"`; case and spaces ignored), as [`jaxfric.law_from_name`][]
    reads it."""
    key = name.lower().replace(" ", "")
    if key not in _LAW_NAMES:
        raise ValueError(
            f"law: unknown friction law {name!r}; choose one of "
            "'exponential', 'rational', 'cubic', 'popp-stelter', 'stribeck'"
        )
    return _LAW_NAMES[key]


def law_from_name(name: str, **params) -> AbstractFrictionLaw:
    """Build a law from its name (as [`jaxfric.law_type`][] reads it) and keyword parameters,
    as the CLI and config files do."""
    cls = law_type(name)
    try:
        return cls(**params)
    except TypeError as e:
        names = ", ".join(cls.parameter_names)
        raise ValueError(f"law {name!r}: parameters are {names} ({e})") from None
