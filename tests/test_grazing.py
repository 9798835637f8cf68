"""Grazing: slip orbits that touch (or just miss) w = 0 near the stick-exit point inside one
step, against an independent scipy event-driven reference (float64).

The states are built from the tangency geometry: the forward-slip orbit through the point
where xi'' = 0 at xi' = V0 - delta has its velocity maximum there. For delta > 0 it misses the
stick line by delta; for delta < 0 (a "virtual" maximum above V0) the exact system reaches
w = 0 just before, where the stick test holds (near the exit point), and sticks. Integrating
that point backwards over T gives the initial state. Depths 1e-7 .. 1e-3 on both sides.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxfric as jf
from jaxfric import _integrate as core


# the paper example at D = 0.04 in closed form (independent of the library's constructors)
D = 0.04
OMEGA0, N, M, V0_PHYS = 5000.0, 9000.0, 1.0, 1.0
VSCALE = OMEGA0 * N / (M * OMEGA0**2)  # omega0 L
V0 = V0_PHYS / VSCALE
MU_INF, DMU, ALPHA = 0.25, 0.15, 2.0 * VSCALE
MU0 = MU_INF + DMU
X_EXIT = MU0 - 2 * D * V0
RTOL, ATOL = 1e-12, 1e-14
BAND = 3e-3  # within this distance of w = 0 the reference takes tiny steps
T1_AFTER = 1.0


def mu(w):
    return MU_INF + DMU * np.exp(-ALPHA * w)


def accel(xi, v, s):
    return -2 * D * v - xi + s * mu(s * (V0 - v))


def field(s):
    return lambda t, y: [y[1], accel(y[0], y[1], s)]


def _states():
    deltas = np.geomspace(1e-7, 1e-3, 14)
    out = []
    for T in (0.405, 1.1037):  # (the maximum falls inside a step of dt = 0.01)
        for sign in (+1, -1):  # +1: miss by delta, -1: touch (virtual maximum V0 + delta)
            for d in deltas:
                vm = V0 - sign * d
                xm = -2 * D * vm + mu(V0 - vm)  # xi'' = 0 there: the maximum of xi'
                back = solve_ivp(
                    field(1.0), [0.0, -T], [xm, vm], method="DOP853", rtol=RTOL, atol=ATOL
                )
                y0 = back.y[:, -1]
                # (the backward orbit is in forward slip, after the virtual maximum above V0)
                above = back.y[1] >= V0
                assert not above[-1] and np.all(np.diff(above.astype(int)) <= 0)
                out.append((y0, T, sign))
    return out


def _slip(y, t, t_end, s):
    """Slip with direction s from (t, y) until t_end or the first crossing of w = 0 (then
    returns the crossing). Far from w = 0 default steps; inside the band a max_step small
    enough to resolve a touch of depth 1e-7 (it lasts ~1e-3)."""

    def g(t, y):
        return s * (V0 - y[1])

    def near(t, y):
        return g(t, y) - BAND

    def far(t, y):  # (hysteresis: leave the band at twice its width)
        return g(t, y) - 2 * BAND

    far_mode = g(t, y) > 1.5 * BAND
    while t < t_end:
        if far_mode:
            near.terminal, near.direction = True, -1
            r = solve_ivp(
                field(s), [t, t_end], y, method="DOP853", rtol=RTOL, atol=ATOL, events=near
            )
            t, y, far_mode = r.t[-1], r.y[:, -1], False
            continue
        line = lambda t, y: g(t, y)  # noqa: E731
        line.terminal, line.direction = True, -1
        leave = lambda t, y: far(t, y)  # noqa: E731
        leave.terminal, leave.direction = True, +1
        r = solve_ivp(
            field(s),
            [t, t_end],
            y,
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            events=[line, leave],
            max_step=2e-4,
        )
        t, y, far_mode = r.t[-1], r.y[:, -1], True
        if r.status == 1 and r.t_events[0].size:
            return t, y, True
    return t, y, False


def reference(y0, t1):
    """Event-driven exact solution: slip, located crossings, stick test, analytic stick."""
    t, y, s = 0.0, np.asarray(y0, float), 1.0
    sticks, first = 0, np.inf
    while t < t1:
        t, y, hit = _slip(y, t, t1, s)
        if not hit:
            break
        assert abs(y[0] + 2 * D * V0) <= MU0  # (near the exit point: the stick test holds)
        sticks += 1
        first = min(first, t)
        t_exit = t + (X_EXIT - y[0]) / V0
        if t_exit >= t1:
            return np.array([y[0] + V0 * (t1 - t), V0]), sticks, first
        # leave stick at the exit state; the orbit moves away from w = 0 (xi''' = -V0 there),
        # so a short first stretch needs no event
        r = solve_ivp(field(1.0), [t_exit, t_exit + 1e-3], [X_EXIT, V0], rtol=RTOL, atol=ATOL)
        t, y = r.t[-1], r.y[:, -1]
    return y, sticks, first


@pytest.fixture(scope="module")
def cases():
    sts = _states()
    y0 = np.array([c[0] for c in sts])
    t1 = np.array([c[1] for c in sts]) + T1_AFTER
    side = np.array([c[2] for c in sts])
    refs = [reference(y, t) for y, t in zip(y0, t1)]
    return y0, t1, side, refs


def test_reference_sees_the_touches(cases):
    _, _, side, refs = cases
    n_st = np.array([r[1] for r in refs])
    # every touch sticks, no near miss does (the construction, confirmed by the reference)
    assert np.all(n_st[side == -1] == 1) and np.all(n_st[side == 1] == 0)
    assert side.size >= 50


@pytest.mark.parametrize("T", [0.405, 1.1037])
def test_grazing_sticks_found_none_invented_states_agree(cases, T):
    y0, t1, side, refs = cases
    osc = jf.BeltOscillator.paper_example(D=D)
    assert abs(float(osc.V0) - V0) < 1e-15 and abs(float(osc.mu_static) - MU0) < 1e-15
    sel = np.flatnonzero(np.isclose(t1, T + T1_AFTER))
    sol = jf.simulate(osc, jnp.asarray(y0[sel]), T + T1_AFTER, dt=0.01)
    for k, i in enumerate(sel):
        y_ref, n_ref, first_ref = refs[i]
        assert int(sol.n_sticks[k]) == n_ref, (i, side[i])
        if n_ref:
            assert abs(float(sol.first_stick_time[k]) - first_ref) < 1e-7
        np.testing.assert_allclose(np.asarray(sol.y1[k]), y_ref, rtol=0, atol=1e-7)


def test_without_grazing_detection_touches_are_missed(cases):
    """The states are a real test: the core with grazing detection off (crossings seen at step
    ends only) misses the touches shallower than about V0 dt^2 / 8 (~7e-6 at dt = 0.01)."""
    y0, t1, side, refs = cases
    osc = jf.BeltOscillator.paper_example(D=D)
    sel = np.flatnonzero(np.isclose(t1, 0.405 + T1_AFTER))
    st = core.init_lanes(osc, jnp.asarray(y0[sel, 0]), jnp.asarray(y0[sel, 1]))
    off = core.run_lanes(osc, st, 0.405 + T1_AFTER, dt=0.01, grazing=False)
    on = core.run_lanes(osc, st, 0.405 + T1_AFTER, dt=0.01)
    touch = side[sel] == -1
    assert np.all(np.asarray(on.n_sticks)[touch] == 1)
    assert np.sum(np.asarray(off.n_sticks)[touch] == 0) >= 5
