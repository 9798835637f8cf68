r"""Parameter maps of the averaging results as data: the averaged bifurcation diagram
(Figs. 10, 14), the two-parameter stability map (Fig. 9), the $K_1$-$K_3$ quadrant map
(Figs. 12, 15) and the section of friction-parameter space (Figs. 16-17). The figures are in
`jaxfric.plot`.

The maps of an oscillator evaluate every grid point with the same per-point function, in
chunks of bounded size (see `_common.map_points`); the quadrant and friction-plane maps are
closed forms.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._checks import check_positive, is_concrete
from .._deprecated import warn_deprecated
from .._enum import PORTRAIT, QUADRANT
from .._friction import _float_array
from .._oscillator import BeltOscillator
from .._report import ResultModule
from ._amplitude import has_fast_signs
from ._common import (
    _is_curve,
    batch_shape,
    check_method,
    check_name,
    check_nodes,
    check_osc,
    check_scalar,
    check_values,
    chunk_size,
    dtype_of,
    flatten,
    map_points,
    replace,
    unflatten,
)
from ._cubic import friction_planes, FrictionPlanes, K_from_k
from ._cycles import (
    _bisect,
    _brackets,
    _polish,
    _solve_amplitudes,
    _stick_slip_radius,
    _validity_code,
)
from ._hopf import extended_damping as _K1


# the PORTRAIT codes of the steady state's linearisation
UNSTABLE_NODE = PORTRAIT.code(PORTRAIT.unstable_node)
r"""Portrait code -2 ([`jaxfric.PORTRAIT`][] `unstable_node`): an unstable node, $K_1 \le -2$."""
UNSTABLE_FOCUS = PORTRAIT.code(PORTRAIT.unstable_focus)
"""Portrait code -1 ([`jaxfric.PORTRAIT`][] `unstable_focus`): an unstable focus, $-2 < K_1 < 0$."""
CENTER = PORTRAIT.code(PORTRAIT.center)
"""Portrait code 0 ([`jaxfric.PORTRAIT`][] `center`): a center, $K_1 = 0$ (not hyperbolic)."""
STABLE_FOCUS = PORTRAIT.code(PORTRAIT.stable_focus)
"""Portrait code 1 ([`jaxfric.PORTRAIT`][] `stable_focus`): a stable focus, $0 < K_1 < 2$."""
STABLE_NODE = PORTRAIT.code(PORTRAIT.stable_node)
r"""Portrait code 2 ([`jaxfric.PORTRAIT`][] `stable_node`): a stable node, $K_1 \ge 2$."""
_KIND_NAMES = {
    UNSTABLE_NODE: "unstable node",
    UNSTABLE_FOCUS: "unstable focus",
    CENTER: "center",
    STABLE_FOCUS: "stable focus",
    STABLE_NODE: "stable node",
}


def _kind_code(K1):
    return jnp.where(
        K1 > 0,
        jnp.where(K1 >= 2, STABLE_NODE, STABLE_FOCUS),
        jnp.where(K1 < 0, jnp.where(K1 <= -2, UNSTABLE_NODE, UNSTABLE_FOCUS), CENTER),
    )


def _map_point(osc, bounds, method, n_nodes, n_terms, n_scan, n_max, relative):
    """The cycles and the steady-state type of one oscillator (traceable); `relative` are the
    static values of `bounds`."""
    lo_rel, hi_rel = bounds
    roots, slopes, found, _ = _solve_amplitudes(
        osc, lo_rel * osc.V0, hi_rel * osc.V0, method, n_nodes, n_terms, n_scan, n_max, relative
    )
    return roots, slopes, found, _K1(osc), osc.V0, _stick_slip_radius(osc)


def _scan_point(osc, bounds, method, n_nodes, n_terms, n_scan, n_max, relative, n_part, exact):
    """The first part of `_map_point`: the brackets of the scan (before the bisection), the
    number of sign changes of its first `n_part` points, and whether a sign was uncertain
    (traceable)."""
    lo_rel, hi_rel = bounds
    a0, b0, fa, found, count, unsure = _brackets(
        osc,
        lo_rel * osc.V0,
        hi_rel * osc.V0,
        method,
        n_nodes,
        n_terms,
        n_scan,
        n_max,
        relative,
        n_part,
        bisect=False,
        exact=exact,
    )
    return a0, b0, fa, found, count, unsure, _K1(osc), osc.V0, _stick_slip_radius(osc)


def _bisect_lane(batch, _, method, n_nodes, n_terms, side):
    """The bisection of one bracket, and whether a sign was uncertain (traceable; `side=None`
    bisects with the quadrature's own values, never uncertain)."""
    osc, a0, b0, fa = batch
    a, b, unsure = _bisect(
        osc, a0[None], b0[None], fa[None], method, n_nodes, n_terms, side, certain=False
    )
    return a[0], b[0], unsure


def _polish_point(batch, bounds, method, n_nodes, n_terms, max_steps):
    """The second part of `_map_point`: roots and slopes in the brackets (traceable)."""
    osc, a, b, found = batch
    return _polish(osc, a, b, found, bounds[1] * osc.V0, method, n_nodes, n_terms, max_steps)


def _on_grid(osc, updates, grid_shape, lo_rel, hi_rel, method, n_nodes, n_terms, n_scan, n_max):
    """`_map_point` at every point of `grid_shape` (after the batch shape of `osc`), with the
    parameters of `updates` (name -> array of `grid_shape`) set per point; in chunks."""
    batch = batch_shape(osc)
    k = len(grid_shape)
    # every parameter gets the grid axes after its batch axes, then one flat axis of points
    expanded = jax.tree.map(
        lambda x: x if _is_curve(x) else jnp.broadcast_to(x, batch).reshape(batch + (1,) * k),
        osc,
        is_leaf=_is_curve,
    )
    shape = batch + tuple(grid_shape)
    flat = flatten(expanded, shape)
    for name, values in updates.items():
        flat = replace(flat, name, jnp.broadcast_to(values, shape).reshape(-1))
    dtype = dtype_of(osc)
    bounds = (jnp.asarray(lo_rel, dtype), jnp.asarray(hi_rel, dtype))
    # (the chunk size changes results: the order of sums in the last bit, and through it the
    # few roots Newton barely resolves, at the quadrature's steep drop above V0)
    cost = int(n_scan) * (3 * int(n_nodes) if method in ("quadrature", "sliding") else 1)
    statics = (method, int(n_nodes), n_terms, int(n_scan), int(n_max), (lo_rel, hi_rel))
    concrete = all(is_concrete(x) for x in jax.tree.leaves((flat, bounds)))
    if not (method == "quadrature" and has_fast_signs(osc.law) and concrete):
        out = map_points(_map_point, flat, bounds, statics, cost=cost)
        return unflatten(out, shape)
    out = _on_points_split(flat, bounds, statics, cost)
    return unflatten(out, shape)


_ONE_PASS_POINTS = 1024  # up to this many points, Newton runs in one pass


def _on_points_split(flat, bounds, statics, cost):
    """`map_points(_map_point, ...)` in passes with the same results. The brackets depend
    only on signs of g (see `_brackets`), so their chunks can be large; they come from the
    scan up to a few points past V0 first, and from the whole scan only at the points where
    that part has fewer than `n_max` sign changes. Newton and the slopes then run only at the
    points with a root, in chunks of the size `_map_point` gets (Newton's values depend on it
    in the last bit), a few steps first and again with the full step budget where a bracket
    needs more (rarely; the slowest bracket of a chunk sets how long the chunk iterates)."""
    method, n_nodes, n_terms, n_scan, n_max, (lo_rel, hi_rel) = statics
    n = int(jax.tree.leaves(flat)[0].shape[0])
    size = chunk_size(n, cost)
    rel = lo_rel + (hi_rel - lo_rel) * np.linspace(0.0, 1.0, n_scan)
    # (one cycle, as in stability_map, is mostly found just past V0 if at all; more cycles
    # rarely are, so a diagram scans the whole range at once: one kernel less to compile)
    n_part = min(int(np.searchsorted(rel, 1.0 + 1e-6)) + 8, n_scan) if n_max == 1 else n_scan
    scan_cost = int(n_scan) * int(n_nodes)

    def scan(points, n_part, exact):
        sub = jax.tree.map(lambda x: np.asarray(x)[points], flat)
        out = map_points(_scan_point, sub, bounds, (*statics, n_part, exact), cost=scan_cost)
        return [np.array(x) for x in out]

    a, b, fa, found, count, unsure, K1, V0, R = scan(slice(None), n_part, False)
    # the whole scan where the first part has too few sign changes, and then the scan with
    # the quadrature's own values where a sign was uncertain
    for exact in (False, True):
        pick = unsure if exact else (count < n_max) & (n_part < n_scan)
        points = np.nonzero(pick)[0]
        if points.size:
            out = scan(points, n_scan, exact)
            for full, part in zip((a, b, fa, found, count, unsure), out):
                full[points] = part
    # the bisections of the brackets with a root; again with the quadrature's own values
    # where a sign was uncertain
    point, root = np.nonzero(found)
    for side in ("both", None):
        if point.size == 0:
            break
        sub = jax.tree.map(lambda x: np.asarray(x)[point], flat)
        lanes = (sub, a[point, root], b[point, root], fa[point, root])
        ab, bb, unsure = (
            np.asarray(x)
            for x in map_points(
                _bisect_lane, lanes, None, (method, n_nodes, n_terms, side), cost=1024
            )
        )
        a[point[~unsure], root[~unsure]] = ab[~unsure]
        b[point[~unsure], root[~unsure]] = bb[~unsure]
        point, root = point[unsure], root[unsure]
    roots = np.full(a.shape, np.nan, a.dtype)
    slopes = np.full(a.shape, np.nan, a.dtype)
    todo = np.nonzero(found.any(axis=1))[0]
    # a few chunks, or a diagram's few hundred points, go at once with the full budget (one
    # kernel less to compile; the lanes' values do not depend on the pass they are solved in)
    for max_steps in (4, 64) if todo.size > max(8 * size, _ONE_PASS_POINTS) else (64,):
        if todo.size == 0:
            break
        sub = jax.tree.map(lambda x: np.asarray(x)[todo], flat)
        r, s, stopped = map_points(
            _polish_point,
            (sub, a[todo], b[todo], found[todo]),
            bounds,
            (method, n_nodes, n_terms, max_steps),
            size=size,
        )
        stopped = np.asarray(stopped) | (max_steps == 64)
        roots[todo[stopped]] = np.asarray(r)[stopped]
        slopes[todo[stopped]] = np.asarray(s)[stopped]
        todo = todo[~stopped]
    return tuple(jax.device_put(x) for x in (roots, slopes, found, K1, V0, R))


def _relative_range(caller, relative_amplitude_range, amplitude_range) -> tuple[float, float]:
    """The relative search range `(lo, hi)` of a map over `V0`. `amplitude_range=` keeps its
    old relative meaning for one release, with a warning."""
    if amplitude_range is not None:
        if relative_amplitude_range is not None:
            raise TypeError(
                f"{caller}() got both amplitude_range= (deprecated) and "
                "relative_amplitude_range=; pass only relative_amplitude_range="
            )
        warn_deprecated(
            f"{caller}(amplitude_range=) is relative to V0 here; pass relative_amplitude_range= "
            "(same meaning): amplitude_range= becomes absolute, as in averaging, and its "
            "relative meaning is",
            stacklevel=4,
        )
        relative_amplitude_range = amplitude_range
    if relative_amplitude_range is None:
        relative_amplitude_range = (1e-6, 2.0)
    lo, hi = (float(x) for x in relative_amplitude_range)
    if not 0 < lo < hi:
        raise ValueError(
            "relative_amplitude_range must satisfy 0 < lo < hi, got "
            f"{tuple(relative_amplitude_range)}"
        )
    return lo, hi


class AveragedBifurcationDiagram(ResultModule):
    r"""Averaged bifurcation diagram: stationary amplitudes against one parameter (Fig. 14),
    with the phase-portrait types along the way (Fig. 10).

    **Fields:**

    - `parameter`: the parameter's name; `values`: its values, shape `(n,)`.
    - `amplitudes`: cycle amplitudes, shape `(n, max_cycles)`, NaN-padded, increasing per row.
    - `stable`, `valid`, `validity_code`: per cycle, same shape (see [`jaxfric.AveragedCycle`][]).
    - `extended_damping`: $K_1 = 2D + \mu'(V_0) = -2 g'(0)$, shape `(n,)`; the steady state
      ($A = 0$) is stable where it is positive.
    - `portrait_code`: linearisation type, a [`jaxfric.PORTRAIT`][] code, shape `(n,)`: [`jaxfric.STABLE_NODE`][] (2,
      $K_1 \ge 2$, cond. 1), `STABLE_FOCUS` (1), `CENTER` (0), `UNSTABLE_FOCUS` (-1),
      `UNSTABLE_NODE` (-2, $K_1 \le -2$, cond. 4).
    - `V0`, `stick_slip_radius`: per value, shape `(n,)` (the validity limits B1, B2).
    """

    parameter: str = eqx.field(static=True)
    values: Array
    amplitudes: Array
    stable: Array
    valid: Array
    validity_code: Array
    extended_damping: Array
    portrait_code: Array
    V0: Array
    stick_slip_radius: Array

    @property
    def steady_state_stable(self) -> Array:
        """`K1 > 0` per value."""
        return self.extended_damping > 0

    def portrait_labels(self) -> list[str]:
        """A phase-portrait description per value (Fig. 10), e.g.
        `"stable focus + unstable cycle"`; invalid cycles (A >= V0) are marked `(invalid)`."""
        out = []
        codes = np.asarray(self.portrait_code)
        amps, st, va = (np.asarray(x) for x in (self.amplitudes, self.stable, self.valid))
        for i in range(codes.shape[0]):
            s = _KIND_NAMES[int(codes[i])]
            for j in range(amps.shape[1]):
                if np.isfinite(amps[i, j]):
                    s += f" + {'stable' if st[i, j] else 'unstable'} cycle"
                    if not va[i, j]:
                        s += " (invalid)"
            out.append(s)
        return out


def averaged_bifurcation_diagram(
    osc: BeltOscillator,
    name: str,
    values: ArrayLike,
    *,
    relative_amplitude_range: tuple[float, float] | None = None,
    amplitude_range: tuple[float, float] | None = None,
    method: str = "quadrature",
    n_nodes: int = 64,
    n_terms: int | None = None,
    n_scan: int = 400,
    max_cycles: int = 4,
) -> AveragedBifurcationDiagram:
    r"""Averaged bifurcation diagram (Fig. 14) and phase-portrait section (Fig. 10): for each
    value of parameter `name`, the cycles of the amplitude equation with stability and
    validity, and the type of the steady state.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][] (all other parameters stay fixed); batched fields
      give one diagram per oscillator of the batch (the batch shape in front of every array).
    - `name`: `"D"`, `"V0"` or a scalar law field; `values`: 1-D array.
    - `relative_amplitude_range`: the cycle search range `(lo, hi)` **relative to V0** (default
      `(1e-6, 2)`), so that one range serves every value of `V0`. `amplitude_range=` is the
      deprecated name of this relative range (it becomes absolute, as in
      [`jaxfric.averaging`][], in 0.3).
    - `method`, `n_nodes`, `n_terms`, `n_scan`, `max_cycles`: see [`jaxfric.averaging`][].

    **Returns:** a [`jaxfric.AveragedBifurcationDiagram`][].
    """
    check_osc(osc)
    check_name(osc, name)
    check_method(method, osc, n_terms)
    check_nodes(n_nodes)
    values = check_values(values, "values")
    lo, hi = _relative_range(
        "averaged_bifurcation_diagram", relative_amplitude_range, amplitude_range
    )
    roots, slopes, found, K1, V0, R = _on_grid(
        osc, {name: values}, values.shape, lo, hi, method, n_nodes, n_terms, n_scan, max_cycles
    )
    return AveragedBifurcationDiagram(
        parameter=name, values=values, **_diagram_fields(roots, slopes, found, K1, V0, R)
    )


@jax.jit
def _diagram_fields(roots, slopes, found, K1, V0, R):
    """The fields of an `AveragedBifurcationDiagram` (one compiled kernel, not one per op)."""
    return dict(
        amplitudes=roots,
        stable=found & (slopes < 0),
        valid=found & (roots < V0[..., None]),
        validity_code=jnp.where(found, _validity_code(roots, V0[..., None], R[..., None]), -1),
        extended_damping=K1,
        portrait_code=_kind_code(K1),
        V0=V0,
        stick_slip_radius=R,
    )


class StabilityMap(ResultModule):
    r"""A two-parameter map of the averaging results (Fig. 9 for `("D", "alpha")`).

    Arrays have shape `(len(y), len(x))` (rows: `y`, as for `matplotlib.contour(x, y, Z)`),
    after the batch shape of a batched oscillator.

    **Fields:**

    - `x_name`, `y_name`, `x`, `y`: the parameters and their values.
    - `extended_damping`: $f = K_1 = 2D + \mu'(V_0)$; for the exponential law
      $f(D, \alpha) = 2D - \gamma\alpha$ (Fig. 9). Cond. 2 is $f = 0$ (Hopf border), cond. 1 and
      cond. 4 are $f = 2$ and $f = -2$ (node/focus changes).
    - `cycle_amplitude`: smallest cycle amplitude $A_2$ (NaN where there is none).
    - `cycle_stable`: its stability.
    - `V0`: the belt speed per point; cond. 3 is $A_2 = V_0$ (`cycle_margin = 0`).
    - `cycle_margin`: $V_0 - A_2$ (positive: the cycle is valid; NaN where there is none).
    """

    x_name: str = eqx.field(static=True)
    y_name: str = eqx.field(static=True)
    x: Array
    y: Array
    extended_damping: Array
    cycle_amplitude: Array
    cycle_stable: Array
    V0: Array

    @property
    def cycle_margin(self) -> Array:
        """$V_0 - A_2$ (cond. 3 where it vanishes)."""
        return self.V0 - self.cycle_amplitude


def stability_map(
    osc: BeltOscillator,
    x: tuple[str, ArrayLike],
    y: tuple[str, ArrayLike],
    *,
    relative_amplitude_range: tuple[float, float] | None = None,
    amplitude_range: tuple[float, float] | None = None,
    method: str = "quadrature",
    n_nodes: int = 64,
    n_scan: int = 200,
) -> StabilityMap:
    r"""Two-parameter map of $f = K_1$ and the cycle amplitude (Fig. 9), on the grid `x` by `y`.

    **Arguments:**

    - `osc`: the [`jaxfric.BeltOscillator`][] (other parameters fixed); batched fields give one
      map per oscillator of the batch (the batch shape in front of every array).
    - `x`, `y`: `(name, values)` pairs, e.g. `("D", jnp.linspace(0, 0.1, 101))` and
      `("alpha", jnp.linspace(0.5, 8, 101))`.
    - `relative_amplitude_range`: cycle search range relative to `V0` (default `(1e-6, 2)`;
      `amplitude_range=` is its deprecated name, absolute from 0.3); `method`, `n_nodes`,
      `n_scan` as in [`jaxfric.averaging`][] (`method="closed"` is much faster for the
      exponential law).

    **Returns:** a [`jaxfric.StabilityMap`][].
    """
    check_osc(osc)
    (xn, xv), (yn, yv) = x, y
    check_name(osc, xn)
    check_name(osc, yn)
    if xn == yn:
        raise ValueError(f"x and y must be different parameters, got {xn!r} twice")
    check_method(method, osc, None)
    check_nodes(n_nodes)
    xv = check_values(xv, "x values")
    yv = check_values(yv, "y values")
    lo, hi = _relative_range("stability_map", relative_amplitude_range, amplitude_range)
    X, Y = jnp.meshgrid(xv, yv)
    roots, slopes, found, K1, V0, _ = _on_grid(
        osc, {xn: X, yn: Y}, X.shape, lo, hi, method, n_nodes, None, n_scan, 1
    )
    return StabilityMap(
        x_name=xn, y_name=yn, x=xv, y=yv, **_map_fields(roots, slopes, found, K1, V0)
    )


@jax.jit
def _map_fields(roots, slopes, found, K1, V0):
    """The fields of a `StabilityMap` (one compiled kernel, not one per op)."""
    return dict(
        extended_damping=K1,
        cycle_amplitude=roots[..., 0],
        cycle_stable=found[..., 0] & (slopes[..., 0] < 0),
        V0=V0,
    )


# quadrant codes (steady-state stability / cycle), Fig. 12: the QUADRANT codes
S_X = QUADRANT.code(QUADRANT.S_X)
r"""Quadrant code 0 ([`jaxfric.QUADRANT`][] `S_X`, "S/x" of Fig. 12): stable steady state, no cycle ($K_1 > 0$, $K_3 \ge 0$)."""
S_U = QUADRANT.code(QUADRANT.S_U)
r"""Quadrant code 1 ([`jaxfric.QUADRANT`][] `S_U`, "S/U"): stable steady state inside an unstable cycle ($K_1 > 0 > K_3$)."""
U_S = QUADRANT.code(QUADRANT.U_S)
r"""Quadrant code 2 ([`jaxfric.QUADRANT`][] `U_S`, "U/S"): unstable steady state inside a stable cycle ($K_1 < 0 < K_3$)."""
U_X = QUADRANT.code(QUADRANT.U_X)
r"""Quadrant code 3 ([`jaxfric.QUADRANT`][] `U_X`, "U/x"): unstable steady state, no cycle ($K_1 < 0$, $K_3 \le 0$)."""
QUADRANT_LABELS = {
    QUADRANT.code(getattr(QUADRANT, n)): m.split(":")[0] for n, m in QUADRANT.messages().items()
}
"""Labels of the quadrant codes of Fig. 12: steady state (S stable, U unstable) / cycle
(U unstable, S stable, x none). The public name `QUADRANT_LABELS` is deprecated: the label is the
start of the [`jaxfric.QUADRANT`][] item's message."""


class QuadrantMap(ResultModule):
    r"""The $K_1$-$K_3$ plane of the cubic analysis (Figs. 12, 15).

    Arrays have shape `(len(K3), len(K1))`.

    **Fields:**

    - `K1`, `K3`: the axes.
    - `code`: a [`jaxfric.QUADRANT`][] code: [`jaxfric.S_X`][] (0, "S/x": $K_1 > 0, K_3 \ge 0$), `S_U` (1, "S/U": stable steady
      state inside an unstable cycle, $K_1 > 0 > K_3$), `U_S` (2, "U/S": unstable steady state
      inside a stable cycle, $K_1 < 0 < K_3$), `U_X` (3, "U/x"); `jf.QUADRANT.name_of(code)` and
      `jf.QUADRANT.message_of(code)` name them.
    - `amplitude`: $A_2 = \sqrt{-4K_1/(3K_3)}$ (eq. 36), NaN where $K_1K_3 \ge 0$.
    - `validity_code`: per point, [`jaxfric.VALID`][] ($A_2 < V_0$, inside B1, eqs. 44-46),
      `TOUCHES_STICK` (between B1 and B2), `OUTSIDE_STICK_SLIP` (beyond B2), -1 (no cycle).
    - `V0`, `stick_slip_radius`: the limits used: B1 is $K_3 = -4K_1/(3V_0^2)$, B2 is
      $K_3 = -4K_1/(3R^2)$.
    """

    K1: Array
    K3: Array
    code: Array
    amplitude: Array
    validity_code: Array
    V0: Array
    stick_slip_radius: Array

    def border_B1(self, K1: ArrayLike) -> Array:
        """$K_3$ on the border B1 (eqs. 45-46): $-4K_1/(3V_0^2)$."""
        return -4 * jnp.asarray(K1) / (3 * self.V0**2)

    def border_B2(self, K1: ArrayLike) -> Array:
        """$K_3$ on the border B2: $-4K_1/(3R^2)$ (see [`jaxfric.stick_slip_radius`][])."""
        return -4 * jnp.asarray(K1) / (3 * self.stick_slip_radius**2)


def quadrant_map(
    K1: ArrayLike,
    K3: ArrayLike,
    *,
    V0: ArrayLike,
    stick_slip_radius: ArrayLike | None = None,
) -> QuadrantMap:
    r"""Classify the $(K_1, K_3)$ plane (Figs. 12, 15) by eqs. (36)-(46).

    **Arguments:**

    - `K1`, `K3`: 1-D axes.
    - `V0`: belt speed (border B1, $A_2 = V_0$).
    - `stick_slip_radius`: border B2 radius $R$ (default: $R = \infty$, i.e. no B2); use
      [`jaxfric.stick_slip_radius`][] of an oscillator.

    **Returns:** a [`jaxfric.QuadrantMap`][].
    """
    K1 = check_values(K1, "K1")
    K3 = check_values(K3, "K3")
    check_scalar(V0, "V0", "quadrant_map")
    if stick_slip_radius is not None:
        check_scalar(stick_slip_radius, "stick_slip_radius", "quadrant_map")
    check_positive(V0, "V0")
    V0 = _float_array(V0)
    R = jnp.asarray(jnp.inf if stick_slip_radius is None else stick_slip_radius, V0.dtype)
    k1, k3 = jnp.meshgrid(K1, K3)
    stable = k1 > 0
    cycle = k1 * k3 < 0
    code = jnp.where(stable, jnp.where(cycle, S_U, S_X), jnp.where(cycle, U_S, U_X))
    ratio = jnp.where(cycle, -4 * k1 / (3 * jnp.where(cycle, k3, 1.0)), 1.0)
    A2 = jnp.where(cycle, jnp.sqrt(ratio), jnp.nan)
    vcode = jnp.where(cycle, _validity_code(A2, V0, R), -1)
    return QuadrantMap(
        K1=K1, K3=K3, code=code, amplitude=A2, validity_code=vcode, V0=V0, stick_slip_radius=R
    )


class FrictionPlaneMap(ResultModule):
    r"""A section of friction-parameter space at fixed $k_2$ (Fig. 17): signed distances from the
    planes $S_1$ and $S_2$ (eqs. 48-49) and the quadrant codes.

    Arrays have shape `(len(k3), len(k1))`.

    **Fields:** `k1`, `k3` (axes), `k2` (fixed value), `D`, `V0`, `planes`
    ([`jaxfric.FrictionPlanes`][]), `S1`, `S2` (signed distances), `code` (as
    [`jaxfric.QuadrantMap`][]), `amplitude` ($A_2$ of eq. 36 or NaN), `validity_code`.
    """

    k1: Array
    k3: Array
    k2: Array
    D: Array
    V0: Array
    planes: FrictionPlanes
    S1: Array
    S2: Array
    code: Array
    amplitude: Array
    validity_code: Array


def friction_plane_map(
    k1: ArrayLike,
    k3: ArrayLike,
    *,
    D: ArrayLike,
    V0: ArrayLike,
    k2: ArrayLike = 0.0,
    stick_slip_radius: ArrayLike | None = None,
) -> FrictionPlaneMap:
    r"""The section $k_2 = $ const of the friction-parameter space (Fig. 17; the paper uses
    $k_2 = 0$): signed distances $S_1(k)$, $S_2(k)$ and the behaviour codes.

    **Arguments:** 1-D axes `k1`, `k3` (dimensionless), `D`, `V0`, the fixed `k2`, and an
    optional B2 radius (see [`jaxfric.quadrant_map`][]).

    **Returns:** a [`jaxfric.FrictionPlaneMap`][].
    """
    k1 = check_values(k1, "k1")
    k3 = check_values(k3, "k3")
    for value, label in ((D, "D"), (V0, "V0"), (k2, "k2")):
        check_scalar(value, label, "friction_plane_map")
    if stick_slip_radius is not None:
        check_scalar(stick_slip_radius, "stick_slip_radius", "friction_plane_map")
    check_positive(V0, "V0")
    check_positive(D, "D", allow_zero=True)
    D, V0, k2 = _float_array(D), _float_array(V0), _float_array(k2)
    a, c = jnp.meshgrid(k1, k3)
    k = jnp.stack([a, jnp.broadcast_to(k2, a.shape), c], -1)
    K = K_from_k(k, D=D, V0=V0)
    planes = friction_planes(D=D, V0=V0)
    R = jnp.asarray(jnp.inf if stick_slip_radius is None else stick_slip_radius, V0.dtype)
    K1, K3 = K[..., 0], K[..., 2]
    stable = K1 > 0
    cycle = K1 * K3 < 0
    code = jnp.where(stable, jnp.where(cycle, S_U, S_X), jnp.where(cycle, U_S, U_X))
    ratio = jnp.where(cycle, -4 * K1 / (3 * jnp.where(cycle, K3, 1.0)), 1.0)
    A2 = jnp.where(cycle, jnp.sqrt(ratio), jnp.nan)
    return FrictionPlaneMap(
        k1=k1,
        k3=k3,
        k2=k2,
        D=D,
        V0=V0,
        planes=planes,
        S1=planes.S1(k),
        S2=planes.S2(k),
        code=code,
        amplitude=A2,
        validity_code=jnp.where(cycle, _validity_code(A2, V0, R), -1),
    )
