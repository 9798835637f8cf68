r"""The mass-on-a-belt oscillator: the model (1), its linear stability (5)-(9) and the
dimensionless form (10)-(11) of the paper.

Dimensionless form, eqs. (10)-(11):

$$\xi'' + 2 D \xi' + \xi = \operatorname{sign}(w)\, \mu(|w|), \qquad w = V_0 - \xi',$$

with stick ($w = 0$) while $|\xi + 2 D V_0| \le \mu(0)$.
"""

from __future__ import annotations

import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ._checks import check_finite, check_positive, is_concrete
from ._enum import EnumerationItem, PORTRAIT
from ._friction import _float_array, AbstractFrictionLaw, ExponentialDecay, Tabulated
from ._report import ResultModule


class Scales(ResultModule):
    r"""Physical parameters and the scales of the dimensionless form.

    $L = N / c$ (length), $\omega_0 = \sqrt{c/m}$ (rate), velocity scale $\omega_0 L$.
    """

    m: Array = eqx.field(converter=_float_array)
    c: Array = eqx.field(converter=_float_array)
    d: Array = eqx.field(converter=_float_array)
    N: Array = eqx.field(converter=_float_array)
    v0: Array = eqx.field(converter=_float_array)

    @property
    def L(self) -> Array:
        """Length scale $L = N / c$ in m."""
        return self.N / self.c

    @property
    def omega0(self) -> Array:
        """Natural angular frequency $\\omega_0 = \\sqrt{c/m}$ in rad/s."""
        return jnp.sqrt(self.c / self.m)

    @property
    def velocity(self) -> Array:
        """Velocity scale $\\omega_0 L$ in m/s."""
        return self.omega0 * self.L

    @property
    def time(self) -> Array:
        """Time scale $1/\\omega_0$ in s."""
        return 1.0 / self.omega0

    def to_dict(self) -> dict[str, float]:
        """The physical parameters and scales as a JSON-friendly dict of Python floats
        (`m`, `c`, `d`, `N`, `v0`, `omega0`, `L`, `velocity_scale`; SI units)."""
        vals = {
            "m": self.m,
            "c": self.c,
            "d": self.d,
            "N": self.N,
            "v0": self.v0,
            "omega0": self.omega0,
            "L": self.L,
            "velocity_scale": self.velocity,
        }
        return {k: float(np.asarray(v)) for k, v in vals.items()}

    def summary(self):
        """Deprecated: returns the dict of [`to_dict`][jaxfric.Scales.to_dict] for one release
        (with a `DeprecationWarning`); from 0.3 it returns text, as every result's `summary()`."""
        warnings.warn(
            "Scales.summary() returning a dict is deprecated; use Scales.to_dict() "
            "(summary() returns text from 0.3)",
            DeprecationWarning,
            stacklevel=3,  # past the equinox method wrapper
        )
        return self.to_dict()


class LinearStability(ResultModule):
    r"""Linear stability of steady sliding, eqs. (6)-(9).

    The linearisation is $z'' + K_1 z' + z = 0$ with the *extended damping*
    $K_1 = 2D + \mu'(V_0)$ (dimensionless; in physical terms $d + N\mu'(v_0) > 0$).

    **Fields:**

    - `extended_damping`: $K_1$.
    - `eigenvalues`: complex array `(2,)` (the batch shape + `(2,)` for a batch), roots of $\lambda^2 + K_1 \lambda + 1 = 0$
      (dimensionless; multiply by $\omega_0$ for rad/s).
    - `stable`: `K1 > 0` (both eigenvalues in the open left half plane).
    - `hyperbolic`: `K1 != 0` (no eigenvalue on the imaginary axis).
    - `node_focus_margin`: $K_1^2 - 4$: negative for a focus, positive for a node; its zeros are
      the borders cond. 1 ($K_1 = 2$) and cond. 4 ($K_1 = -2$) of Fig. 9.
    """

    extended_damping: Array
    eigenvalues: Array
    stable: Array
    hyperbolic: Array
    node_focus_margin: Array

    @property
    def portrait(self) -> EnumerationItem:
        r"""The type of the steady state as a [`jaxfric.PORTRAIT`][] item (batched like
        `extended_damping`; traceable): a node for $|K_1| \ge 2$, a focus for
        $0 < |K_1| < 2$, `center` at $K_1 = 0$."""
        K1 = jnp.asarray(self.extended_damping)
        code = jnp.where(
            K1 > 0,
            jnp.where(K1 >= 2, 2, 1),
            jnp.where(K1 < 0, jnp.where(K1 <= -2, -2, -1), 0),
        )
        return PORTRAIT.from_code(code)

    @property
    def kind(self):
        """`"stable focus"`, `"stable node"`, `"unstable focus"`, `"unstable node"`,
        `"center"` (non-hyperbolic, K1 = 0), or the degenerate `"stable/unstable improper node"`
        at K1 = +-2. A string for one oscillator; for a batched one a numpy array of strings of
        the batch shape."""
        k = np.asarray(self.extended_damping)
        m = np.asarray(self.node_focus_margin)
        if k.ndim == 0:
            return _stability_kind(float(k), float(m))
        kinds = [_stability_kind(float(a), float(b)) for a, b in zip(k.ravel(), m.ravel())]
        return np.array(kinds, dtype=object).reshape(k.shape).astype(str)


def _stability_kind(k: float, m: float) -> str:
    if k == 0.0:
        return "center"
    side = "stable" if k > 0 else "unstable"
    if m == 0.0:
        return f"{side} improper node"
    return f"{side} {'node' if m > 0 else 'focus'}"


class BeltOscillator(eqx.Module):
    r"""The dimensionless mass-on-a-belt oscillator, the paper's eqs. (10)-(11).

    $\xi'' + 2 D \xi' + \xi = \operatorname{sign}(w)\, \mu(|w|)$, $w = V_0 - \xi'$,
    $\tau = \omega_0 t$, $\xi = x / L$.

    **Arguments:**

    - `D`: damping ratio $D = d / (2 m \omega_0) \ge 0$.
    - `V0`: dimensionless belt speed $V_0 = v_0 / (\omega_0 L) > 0$.
    - `law`: the friction law in dimensionless velocity (see
      [`jaxfric.AbstractFrictionLaw.rescale`][]).
    - `scales`: optional [`jaxfric.Scales`][] of the physical system (set by `from_physical`).

    !!! example

        ```python
        osc = jf.BeltOscillator.paper_example(D=0.04)
        osc.steady_state()            # xi_S = mu(V0)
        osc.linear_stability().stable # True: D is above the border 0.03654
        ```
    """

    D: Array = eqx.field(converter=_float_array)
    V0: Array = eqx.field(converter=_float_array)
    law: AbstractFrictionLaw
    scales: Scales | None = None

    def __check_init__(self):
        if not isinstance(self.law, AbstractFrictionLaw):
            raise TypeError(
                f"BeltOscillator.law must be a jaxfric friction law, got {type(self.law).__name__}"
            )
        check_positive(self.D, "D (damping ratio)", allow_zero=True)
        check_positive(self.V0, "V0 (dimensionless belt speed)")
        # the sampled check needs one law (a batched law would broadcast against the samples)
        if is_concrete(self.V0) and np.ndim(self.V0) == 0 and not batched_fields(self.law):
            self.law.check_nonnegative(self.V0, name="law (on w in [0, V0])")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_physical(
        cls,
        *,
        m: ArrayLike,
        c: ArrayLike,
        d: ArrayLike,
        N: ArrayLike,
        v0: ArrayLike,
        law: AbstractFrictionLaw,
    ) -> BeltOscillator:
        r"""Build the dimensionless oscillator from SI values, eq. (10).

        **Arguments:**

        - `m`: mass in kg (> 0); `c`: spring stiffness in N/m (> 0); `d`: viscous damping in
          N s/m (>= 0); `N`: normal force in N (> 0); `v0`: belt speed in m/s (> 0).
        - `law`: friction law with velocities in m/s.

        **Returns:** a `BeltOscillator` with `D = d / (2 m omega0)`, `V0 = v0 / (omega0 L)`,
        the law rescaled by `omega0 L`, and `scales` kept for unit conversion.
        """
        for name, val in (("m", m), ("c", c), ("N", N), ("v0", v0)):
            check_positive(val, f"{name}")
        check_positive(d, "d (viscous damping)", allow_zero=True)
        if not isinstance(law, AbstractFrictionLaw):
            raise TypeError(f"law must be a jaxfric friction law, got {type(law).__name__}")
        law.check_nonnegative(v0, name="law (on w in [0, v0])")
        sc = Scales(m=m, c=c, d=d, N=N, v0=v0)
        D = sc.d / (2 * sc.m * sc.omega0)
        V0 = sc.v0 / sc.velocity
        return cls(D=D, V0=V0, law=law.rescale(sc.velocity), scales=sc)

    @classmethod
    def paper_example(cls, D: ArrayLike = 0.04, law: AbstractFrictionLaw | None = None):
        r"""The example of the paper, section 3.3: $N = 9000$ N, $m = 1$ kg,
        $\omega_0 = 5000$ rad/s, $v_0 = 1$ m/s, and the exponential law with
        $\mu_\infty = 0.25$, $\Delta\mu = 0.15$, $a = 2$ s/m (a physical law may be passed
        instead). `D` is the caller's damping ratio; the Hopf border is at $D = 0.03654$."""
        check_positive(D, "D (damping ratio)", allow_zero=True)
        if law is None:
            law = ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)
        m, omega0 = 1.0, 5000.0
        D = _float_array(D)
        return cls.from_physical(
            m=m, c=m * omega0**2, d=2 * D * m * omega0, N=9000.0, v0=1.0, law=law
        )

    def replace(self, **changes) -> BeltOscillator:
        """A copy with `D`, `V0` and/or friction-law parameters (by field name) replaced.

        Physical scales are dropped when `D` or `V0` change (they would no longer match).
        """
        law_names = set(self.law.parameter_names)
        law_changes = {k: v for k, v in changes.items() if k in law_names}
        unknown = set(changes) - law_names - {"D", "V0"}
        if unknown:
            raise ValueError(
                f"replace: unknown parameter(s) {sorted(unknown)}; allowed are 'D', 'V0' and "
                f"the law's {list(self.law.parameter_names)}"
            )
        law = self.law.replace(**law_changes) if law_changes else self.law
        D = changes.get("D", self.D)
        V0 = changes.get("V0", self.V0)
        scales = self.scales if ("D" not in changes and "V0" not in changes) else None
        return BeltOscillator(D=D, V0=V0, law=law, scales=scales)

    def parameter(self, name: str) -> Array:
        """The value of a parameter by name: `"D"`, `"V0"` or a friction-law field."""
        if name in ("D", "V0"):
            return getattr(self, name)
        if name in self.law.parameter_names:
            return getattr(self.law, name)
        raise ValueError(
            f"unknown parameter {name!r}; allowed are 'D', 'V0' and the law's "
            f"{list(self.law.parameter_names)}"
        )

    # ------------------------------------------------------------------ dynamics
    def friction(self, w: ArrayLike) -> Array:
        r"""Signed friction $\operatorname{sign}(w)\,\mu(|w|)$ for slip (`w != 0`); 0 at `w == 0`."""
        w = jnp.asarray(w)
        return jnp.sign(w) * self.law(jnp.abs(w))

    def acceleration(self, xi: ArrayLike, v: ArrayLike, direction: ArrayLike) -> Array:
        r"""$\xi''$ in slip with friction direction `direction` ($= \operatorname{sign} w$, +-1).

        Structure-of-arrays form: `xi`, `v` and `direction` broadcast.
        """
        w = self.V0 - v
        return -2.0 * self.D * v - xi + direction * self.law(direction * w)

    def vector_field(self, t, y: ArrayLike, args=None) -> Array:
        r"""The slip vector field $(\xi', \xi'')$ with $\operatorname{sign}(w)$, for
        `y[..., 2]`; diffrax-compatible signature `(t, y, args)`."""
        y = jnp.asarray(y)
        xi, v = y[..., 0], y[..., 1]
        w = self.V0 - v
        a = -2.0 * self.D * v - xi + self.friction(w)
        return jnp.stack([v, a], axis=-1)

    def sliding_vector_field(self, y: ArrayLike) -> Array:
        """The vector field of forward sliding (`w > 0`, no switch), for `y[..., 2]`."""
        y = jnp.asarray(y)
        xi, v = y[..., 0], y[..., 1]
        return jnp.stack([v, self.acceleration(xi, v, 1.0)], axis=-1)

    def steady_state(self) -> Array:
        r"""Steady sliding position $\xi_S = \mu(V_0)$ (eq. 5, dimensionless)."""
        return self.law(self.V0)

    def equilibrium(self) -> Array:
        """The steady-sliding state `(xi_S, 0)`."""
        xs = self.steady_state()
        return jnp.stack([xs, jnp.zeros_like(xs)])

    def friction_slope(self) -> Array:
        r"""Friction slope at the operating point, $\mu'(V_0)$ (dimensionless)."""
        return self.law.slope(self.V0)

    def linear_stability(self) -> LinearStability:
        """Linear stability of steady sliding (eqs. 6-9); see [`jaxfric.LinearStability`][].

        Elementwise for batched parameter fields (the values of `jax.vmap`): every field of
        the result has the batch shape (`eigenvalues`: the batch shape + `(2,)`)."""
        V0 = jnp.broadcast_to(self.V0, jnp.broadcast_shapes(jnp.shape(self.V0), self._shape()))
        # d mu / dw at w = V0, elementwise over a batch (the law is elementwise in w)
        slope = jax.jvp(self.law, (V0,), (jnp.ones_like(V0),))[1]
        k1 = 2.0 * self.D + slope
        disc = jax.lax.complex(k1**2 - 4.0, jnp.zeros_like(k1))  # complex of k1's precision
        root = jnp.sqrt(disc)
        lam = jnp.stack([(-k1 + root) / 2, (-k1 - root) / 2], axis=-1)
        return LinearStability(
            extended_damping=k1,
            eigenvalues=lam,
            stable=k1 > 0,
            hyperbolic=k1 != 0,
            node_focus_margin=k1**2 - 4.0,
        )

    def _shape(self) -> tuple[int, ...]:
        """Broadcast shape of D and the law's scalar fields (a tabulated curve is no batch)."""
        shapes = [jnp.shape(self.D)]
        if not isinstance(self.law, Tabulated):
            shapes += [jnp.shape(x) for x in jax.tree.leaves(self.law)]
        return jnp.broadcast_shapes(*shapes)

    @property
    def mu_static(self) -> Array:
        """Static friction $\\mu(0)$."""
        return self.law.static_friction()

    def stick_exit_state(self) -> Array:
        r"""The common state at which every stick phase ends: $(\mu(0) - 2 D V_0,\ V_0)$."""
        xe = self.mu_static - 2.0 * self.D * self.V0
        return jnp.stack([xe, jnp.broadcast_to(self.V0, xe.shape).astype(xe.dtype)])

    def can_stick(self, xi: ArrayLike) -> Array:
        r"""The stick test $|\xi + 2 D V_0| \le \mu(0)$ at `w = 0`."""
        return jnp.abs(jnp.asarray(xi) + 2.0 * self.D * self.V0) <= self.mu_static

    # ------------------------------------------------------------------ units
    def _require_scales(self) -> Scales:
        if self.scales is None:
            raise ValueError(
                "this oscillator has no physical scales; build it with "
                "BeltOscillator.from_physical(...) to convert units"
            )
        return self.scales

    def to_physical_state(self, y: ArrayLike) -> Array:
        """Dimensionless `y[..., 2] = (xi, xi')` to `(x [m], x' [m/s])`."""
        sc = self._require_scales()
        y = jnp.asarray(y)
        return jnp.stack([y[..., 0] * sc.L, y[..., 1] * sc.velocity], axis=-1)

    def from_physical_state(self, y: ArrayLike) -> Array:
        """`(x [m], x' [m/s])` to dimensionless `(xi, xi')`."""
        sc = self._require_scales()
        y = jnp.asarray(y)
        return jnp.stack([y[..., 0] / sc.L, y[..., 1] / sc.velocity], axis=-1)

    def to_physical_time(self, tau: ArrayLike) -> Array:
        """Dimensionless time `tau` to seconds."""
        return jnp.asarray(tau) * self._require_scales().time

    def from_physical_time(self, t: ArrayLike) -> Array:
        """Seconds to dimensionless time `tau = omega0 t`."""
        return jnp.asarray(t) / self._require_scales().time

    def __repr__(self):
        def f(x):
            return f"{float(np.asarray(x)):.6g}" if is_concrete(x) and np.ndim(x) == 0 else "..."

        return f"BeltOscillator(D={f(self.D)}, V0={f(self.V0)}, law={self.law!r})"


def _is_curve(x) -> bool:
    return isinstance(x, Tabulated)


def batch_shape(osc: BeltOscillator) -> tuple[int, ...]:
    """The broadcast shape of the oscillator's parameter fields (`()` for a single oscillator).

    `D`, `V0` and the law's scalar fields count; a [`jaxfric.Tabulated`][] law's `w` and `mu`
    are one curve, never a batch.
    """
    shapes = []
    for leaf in jax.tree.leaves((osc.D, osc.V0, osc.law), is_leaf=_is_curve):
        if not _is_curve(leaf):
            shapes.append(np.shape(leaf))
    try:
        return tuple(np.broadcast_shapes(*shapes))
    except ValueError:
        raise ValueError(
            "the oscillator's parameter fields (D, V0 and the law's fields) must broadcast to "
            f"one batch shape, got shapes {sorted(set(shapes))}"
        ) from None


def batched_fields(obj: BeltOscillator | AbstractFrictionLaw) -> dict[str, tuple[int, ...]]:
    """`{name: shape}` of the parameter fields that are arrays: `D`, `V0`, `law.<field>` of an
    oscillator, or `<field>` of a friction law (a tabulated curve is never a batch); empty for
    a single parameter set."""
    if isinstance(obj, AbstractFrictionLaw):
        if _is_curve(obj):
            return {}
        values = {name: getattr(obj, name) for name in obj.parameter_names}
    else:
        law = (
            {} if _is_curve(obj.law) else {n: getattr(obj.law, n) for n in obj.law.parameter_names}
        )
        values = {"D": obj.D, "V0": obj.V0, **{f"law.{k}": v for k, v in law.items()}}
    return {k: tuple(np.shape(v)) for k, v in values.items() if np.ndim(v) != 0}


def lane_broadcast(
    osc: BeltOscillator, shape, function: str, name: str, trailing: tuple[int, ...] = ()
) -> tuple[int, ...]:
    """The lane shape of an oscillator's batch and an array argument `name` whose batch shape
    is `shape` (one parameter set per lane): their broadcast, or a `ValueError` naming the
    batched fields (`trailing`: the argument's axes after its batch, e.g. `(2,)` for states)."""
    try:
        return tuple(np.broadcast_shapes(batch_shape(osc), tuple(shape)))
    except ValueError:
        listed = ", ".join(f"{k} (shape {v})" for k, v in batched_fields(osc).items())
        raise ValueError(
            f"{function}: the batched parameter(s) {listed} give one parameter set per lane "
            f"and must broadcast with {name} (shape {tuple(shape) + trailing}); pass {name} of "
            f"shape {batch_shape(osc) + trailing} (one per parameter set), or loop over the "
            "parameter sets"
        ) from None


def lanes_of(osc: BeltOscillator, shape: tuple[int, ...]) -> BeltOscillator:
    """`osc` with every parameter leaf broadcast to `shape` and flattened to `(prod(shape),)`:
    one parameter set per lane of the integrator core (a tabulated curve is shared by all
    lanes; physical scales are dropped). Built leaf by leaf (no constructor checks)."""
    n = int(np.prod(shape, dtype=int))
    if osc.scales is not None:
        osc = eqx.tree_at(lambda o: o.scales, osc, None)
    return jax.tree.map(
        lambda x: x if _is_curve(x) else jnp.reshape(jnp.broadcast_to(x, shape), (n,)),
        osc,
        is_leaf=_is_curve,
    )


def lane_axes(osc: BeltOscillator):
    """`in_axes` of `jax.vmap` over an oscillator made by `lanes_of` (0 for the parameter
    leaves, `None` for a tabulated curve)."""
    return jax.tree.map(lambda x: None if _is_curve(x) else 0, osc, is_leaf=_is_curve)


def require_single(
    osc: BeltOscillator | AbstractFrictionLaw,
    function: str,
    *,
    name: str = "osc",
    hint: str = "loop over the parameter sets (or use jax.vmap over the oscillator)",
) -> None:
    """Raise a `ValueError` naming the batched parameter fields, for a function that takes one
    parameter set only (the one check of every such public function; other types pass, for the
    function's own type check)."""
    if not isinstance(osc, BeltOscillator | AbstractFrictionLaw):
        return
    fields = batched_fields(osc)
    if fields:
        what = "friction law" if isinstance(osc, AbstractFrictionLaw) else "oscillator"
        listed = ", ".join(f"{k} (shape {v})" for k, v in fields.items())
        raise ValueError(
            f"{function}: {name} must be a single {what}, got batched parameter(s) {listed}; {hint}"
        )


def check_state(y0: ArrayLike, name: str = "y0") -> None:
    """Raise `ValueError` unless `y0` has a trailing axis of size 2 and is finite."""
    shape = jnp.shape(y0)
    if len(shape) == 0 or shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2) = (xi, xi'), got shape {shape}")
    check_finite(y0, name)
