r"""Structure-of-arrays lane kernel for the basin classifiers (exact Filippov switch).

Each lane carries `(t, xi, v, a, d, h, pend)`: time, position, velocity, the acceleration at
the current state in the current mode (the first RK4 stage, carried so that every step costs
four evaluations of the friction law), the friction direction `d = sign(w) = +-1`, the next
step length and a pending-event flag.

One call of `step` advances every lane by one classical RK4 step of the slip vector field in
its mode. Events are located per lane, never batch-wide:

- *stick line* `w = V0 - xi' = 0` crossed inside the step, and
- *section* `xi' = 0` crossed downwards in forward slip (this happens only at `xi > xi_S`, the
  Poincaré section of THEORY.md section 7).

A step that crosses one of them is rejected; the crossing is located on the cubic Hermite
interpolant of the step (Newton on its root), and the next step of that lane has exactly the
length to the crossing (an O(h^5) landing). At the landing the velocity is snapped onto the
line/section, and the switch rule decides: stick if $|\xi + 2 D V_0| \le \mu(0)$, otherwise
the friction direction reverses (acceleration $-2 D V_0 - \xi + d\,\mu(0)$ at $w = 0$). Lanes
have their own time grids; nothing is saved at fixed times.

The stick phase itself is analytic ($\xi' = V_0$ until $\xi = \mu(0) - 2 D V_0$); the
classifiers stop at the first stick (every stick ends at the same exit state), and
`step(..., resolve_stick=True)` jumps over it for orbit traces.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


PEND_NONE = 0
PEND_LINE = 1
PEND_SECTION = 2


class Lanes(NamedTuple):
    t: jnp.ndarray
    xi: jnp.ndarray
    v: jnp.ndarray
    a: jnp.ndarray
    d: jnp.ndarray
    h: jnp.ndarray
    pend: jnp.ndarray


class StepEvents(NamedTuple):
    stuck: jnp.ndarray  # landed on the stick line inside the stick range
    section: jnp.ndarray  # landed on the section xi' = 0 (forward slip, xi > xi_S)
    touched: jnp.ndarray  # a stick-line crossing was detected in this step (step rejected)
    reversed: jnp.ndarray  # landed on the stick line outside the stick range (direction flips)
    amplitude: jnp.ndarray  # xi - xi_S at the landing (meaningful where section)
    stick_xi: jnp.ndarray  # xi at the landing on the stick line (meaningful where stuck)


def initial_direction(osc, xi, v):
    """Friction direction of a fresh state: sign(w); on the line w = 0 (outside stick) the
    direction the slip vector field leaves it (forward iff xi >= mu(0) - 2 D V0)."""
    V0 = osc.V0
    x_exit = osc.mu_static - 2.0 * osc.D * V0
    on_line_dir = jnp.where(xi >= x_exit, 1.0, -1.0)
    return jnp.where(v < V0, 1.0, jnp.where(v > V0, -1.0, on_line_dir)).astype(xi.dtype)


def make_lanes(osc, xi, v, dt, d=None):
    """Fresh lanes at `(xi, v)` (arrays of one shape), time 0."""
    xi = jnp.asarray(xi)
    v = jnp.asarray(v, dtype=xi.dtype)
    if d is None:
        d = initial_direction(osc, xi, v)
    d = jnp.broadcast_to(jnp.asarray(d, xi.dtype), xi.shape)
    a = osc.acceleration(xi, v, d)
    h = jnp.broadcast_to(jnp.asarray(dt, xi.dtype), xi.shape)
    return Lanes(
        t=jnp.zeros_like(xi),
        xi=xi,
        v=v,
        a=a,
        d=d,
        h=h,
        pend=jnp.zeros(xi.shape, jnp.int32),
    )


def where_lanes(mask, x: Lanes, y: Lanes) -> Lanes:
    return Lanes(*(jnp.where(mask, a, b) for a, b in zip(x, y)))


def rk4(osc, xi, v, a, d, h):
    """One classical RK4 step of the slip field in direction `d`; `a` is the first stage."""
    x2 = xi + 0.5 * h * v
    v2 = v + 0.5 * h * a
    a2 = osc.acceleration(x2, v2, d)
    x3 = xi + 0.5 * h * v2
    v3 = v + 0.5 * h * a2
    a3 = osc.acceleration(x3, v3, d)
    x4 = xi + h * v3
    v4 = v + h * a3
    a4 = osc.acceleration(x4, v4, d)
    xi1 = xi + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
    v1 = v + (h / 6.0) * (a + 2.0 * a2 + 2.0 * a3 + a4)
    return xi1, v1


def hermite_root(q0, q1, dq0, dq1, iters: int = 4):
    """Root in [0, 1] of the cubic Hermite interpolant with values q0, q1 and scaled
    derivatives dq0 = h q'(0), dq1 = h q'(1), given a sign change q0 > 0 >= q1 (or reverse)."""
    den = q0 - q1
    s = jnp.where(den != 0, q0 / jnp.where(den != 0, den, 1.0), 0.5)
    # a step that starts on the zero (just after a landing) looks for the *return* root: Newton
    # from the end of the step
    s = jnp.where(q0 == 0, 1.0, jnp.clip(s, 0.0, 1.0))
    for _ in range(iters):
        s2 = s * s
        s3 = s2 * s
        H = (2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * dq0 + (-2 * s3 + 3 * s2) * q1
        H = H + (s3 - s2) * dq1
        dH = (6 * s2 - 6 * s) * q0 + (3 * s2 - 4 * s + 1) * dq0 + (-6 * s2 + 6 * s) * q1
        dH = dH + (3 * s2 - 2 * s) * dq1
        ok = jnp.isfinite(dH) & (dH != 0)
        s_new = s - H / jnp.where(ok, dH, 1.0)
        s = jnp.where(ok & jnp.isfinite(s_new), jnp.clip(s_new, 0.0, 1.0), s)
    return s


class Proposal(NamedTuple):
    """The RK4 end point of the current step of every lane (before events are checked):
    position, velocity and the acceleration there (in the lane's current mode)."""

    xi: jnp.ndarray
    v: jnp.ndarray
    a: jnp.ndarray


def propose(osc, ln: Lanes) -> Proposal:
    """The RK4 step of every lane from its state with its step length `ln.h`."""
    xi1, v1 = rk4(osc, ln.xi, ln.v, ln.a, ln.d, ln.h)
    return Proposal(xi1, v1, osc.acceleration(xi1, v1, ln.d))


def step(osc, ln: Lanes, dt, *, detect_section: bool = True, resolve_stick: bool = False):
    """Advance every lane by one (possibly rejected) step; see the module docstring.

    `step(osc, ln, dt) == accept(osc, ln, propose(osc, ln), dt)`.

    **Returns:** `(new_lanes, StepEvents)`.
    """
    return accept(
        osc, ln, propose(osc, ln), dt, detect_section=detect_section, resolve_stick=resolve_stick
    )


def accept(
    osc,
    ln: Lanes,
    pr: Proposal,
    dt,
    *,
    detect_section: bool = True,
    resolve_stick: bool = False,
):
    """Check the proposed step `pr = propose(osc, ln)` for events and land or accept it.

    Split from [`propose`][] for speed: XLA:CPU recomputes cheap elementwise producers inside
    every consumer fusion, so a work queue that carries the proposal through its loop
    (computed once at the end of the previous step) keeps the RK4 combination out of the
    dozen fusions of the event logic. The results are the same bit for bit.

    **Returns:** `(new_lanes, StepEvents)`.
    """
    V0 = osc.V0
    D = osc.D
    mu0 = osc.mu_static
    xs = osc.steady_state()
    h = ln.h
    xi1, v1, a1 = pr

    retry = ln.pend != PEND_NONE
    w0 = ln.d * (V0 - ln.v)
    w1 = ln.d * (V0 - v1)
    # crossing of w = 0 into the other slip direction; a step that starts on the line (after a
    # reversal) and comes back across it within the step counts too
    line = (~retry) & (((w0 > 0) & (w1 <= 0)) | ((w0 == 0) & (w1 < 0)))
    if detect_section:
        sec = (~retry) & (ln.d > 0) & (ln.v > 0) & (v1 <= 0)
    else:
        sec = jnp.zeros_like(line)
    # the two crossings exclude each other (a line crossing ends at xi' = V0 > 0 in forward slip
    # or starts from it in backward slip; the section needs forward slip and ends at xi' <= 0), so
    # one root find serves both: of xi' - V0 on a line crossing, of xi' on a section crossing
    event = line | sec
    off = jnp.where(line, V0, jnp.zeros_like(v1))
    s = jnp.clip(hermite_root(ln.v - off, v1 - off, h * ln.a, h * a1), 1e-6, 1.0)
    typ = jnp.where(line, PEND_LINE, PEND_SECTION).astype(jnp.int32)

    land_line = retry & (ln.pend == PEND_LINE)
    land_sec = retry & (ln.pend == PEND_SECTION)
    x_exit = mu0 - 2.0 * D * V0
    stick_ok = jnp.abs(xi1 + 2.0 * D * V0) <= mu0
    stuck = land_line & stick_ok
    rev = land_line & ~stick_ok
    d1 = jnp.where(rev, -ln.d, ln.d)
    v1 = jnp.where(land_line, V0, jnp.where(land_sec, jnp.zeros_like(v1), v1))
    # accelerations at the landing need no friction evaluation: mu(0) on the line, mu(V0) = xi_S
    a_line = -2.0 * D * V0 - xi1 + d1 * mu0
    a1 = jnp.where(land_line, a_line, jnp.where(land_sec, xs - xi1, a1))
    t1 = ln.t + h
    stick_xi = xi1
    amp = xi1 - xs
    if resolve_stick:
        # analytic stick phase: xi' = V0 until xi = mu(0) - 2 D V0, then forward slip
        t1 = jnp.where(stuck, t1 + (x_exit - xi1) / V0, t1)
        xi1 = jnp.where(stuck, x_exit, xi1)
        d1 = jnp.where(stuck, jnp.ones_like(d1), d1)
        a1 = jnp.where(stuck, -2.0 * D * V0 - x_exit + mu0, a1)

    dt_arr = jnp.asarray(dt, xi1.dtype)
    new = Lanes(
        t=jnp.where(event, ln.t, t1),
        xi=jnp.where(event, ln.xi, xi1),
        v=jnp.where(event, ln.v, v1),
        a=jnp.where(event, ln.a, a1),
        d=jnp.where(event, ln.d, d1),
        h=jnp.where(event, s * h, jnp.broadcast_to(dt_arr, h.shape)),
        pend=jnp.where(event, typ, PEND_NONE).astype(jnp.int32),
    )
    ev = StepEvents(
        stuck=stuck,
        section=land_sec,
        touched=line,
        reversed=rev,
        amplitude=amp,
        stick_xi=stick_xi,
    )
    return new, ev
