r"""Attractors of the exact system, found once per oscillator: the return map on the section
$\xi' = 0,\ \xi > \xi_S$ (amplitude $A = \xi - \xi_S$), its fixed points (sliding cycles), the
largest amplitude whose orbit stays in forward slip for a whole revolution ($A_\text{stick}$;
its orbit touches the stick line tangentially at the stick-exit state), the fate of the
stick-exit orbit, and the interval table of the fast path.

Why the interval table is exact (THEORY.md section 7): the flow below the stick line is planar
and smooth, so the return map $P$ is monotone on $(0, A_\text{stick})$; between two
consecutive fixed points $c_k < c_{k+1}$ the sign of $P(A) - A$ is constant, so every section
point of that interval goes to the same end (the lower end if $P(A) < A$, the upper end
otherwise), decided by one representative. The interval above the last cycle, when it grows,
passes through $[A_\text{stick}, P(A_\text{stick}))$, whose orbits lie between the tangent
orbit and the stick-exit orbit; if the stick-exit orbit returns to stick, they all stick. In
every other case the fast path keeps integrating (no shortcut is taken where none is proven).

The return map is evaluated with the same lane kernel and step as the classifiers, so the
cycles are the fixed points of the *numerical* map the labels are computed with.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _kernel as K
from ._classify import label_states, MAX_CYCLES, Tables
from ._codes import _CONTINUE, SLIDING_CYCLE, STEADY_SLIDING, STICK_SLIP


# ----------------------------------------------------------------------------- return map
@functools.partial(eqx.filter_jit)
def _return_map_jit(osc, A, dt, t_cap):
    xs = osc.steady_state()
    xi = xs + A
    v = jnp.zeros_like(A)
    ln = K.make_lanes(osc, xi, v, dt, d=jnp.ones_like(A))
    n = A.shape[0]
    out_A = jnp.full((n,), jnp.nan, A.dtype)
    out_T = jnp.full((n,), jnp.nan, A.dtype)
    status = jnp.zeros((n,), jnp.int32)  # 0 running, 1 returned, 2 touched stick line, 3 timeout

    def cond(c):
        return jnp.any(c[3] == 0)

    def body(c):
        ln, out_A, out_T, status = c
        new, ev = K.step(osc, ln, dt)
        run = status == 0
        ret = run & ev.section
        tch = run & ev.touched
        tmo = run & ~ret & ~tch & ((new.t >= t_cap) | ~jnp.isfinite(new.xi))
        out_A = jnp.where(ret, ev.amplitude, out_A)
        out_T = jnp.where(ret, new.t, out_T)
        status = jnp.where(ret, 1, jnp.where(tch, 2, jnp.where(tmo, 3, status)))
        return new, out_A, out_T, status

    _, out_A, out_T, status = jax.lax.while_loop(cond, body, (ln, out_A, out_T, status))
    return out_A, out_T, status


def return_map_numeric(osc, amplitudes, *, dt=0.05, t_cap=200.0):
    """Numerical return map of the exact system on the section (lane kernel, step `dt`).

    **Returns:** `(A1, T, status)` numpy arrays: next section amplitude, return time, and a
    status (1 returned, 2 the orbit reaches the stick line first, 3 no return before `t_cap`).
    """
    A = np.atleast_1d(np.asarray(amplitudes, dtype=float))
    n = A.shape[0]
    size = _PAD * max(1, -(-n // _PAD))  # fixed shapes: no recompiles
    Ap = np.full(size, A[0] if n else 0.1)
    Ap[:n] = A
    dtype = jnp.result_type(osc.D)
    A1, T, st = _return_map_jit(
        osc, jnp.asarray(Ap, dtype), jnp.asarray(dt, dtype), jnp.asarray(t_cap, dtype)
    )
    return np.asarray(A1)[:n], np.asarray(T)[:n], np.asarray(st)[:n]


_PAD = 256


# ----------------------------------------------------------------------------- results
class SlidingCycle(eqx.Module):
    """A pure-sliding limit cycle found on the section.

    **Fields:** `section_amplitude` ($A = \\xi - \\xi_S$ at $\\xi' = 0$), `period`,
    `multiplier` (derivative of the return map), `stable`, `label` (the basin label of a stable
    cycle, `SLIDING_CYCLE + k`, or -2 for an unstable one), `orbit` ((n, 2) states over one
    period, for plots), `velocity_amplitude` (max $|\\xi'|$ on the orbit).
    """

    section_amplitude: float
    period: float
    multiplier: float
    stable: bool
    label: int
    orbit: np.ndarray
    velocity_amplitude: float


class StickSlipOrbit(eqx.Module):
    """The orbit leaving stick at $(\\mu(0) - 2 D V_0, V_0)$.

    **Fields:** `exists` (the orbit returns to stick: a stick-slip cycle), `period` (slip time +
    stick time), `stick_time`, `slip_time`, `return_xi` (where it sticks again), `fate` (the
    label of every trajectory that sticks), `orbit` ((n, 2) states for plots, including the
    stick segment), `section_amplitude` (its first return to the section, $P(A_\\text{stick})$).
    """

    exists: bool
    period: float
    stick_time: float
    slip_time: float
    return_xi: float
    fate: int
    orbit: np.ndarray
    section_amplitude: float


class Attractors(eqx.Module):
    """The attractors and the section structure used to label a basin map.

    **Fields:**

    - `steady_state`: $(\\xi_S, 0)$; `steady_stable`: linear stability of steady sliding.
    - `cycles`: tuple of [`jaxfric.SlidingCycle`][] (stable and unstable, ascending amplitude).
    - `stick_slip`: [`jaxfric.StickSlipOrbit`][].
    - `a_stick`: largest section amplitude whose orbit stays in forward slip for one revolution.
    - `interval_bounds`, `interval_labels`: the fast path's table (label -2 = keep integrating).
    - `fp_tol`, `cycle_tol`: convergence tolerances of the brute-force classifier.
    - `dt`, `t_max`: step and horizon of the lane kernel.
    """

    steady_state: np.ndarray
    steady_stable: bool
    cycles: tuple
    stick_slip: StickSlipOrbit
    a_stick: float
    interval_bounds: np.ndarray
    interval_labels: np.ndarray
    fp_tol: float
    cycle_tol: np.ndarray
    dt: float
    t_max: float
    method: str

    @property
    def stable_cycles(self) -> tuple:
        """The stable sliding cycles (the attractors among `cycles`)."""
        return tuple(c for c in self.cycles if c.stable)

    def labels_present(self) -> list[int]:
        """Every attractor label this oscillator can produce (plus DIVERGED/UNRESOLVED)."""
        labs = [STEADY_SLIDING, STICK_SLIP] + [c.label for c in self.stable_cycles]
        return labs

    def tables(self, osc) -> Tables:
        """The fixed-size lookup tables (section brackets and their labels) the compiled
        labelling kernel uses for `osc` (internal)."""
        dtype = jnp.result_type(osc.D)
        b = np.full(MAX_CYCLES, np.inf)
        cl = np.full(MAX_CYCLES, _CONTINUE, np.int32)
        ct = np.zeros(MAX_CYCLES)
        nb = len(self.interval_bounds)
        b[:nb] = self.interval_bounds
        cl[:nb] = [c.label for c in self.cycles]
        ct[:nb] = self.cycle_tol
        il = np.full(MAX_CYCLES + 1, _CONTINUE, np.int32)
        il[: nb + 1] = self.interval_labels
        return Tables(
            dt=jnp.asarray(self.dt, dtype),
            t_max=jnp.asarray(self.t_max, dtype),
            r_max=jnp.asarray(1e8, dtype),
            fp_stable=jnp.asarray(self.steady_stable),
            fp_tol=jnp.asarray(self.fp_tol, dtype),
            a_stick=jnp.asarray(self.a_stick, dtype),
            bounds=jnp.asarray(b, dtype),
            interval_labels=jnp.asarray(il),
            cycle_labels=jnp.asarray(cl),
            cycle_tol=jnp.asarray(ct, dtype),
            stick_label=jnp.asarray(self.stick_slip.fate, jnp.int32),
        )


# ----------------------------------------------------------------------------- tracing
@functools.partial(eqx.filter_jit)
def _trace_jit(osc, y0, d0, dt, n_steps):
    ln = K.make_lanes(osc, y0[:1], y0[1:], dt, d=d0[None])

    def body(ln, _):
        new, ev = K.step(osc, ln, dt, resolve_stick=True)
        rec = (new.t[0], new.xi[0], new.v[0], ev.section[0], ev.stuck[0], ev.stick_xi[0])
        return new, rec

    _, rec = jax.lax.scan(body, ln, None, length=n_steps)
    return rec


def _trace(osc, y0, d0, dt, n_steps):
    dtype = jnp.result_type(osc.D)
    rec = _trace_jit(
        osc,
        jnp.asarray(y0, dtype),
        jnp.asarray(d0, dtype),
        jnp.asarray(dt, dtype),
        int(n_steps),
    )
    return tuple(np.asarray(r) for r in rec)


# ----------------------------------------------------------------------------- search
def _find_a_stick(osc, dt, a_big):
    """Sup of the amplitudes whose orbit does not reach the stick line (multisection)."""
    lo, hi = 0.0, float(a_big)
    A1, _, st = return_map_numeric(osc, [hi], dt=dt)
    if st[0] != 2:
        return hi, False
    for _ in range(12):
        grid = np.linspace(lo, hi, 34)[1:-1]
        _, _, st = return_map_numeric(osc, grid, dt=dt)
        touched = st == 2
        if touched.any():
            j = int(np.argmax(touched))
            hi = grid[j]
            lo = grid[j - 1] if j > 0 else lo
        else:
            lo = grid[-1]
        if hi - lo < 1e-13 * max(1.0, hi):
            break
    return lo, True


def _bisect_cycles(osc, brackets, dt):
    lo = np.array([b[0] for b in brackets], float)
    hi = np.array([b[1] for b in brackets], float)
    g_lo = np.array([b[2] for b in brackets], float)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        A1, _, st = return_map_numeric(osc, mid, dt=dt)
        g = A1 - mid
        same = np.sign(g) == np.sign(g_lo)
        lo = np.where(same, mid, lo)
        g_lo = np.where(same, g, g_lo)
        hi = np.where(same, hi, mid)
        if np.all(hi - lo < 1e-14 * np.maximum(1.0, hi)):
            break
    return 0.5 * (lo + hi)


def find_attractors(
    osc,
    *,
    method: str = "fast",
    dt: float = 0.05,
    t_max: float = 20000.0,
    n_scan: int = 256,
    cycles=None,
    cycle_search: str = "orbits",
) -> Attractors:
    r"""Find the attractors and the section structure of `osc` (see the module docstring).

    **Arguments:**

    - `osc`: a [`jaxfric.BeltOscillator`][] (concrete scalar parameters).
    - `method`: `"fast"` or `"brute"`: the classifier used for the stick-exit orbit's fate.
    - `dt`: RK4 step of the lane kernel (dimensionless time).
    - `t_max`: time horizon of a trajectory (beyond it: `UNRESOLVED`).
    - `n_scan`: number of section amplitudes scanned for sign changes of $P(A) - A$.
    - `cycles`: optional known cycle section amplitudes; each is re-polished (bisection in a
      narrow bracket) as a fixed point of the numerical return map used for the labels.
    - `cycle_search`: how cycles are found when `cycles` is None: `"orbits"` (default:
      [`jaxfric.find_limit_cycles`][], shooting with an order-8 RK method, on
      $(10^{-3} A_\text{stick}, A_\text{stick})$, then polished as above) or `"scan"` (a scan of
      `n_scan` amplitudes of this module's own return map for sign changes of $P(A) - A$).

    **Returns:** an [`jaxfric.Attractors`][].
    """
    dtype = jnp.result_type(osc.D)
    xs = float(osc.steady_state())
    V0 = float(osc.V0)
    mu0 = float(osc.mu_static)
    D = float(osc.D)
    x_exit = mu0 - 2 * D * V0
    st = osc.linear_stability()
    k1 = float(st.extended_damping)
    fp_stable = bool(k1 > 0)
    a_big = 2.0 * (V0 + abs(x_exit - xs)) + 1.0
    a_stick, touches = _find_a_stick(osc, dt, a_big)

    if cycle_search not in ("orbits", "scan"):
        raise ValueError(f"cycle_search must be 'orbits' or 'scan', got {cycle_search!r}")
    if cycles is None and cycle_search == "orbits":
        from .._orbits import find_limit_cycles

        found = find_limit_cycles(
            osc, amplitudes=(1e-3 * a_stick, a_stick * (1 - 1e-6)), n=128, include_touching=False
        )
        cycles = [float(c.section_amplitude) for c in found]
    # scan of g(A) = P(A) - A on (0, a_stick)
    grid = a_stick * (np.arange(1, n_scan) / n_scan)
    if cycles is None:
        A1, _, stt = return_map_numeric(osc, grid, dt=dt)
        ok = stt == 1
        g = np.where(ok, A1 - grid, np.nan)
    brackets = []
    if cycles is not None:
        for c in np.atleast_1d(np.asarray(cycles, float)):
            if not (0 < c < a_stick):
                continue
            w = max(1e-6, 1e-3 * c)
            lo_, hi_ = max(c - w, 1e-12), min(c + w, a_stick * (1 - 1e-12))
            gl = return_map_numeric(osc, [lo_, hi_], dt=dt)
            gl = gl[0] - np.array([lo_, hi_])
            if np.sign(gl[0]) != np.sign(gl[1]):
                brackets.append((lo_, hi_, gl[0]))
    else:
        for j in range(len(grid) - 1):
            if ok[j] and ok[j + 1] and np.sign(g[j]) != np.sign(g[j + 1]) and g[j] != 0:
                brackets.append((grid[j], grid[j + 1], g[j]))
    if len(brackets) > MAX_CYCLES:
        raise ValueError(
            f"found {len(brackets)} sliding cycles; at most {MAX_CYCLES} are supported"
        )
    roots = _bisect_cycles(osc, brackets, dt) if brackets else np.zeros(0)
    roots = np.sort(roots)
    # stability from the sign of g just below/above (robust), multiplier by central difference
    cyc_info = []
    for c in roots:
        dA = max(1e-7, 1e-5 * c)
        Ab, _, _ = return_map_numeric(osc, [c - dA, c + dA, c], dt=dt)
        mult = (Ab[1] - Ab[0]) / (2 * dA)
        cyc_info.append((c, mult))
    # interval signs: representative at the midpoint of each interval
    edges = np.concatenate([[0.0], roots, [a_stick]])
    mids = 0.5 * (edges[:-1] + edges[1:])
    Am, _, stm = return_map_numeric(osc, mids, dt=dt)
    grow = Am > mids
    # stability: stable iff the interval below grows and the one above decays
    stable = [bool(grow[k] and not grow[k + 1]) for k in range(len(roots))]
    labels = []
    kk = 0
    for s in stable:
        labels.append(SLIDING_CYCLE + kk if s else _CONTINUE)
        kk += int(s)

    # stick-exit orbit (needs the interval table with the top interval = CONTINUE)
    n_int = len(roots) + 1
    il = np.full(n_int, _CONTINUE, np.int32)
    for k in range(n_int):
        if not grow[k]:
            if k == 0:
                il[k] = STEADY_SLIDING if fp_stable else _CONTINUE
            else:
                il[k] = labels[k - 1]
        elif k < n_int - 1:
            il[k] = labels[k]
    # tolerances of the brute-force classifier
    c_min = roots[0] if len(roots) else a_stick
    fp_tol = 0.25 * min(c_min, a_stick, 0.2)
    ctol = []
    for k, c in enumerate(roots):
        below = edges[k]
        above = edges[k + 2]
        ctol.append(min(1e-3 * max(c, 1e-3), 0.1 * (c - below), 0.1 * (above - c)))
    ctol = np.asarray(ctol, float)

    pre = Attractors(
        steady_state=np.array([xs, 0.0]),
        steady_stable=fp_stable,
        cycles=tuple(
            SlidingCycle(
                section_amplitude=float(c),
                period=np.nan,
                multiplier=float(m),
                stable=s,
                label=int(lab),
                orbit=np.zeros((0, 2)),
                velocity_amplitude=np.nan,
            )
            for (c, m), s, lab in zip(cyc_info, stable, labels)
        ),
        stick_slip=StickSlipOrbit(
            exists=False,
            period=np.nan,
            stick_time=np.nan,
            slip_time=np.nan,
            return_xi=np.nan,
            fate=STICK_SLIP,
            orbit=np.zeros((0, 2)),
            section_amplitude=np.nan,
        ),
        a_stick=float(a_stick),
        interval_bounds=roots,
        interval_labels=il,
        fp_tol=float(fp_tol),
        cycle_tol=ctol,
        dt=float(dt),
        t_max=float(t_max),
        method=method,
    )
    tb = pre.tables(osc)
    # fate of the stick-exit orbit: STICK_SLIP (returns to stick) or its other attractor
    fate = int(_label_exit(osc, tb, jnp.asarray([x_exit], dtype), jnp.asarray([V0], dtype), method))
    exists = fate == STICK_SLIP
    if exists and grow[-1]:
        il[-1] = STICK_SLIP
    elif grow[-1]:
        il[-1] = _CONTINUE
    # stick-slip orbit trace (for period and plots)
    ss = _stick_slip_trace(osc, dt, x_exit, V0, exists, fate)
    # cycle traces
    cyc = []
    for (c, m), s, lab in zip(cyc_info, stable, labels):
        orbit, T, vamp = _cycle_trace(osc, dt, xs, c)
        cyc.append(
            SlidingCycle(
                section_amplitude=float(c),
                period=T,
                multiplier=float(m),
                stable=s,
                label=int(lab),
                orbit=orbit,
                velocity_amplitude=vamp,
            )
        )
    return Attractors(
        steady_state=np.array([xs, 0.0]),
        steady_stable=fp_stable,
        cycles=tuple(cyc),
        stick_slip=ss,
        a_stick=float(a_stick),
        interval_bounds=roots,
        interval_labels=il,
        fp_tol=float(fp_tol),
        cycle_tol=ctol,
        dt=float(dt),
        t_max=float(t_max),
        method=method,
    )


@functools.partial(eqx.filter_jit)
def _label_exit_jit(osc, tb, xi, v, method):
    lab, _ = label_states(osc, tb, xi, v, method=method, lanes=1, use_pre=False)
    return lab


def _label_exit(osc, tb, xi, v, method):
    # every stick means "returns to stick" here
    tb = eqx.tree_at(lambda t: t.stick_label, tb, jnp.asarray(STICK_SLIP, jnp.int32))
    return np.asarray(_label_exit_jit(osc, tb, xi, v, method))[0]


_TRACE_STEPS = 6000


def _cycle_trace(osc, dt, xs, c):
    dt = min(dt, 0.01)
    t, xi, v, sec, stuck, _ = _trace(osc, [xs + c, 0.0], 1.0, dt, _TRACE_STEPS)
    if not sec.any():
        return np.stack([xi, v], -1), np.nan, float(np.max(np.abs(v)))
    j = int(np.argmax(sec))
    orbit = np.concatenate([[[xs + c, 0.0]], np.stack([xi[: j + 1], v[: j + 1]], -1)])
    return orbit, float(t[j]), float(np.max(np.abs(orbit[:, 1])))


def _stick_slip_trace(osc, dt, x_exit, V0, exists, fate):
    dt = min(dt, 0.01)
    t, xi, v, sec, stuck, sxi = _trace(osc, [x_exit, V0], 1.0, dt, _TRACE_STEPS)
    A_e = float(xi[np.argmax(sec)] - float(osc.steady_state())) if sec.any() else np.nan
    if not (exists and stuck.any()):
        orbit = np.stack([xi, v], -1)
        return StickSlipOrbit(
            exists=False,
            period=np.nan,
            stick_time=np.nan,
            slip_time=np.nan,
            return_xi=np.nan,
            fate=int(fate),
            orbit=np.concatenate([[[x_exit, V0]], orbit]),
            section_amplitude=A_e,
        )
    j = int(np.argmax(stuck))
    x_hit = float(sxi[j])
    stick_time = (x_exit - x_hit) / V0
    slip_time = float(t[j]) - stick_time  # t[j] includes the analytic stick phase
    orbit = np.concatenate(
        [[[x_exit, V0]], np.stack([xi[:j], v[:j]], -1), [[x_hit, V0], [x_exit, V0]]]
    )
    return StickSlipOrbit(
        exists=True,
        period=slip_time + stick_time,
        stick_time=stick_time,
        slip_time=slip_time,
        return_xi=x_hit,
        fate=STICK_SLIP,
        orbit=orbit,
        section_amplitude=A_e,
    )
