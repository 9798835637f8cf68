"""Strict checks of `jf.simulate` against an independent scipy event-driven reference:
convergence orders fitted over several steps (DP5 with several events inside one step, custom
Butcher tableaus of orders 2-4), a custom copy of RK4 equal to the built-in one, and the
consistency checks of `ButcherTableau` (bad tableaus rejected naming the field)."""

import math
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxfric as jf
from jaxfric._integrate._tableau import SOLVERS


def reference(osc, y0, t1, rtol=1e-13, atol=1e-15):
    """scipy DOP853 on each slip phase, terminal event on w = 0, stick test
    |xi + 2 D V0| <= mu(0), analytic stick phase (xi' = V0 until xi + 2 D V0 = mu(0)).
    Exponential law only (written out here). Returns (final state, stick count)."""
    D, V0 = float(osc.D), float(osc.V0)
    mu_inf, dmu, alpha = (float(getattr(osc.law, k)) for k in ("mu_inf", "dmu", "alpha"))
    mu0 = mu_inf + dmu
    xi, v, t, n_sticks = float(y0[0]), float(y0[1]), 0.0, 0

    def sticks(xi):
        return abs(xi + 2 * D * V0) <= mu0

    w = V0 - v
    mode = 1 if w > 0 else (-1 if w < 0 else (0 if sticks(xi) else 1))
    n_sticks += mode == 0
    while t < t1:
        if mode == 0:
            t_exit = t + (mu0 - 2 * D * V0 - xi) / V0
            if t_exit >= t1:
                return np.array([xi + V0 * (t1 - t), V0]), n_sticks
            xi, v, t, mode = mu0 - 2 * D * V0, V0, t_exit, 1
            continue
        s = float(mode)

        def f(tt, y, s=s):
            z = min(-alpha * s * (V0 - y[1]), 700.0)
            return [y[1], -2 * D * y[1] - y[0] + s * (mu_inf + dmu * math.exp(z))]

        def ev(tt, y, s=s, t_start=t):
            # a phase starting on w = 0 (after a reversal) must not end at its own start
            return s * (V0 - y[1]) if tt > t_start + 1e-12 else 1.0

        ev.terminal, ev.direction = True, -1
        sol = solve_ivp(f, (t, t1), [xi, v], method="DOP853", rtol=rtol, atol=atol, events=ev)
        assert sol.status >= 0
        if sol.status == 0:
            return sol.y[:, -1], n_sticks
        t, xi, v = float(sol.t_events[0][0]), float(sol.y_events[0][0][0]), V0
        if sticks(xi):
            mode, n_sticks = 0, n_sticks + 1
        else:
            mode = -mode
    return np.array([xi, v]), n_sticks


OSC = jf.BeltOscillator.paper_example(D=0.03)
_D, _V0 = float(OSC.D), float(OSC.V0)
# a stick exit inside the first step, short stick phases, reversals through w = 0
Y0 = np.array([[0.4 - 2 * _D * _V0 - 0.2 * _V0, _V0], [-0.5, 1.5], [1.5, 1.0]])
T1 = 20.0
_REF = {}


def refs():
    if not _REF:
        _REF["y"] = [reference(OSC, y, T1) for y in Y0]
    return _REF["y"]


def errors(solver, dts):
    r = refs()
    out = []
    for dt in dts:
        sol = jf.simulate(OSC, jnp.asarray(Y0), T1, dt=dt, solver=solver)
        assert bool(np.all(np.asarray(sol.success)))
        for i in range(len(Y0)):
            assert int(sol.n_sticks[i]) == r[i][1], (dt, i)
        out.append(max(np.abs(np.asarray(sol.y1[i]) - r[i][0]).max() for i in range(len(Y0))))
    return np.array(out)


def fitted_order(dts, errs):
    return float(np.polyfit(np.log(dts), np.log(errs), 1)[0])


def test_reference_has_stick_phases():
    assert all(n >= 3 for _, n in refs())


def test_dp5_convergence_order_with_events_inside_steps():
    # replaces "8x smaller error for 4x smaller dt": the fitted order and every local one
    dts = np.array([0.4, 0.2, 0.1, 0.05, 0.025])
    e = errors("dopri5", dts)
    assert abs(fitted_order(dts, e) - 5) < 0.3, e
    local = np.diff(np.log(e)) / np.diff(np.log(dts))
    assert np.all((local > 4.6) & (local < 5.6)), local


KUTTA3 = jf.ButcherTableau(
    name="kutta3", order=3, c=(0.0, 0.5, 1.0), a=((), (0.5,), (-1.0, 2.0)), b=(1 / 6, 2 / 3, 1 / 6)
)
RULE38 = jf.ButcherTableau(
    name="rk4-3/8",
    order=4,
    c=(0.0, 1 / 3, 2 / 3, 1.0),
    a=((), (1 / 3,), (-1 / 3, 1.0), (1.0, -1.0, 1.0)),
    b=(1 / 8, 3 / 8, 3 / 8, 1 / 8),
)
HEUN2 = jf.ButcherTableau(name="heun2", order=2, c=(0.0, 1.0), a=((), (1.0,)), b=(0.5, 0.5))


@pytest.mark.parametrize(
    "tab,dts",
    [
        pytest.param(HEUN2, [0.02, 0.01, 0.005, 0.0025], marks=pytest.mark.slow),
        pytest.param(KUTTA3, [0.1, 0.05, 0.025, 0.0125], marks=pytest.mark.slow),
        (RULE38, [0.2, 0.1, 0.05, 0.025]),
    ],
    ids=lambda x: getattr(x, "name", None),
)
def test_custom_tableau_convergence_order_across_switches(tab, dts):
    dts = np.array(dts)
    e = errors(tab, dts)
    assert abs(fitted_order(dts, e) - tab.order) < 0.3, (tab.name, e)


def test_custom_copy_of_rk4_equals_builtin():
    copy = jf.ButcherTableau(
        name="my-rk4",
        order=4,
        c=(0.0, 0.5, 0.5, 1.0),
        a=((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
        b=(1 / 6, 1 / 3, 1 / 3, 1 / 6),
    )
    a = jf.simulate(OSC, jnp.asarray(Y0), T1, dt=0.05, solver=copy)
    b = jf.simulate(OSC, jnp.asarray(Y0), T1, dt=0.05, solver="rk4")
    np.testing.assert_allclose(np.asarray(a.y1), np.asarray(b.y1), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(a.n_sticks), np.asarray(b.n_sticks))


_BAD_TABLEAUS = [
    # (field named in the error, keyword arguments)
    ("b", dict(c=(0.0, 1.0), a=((), (1.0,)), b=(0.5, 0.4))),  # weights sum to 0.9
    ("b", dict(c=(0.0, 0.5), a=((), (0.5,)), b=(0.0, 1.0 + 1e-9))),  # off by 1e-9
    ("c[1]", dict(c=(0.0, 0.5), a=((), (1.0,)), b=(0.5, 0.5))),  # node is not the row sum
    ("c[2]", dict(c=(0.0, 0.5, 1.0), a=((), (0.5,), (-1.0, 2.5)), b=(1 / 6, 2 / 3, 1 / 6))),
    ("c[0]", dict(c=(0.5, 0.5), a=((), (0.5,)), b=(0.5, 0.5))),
    ("a[1]", dict(c=(0.0, 1.0), a=((), (0.5, 0.5)), b=(0.5, 0.5))),  # implicit (diagonal)
    ("a[0]", dict(c=(0.0, 1.0), a=((0.0,), (1.0,)), b=(0.5, 0.5))),
    ("b", dict(c=(0.0, 1.0), a=((), (1.0,)), b=(1.0,))),  # too few weights
    ("a", dict(c=(0.0, 1.0), a=((),), b=(0.5, 0.5))),  # too few rows
    ("c", dict(c=(), a=(), b=())),
    ("b", dict(c=(0.0, 1.0), a=((), (1.0,)), b=(0.5, float("nan")))),
    ("a[1]", dict(c=(0.0, 1.0), a=((), ("x",)), b=(0.5, 0.5))),
]


@pytest.mark.parametrize("field,kwargs", _BAD_TABLEAUS)
def test_inconsistent_tableau_rejected_naming_the_field(field, kwargs):
    with pytest.raises(ValueError, match=rf"ButcherTableau {re.escape(field)} "):
        jf.ButcherTableau(name="bad", order=2, **kwargs)


def test_tableau_order_and_name_checked():
    ok = dict(c=(0.0, 1.0), a=((), (1.0,)), b=(0.5, 0.5))
    for order in (0, 2.5, "2", True):
        with pytest.raises(ValueError, match="ButcherTableau order"):
            jf.ButcherTableau(name="bad", order=order, **ok)
    assert jf.ButcherTableau(name="heun2", order=2.0, **ok) == HEUN2  # an integral float
    with pytest.raises(ValueError, match="ButcherTableau name"):
        jf.ButcherTableau(name=2, order=2, **ok)
    # _replace goes through the same checks
    with pytest.raises(ValueError, match="ButcherTableau b "):
        HEUN2._replace(b=(0.5, 0.6))


@pytest.mark.parametrize("name", ["rk4", "dopri5", "dopri8", "tsit5"])
def test_builtin_tableaus_are_consistent(name):
    tab = jf.ButcherTableau(*SOLVERS[name])  # re-built through the checks
    assert tab == SOLVERS[name]
    # weights sum to 1 and nodes are the row sums, with compensated sums
    assert abs(math.fsum(tab.b) - 1.0) < 1e-14
    for ci, row in zip(tab.c, tab.a):
        assert abs(math.fsum(row) - ci) < 1e-14


@pytest.mark.parametrize("name, solver", [("dopri8", "Dopri8"), ("tsit5", "Tsit5")])
def test_literal_tableaus_equal_diffrax(name, solver):
    # jaxfric keeps these two tableaus as literals; they are diffrax's, float for float
    import diffrax

    ref = getattr(diffrax, solver).tableau
    tab = SOLVERS[name]
    assert tab.c == (0.0, *(float(x) for x in np.asarray(ref.c)))
    assert tab.a == ((), *(tuple(float(x) for x in np.asarray(row)) for row in ref.a_lower))
    assert tab.b == tuple(float(x) for x in np.asarray(ref.b_sol))


def test_importing_jaxfric_does_not_import_diffrax():
    import subprocess
    import sys

    code = "import sys, jaxfric; assert 'diffrax' not in sys.modules"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_consistent_custom_tableaus_accepted_as_lists():
    tab = jf.ButcherTableau(
        name="kutta3", order=3, c=[0, 0.5, 1], a=[[], [0.5], [-1, 2]], b=np.array([1, 4, 1]) / 6
    )
    assert tab == KUTTA3
    hash(tab)  # static: usable as a jit static argument
    # a pytree without leaves: tree operations (equinox's filter_jit) pass it through whole
    assert jax.tree.leaves(tab) == []
    dyn, static = eqx.partition((tab, jnp.ones(2)), eqx.is_array)
    assert eqx.combine(dyn, static)[0] == tab


def test_simulate_rejects_a_non_tableau_solver():
    with pytest.raises(ValueError, match="solver must be one of"):
        jf.simulate(OSC, jnp.asarray(Y0[0]), 1.0, solver=(0.5, 0.5))
