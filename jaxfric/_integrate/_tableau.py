"""Explicit Runge-Kutta tableaus (static, hashable) and the structure-of-arrays RK step."""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from .._deprecated import warn_deprecated


class _TableauFields(NamedTuple):
    name: str
    order: int
    c: tuple
    a: tuple
    b: tuple


# consistency conditions are sums of float rationals: a relative tolerance a few thousand
# rounding errors wide, scaled by the magnitude of the summed coefficients
_RTOL = 1e-12


def _as_floats(field: str, values) -> tuple:
    try:
        out = tuple(float(x) for x in values)
    except (TypeError, ValueError):
        raise ValueError(
            f"ButcherTableau {field} must be a sequence of real numbers, got {values!r}"
        ) from None
    if not all(np.isfinite(out)):
        raise ValueError(f"ButcherTableau {field} must be finite, got {values!r}")
    return out


def _close(total: float, target: float, terms) -> bool:
    scale = max(1.0, abs(target), sum(abs(x) for x in terms))
    return abs(total - target) <= _RTOL * scale


class ButcherTableau(_TableauFields):
    r"""An explicit Runge-Kutta scheme (static structure, hashable).

    **Fields:** `name`, `order`, `c` (nodes), `a` (lower-triangular rows, `a[i]` has `i`
    entries), `b` (weights). If the last stage is evaluated at the step end with weights `b`
    (first same as last, FSAL) the step-end derivative is taken from it.

    The construction checks that the scheme is explicit and consistent: `c`, `a` and `b` have
    one entry per stage, `a[i]` has exactly `i` entries (strictly lower triangular), `c[0] = 0`,
    `c[i]` equals the row sum of `a[i]`, and the weights `b` sum to 1 (to a relative
    tolerance of 1e-12); otherwise a ValueError names the field. Sequences (lists, arrays) are
    stored as tuples of Python floats.
    """

    __slots__ = ()

    def __new__(cls, name: str, order: int, c, a, b):
        if not isinstance(name, str):
            raise ValueError(f"ButcherTableau name must be a str, got {name!r}")
        integral = (
            isinstance(order, (int, np.integer, float, np.floating)) and float(order).is_integer()
        )
        if isinstance(order, bool) or not integral or order < 1:
            raise ValueError(f"ButcherTableau order must be an integer >= 1, got {order!r}")
        c = _as_floats("c", c)
        b = _as_floats("b", b)
        try:
            rows = list(a)
        except TypeError:
            raise ValueError(f"ButcherTableau a must be a sequence of rows, got {a!r}") from None
        a = tuple(_as_floats(f"a[{i}]", row) for i, row in enumerate(rows))
        s = len(c)
        if s == 0:
            raise ValueError("ButcherTableau c must have at least one stage, got ()")
        if len(b) != s:
            raise ValueError(
                f"ButcherTableau b must have {s} entries (one per stage of c), got {len(b)}"
            )
        if len(a) != s:
            raise ValueError(
                f"ButcherTableau a must have {s} rows (one per stage of c), got {len(a)}"
            )
        for i, row in enumerate(a):
            if len(row) != i:
                raise ValueError(
                    f"ButcherTableau a[{i}] must have exactly {i} entries (an explicit scheme: "
                    f"strictly lower triangular), got {len(row)}"
                )
        if c[0] != 0.0:
            raise ValueError(f"ButcherTableau c[0] must be 0 (explicit first stage), got {c[0]}")
        for i, row in enumerate(a):
            if not _close(sum(row), c[i], row):
                raise ValueError(
                    f"ButcherTableau c[{i}] = {c[i]!r} must equal the row sum of a[{i}], "
                    f"{sum(row)!r}"
                )
        if not _close(sum(b), 1.0, b):
            raise ValueError(f"ButcherTableau b (weights) must sum to 1, got sum {sum(b)!r}")
        return super().__new__(cls, name, int(order), c, a, b)

    @classmethod
    def _make(cls, iterable):
        # `_replace` builds through `_make`: the checks apply there too
        return cls(*iterable)

    @property
    def fsal(self) -> bool:
        """Whether the last stage is the solution (first same as last): its derivative is
        reused as the first stage of the next step."""
        return self.c[-1] == 1.0 and tuple(self.a[-1]) == tuple(self.b[:-1]) and self.b[-1] == 0.0


# A tableau is static structure, a pytree without leaves: tree operations (equinox's
# partition/combine under `filter_jit`) pass it through whole instead of rebuilding it from
# placeholder leaves, which the construction checks would reject.
jax.tree_util.register_pytree_node(ButcherTableau, lambda tab: ((), tab), lambda tab, _: tab)


RK4 = ButcherTableau(
    name="rk4",
    order=4,
    c=(0.0, 0.5, 0.5, 1.0),
    a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
)

DP5 = ButcherTableau(
    name="dopri5",
    order=5,
    c=(0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0),
    a=(
        (),
        (1 / 5,),
        (3 / 40, 9 / 40),
        (44 / 45, -56 / 15, 32 / 9),
        (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
        (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
        (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
    ),
    b=(35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0),
)


# the order-8 Dormand-Prince (DOP853) and the Tsitouras 5 tableaus: diffrax's `Dopri8` and
# `Tsit5` tableaus (`c`, `a_lower`, `b_sol`) as float literals, which the tests check against
# diffrax (kept literal so that `import jaxfric` does not import diffrax); used with a fixed
# step, without the embedded error estimates
_DOP853_B = (
    0.041747491141530244,
    0.0,
    0.0,
    0.0,
    0.0,
    -0.05545232861123931,
    0.2393128072011801,
    0.703510669403443,
    -0.7597596138144609,
    0.6605630309222863,
    0.15818748251012332,
    -0.2381095387528628,
    0.25,
    0.0,
)
DOP853 = ButcherTableau(
    name="dopri8",
    order=8,
    c=(
        0.0,
        0.05555555555555555,
        0.08333333333333333,
        0.125,
        0.3125,
        0.375,
        0.1475,
        0.465,
        0.5648654513822595,
        0.65,
        0.9246562776405044,
        1.0,
        1.0,
        1.0,
    ),
    a=(
        (),
        (0.05555555555555555,),
        (0.020833333333333332, 0.0625),
        (0.03125, 0.0, 0.09375),
        (0.3125, 0.0, -1.171875, 1.171875),
        (0.0375, 0.0, 0.0, 0.1875, 0.15),
        (
            0.04791013711111111,
            0.0,
            0.0,
            0.11224871277777777,
            -0.02550567377777778,
            0.012846823888888888,
        ),
        (
            0.01691798978729228,
            0.0,
            0.0,
            0.3878482784860432,
            0.03597736985150033,
            0.19697021421566607,
            -0.17271385234050185,
        ),
        (
            0.0690957533591923,
            0.0,
            0.0,
            -0.6342479767288541,
            -0.16119757522460407,
            0.13865030945882525,
            0.9409286140357562,
            0.21163632648194397,
        ),
        (
            0.1835569968390454,
            0.0,
            0.0,
            -2.4687680843155926,
            -0.29128688781630047,
            -0.026473020233117376,
            2.8478387641928005,
            0.2813873314698498,
            0.12374489986331466,
        ),
        (
            -1.2154248173958881,
            0.0,
            0.0,
            16.672608665945774,
            0.915741828416818,
            -6.056605804357471,
            -16.00357359415618,
            14.849303086297663,
            -13.371575735289849,
            5.134182648179638,
        ),
        (
            0.25886091643826425,
            0.0,
            0.0,
            -4.774485785489205,
            -0.4350930137770325,
            -3.0494833320722416,
            5.5779200399360995,
            6.15583158986104,
            -5.062104586736939,
            2.193926173180679,
            0.13462799865933495,
        ),
        (
            0.8224275996265075,
            0.0,
            0.0,
            -11.658673257277664,
            -0.7576221166909362,
            0.7139735881595816,
            12.075774986890057,
            -2.127659113920403,
            1.9901662070489554,
            -0.23428647154404028,
            0.17589857770794226,
            0.0,
        ),
        _DOP853_B[:-1],  # first same as last: the last stage is the solution
    ),
    b=_DOP853_B,
)

_TSIT5_B = (
    0.09646076681806523,
    0.01,
    0.4798896504144996,
    1.379008574103742,
    -3.290069515436081,
    2.324710524099774,
    0.0,
)
TSIT5 = ButcherTableau(
    name="tsit5",
    order=5,
    c=(0.0, 0.161, 0.327, 0.9, 0.9800255409045097, 1.0, 1.0),
    a=(
        (),
        (0.161,),
        (-0.008480655492356989, 0.335480655492357),
        (2.8971530571054935, -6.359448489975075, 4.3622954328695815),
        (5.325864828439257, -11.748883564062828, 7.4955393428898365, -0.09249506636175525),
        (
            5.86145544294642,
            -12.92096931784711,
            8.159367898576159,
            -0.071584973281401,
            -0.028269050394068383,
        ),
        _TSIT5_B[:-1],  # first same as last: the last stage is the solution
    ),
    b=_TSIT5_B,
)

# the solver names of the whole library: diffrax's
SOLVERS = {"rk4": RK4, "dopri5": DP5, "dopri8": DOP853, "tsit5": TSIT5}
# older names, accepted with a DeprecationWarning for one release
_OLD_SOLVER_NAMES = {"dp5": "dopri5", "dop853": "dopri8"}


def get_solver(solver) -> ButcherTableau:
    """The tableau for a name in `SOLVERS` (case-insensitive) or a ButcherTableau itself."""
    if isinstance(solver, ButcherTableau):
        return solver
    name = solver.lower() if isinstance(solver, str) else None
    if name in _OLD_SOLVER_NAMES:
        new = _OLD_SOLVER_NAMES[name]
        warn_deprecated(f'solver="{name}" is deprecated; use solver="{new}"', stacklevel=4)
        name = new
    if name in SOLVERS:
        return SOLVERS[name]
    raise ValueError(
        f"solver must be one of {', '.join(map(repr, SOLVERS))} or a jaxfric.ButcherTableau, "
        f"got {solver!r}"
    )


def _lincomb(coeffs, ks):
    out = None
    for c, k in zip(coeffs, ks):
        if c == 0.0:
            continue
        term = c * k
        out = term if out is None else out + term
    return out


def _rk(accel, xi, v, a0, h, tab: ButcherTableau):
    """One RK step for (xi' = v, v' = accel(xi, v)); returns xi1, v1, a1 = accel at the end."""
    kx = [v]
    kv = [a0]
    for i in range(1, len(tab.c)):
        dx = _lincomb(tab.a[i], kx)
        dv = _lincomb(tab.a[i], kv)
        xs = xi if dx is None else xi + h * dx
        vs = v if dv is None else v + h * dv
        kx.append(vs)
        kv.append(accel(xs, vs))
    xi1 = xi + h * _lincomb(tab.b, kx)
    v1 = v + h * _lincomb(tab.b, kv)
    a1 = kv[-1] if tab.fsal else accel(xi1, v1)
    return xi1, v1, a1
