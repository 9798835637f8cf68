"""Basin labels of `jf.basins` against an independent scipy event-driven reference.

The reference is written here from the model equations only (no jaxfric numerics):
`xi'' + 2 D xi' + xi = s mu(s w)`, `w = V0 - xi'`, slip direction `s = sign(w)`, with
`mu(w) = mu_inf + dmu exp(-alpha w)`. `solve_ivp` (DOP853, rtol 1e-10) integrates each slip
phase with terminal events on `w = 0` (then the stick test `|xi + 2 D V0| <= mu(0)` decides
stick or reversal) and on entering a small disc around the steady state. Its classification,
by its own criteria:

- stick-slip: the trajectory sticks. All stick phases end at the same stick-exit state, whose
  fate is checked once: it sticks again (the stick-slip cycle), so every sticking trajectory
  ends on the stick-slip cycle.
- steady sliding: the trajectory enters the disc of radius A_u / 2 around the steady state.
  The disc lies inside the unstable sliding cycle (checked on the cycle's orbit), the steady
  state is a stable focus and no other sliding cycle lies inside (the return map, computed here,
  is below the diagonal on (0, A_u)), so by Poincare-Bendixson the trajectory converges to it.
- sliding cycle: successive section amplitudes agree to 1e-9 over five returns.
- unresolved: none of these within the time budget.

The unstable cycle amplitude A_u comes from this file's own scipy shooting on the return map
of the section `xi' = 0, xi > xi_S`, started from the first-order averaging closed form
`g(A) = -D A + gamma I1(alpha A) = 0`, `gamma = dmu exp(-alpha V0)`. Many test states lie
within 2 % of that cycle (radially scaled points of its orbit).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import i1

import jaxfric as jf


RTOL, ATOL = 1e-10, 1e-12
STEADY, STICK, CYCLE, UNRES = jf.STEADY_SLIDING, jf.STICK_SLIP, jf.SLIDING_CYCLE, jf.UNRESOLVED


class Reference:
    """The event-driven reference for one exponential-law oscillator."""

    def __init__(self, D, V0, mu_inf, dmu, alpha, t_max):
        self.D, self.V0, self.mu_inf, self.dmu, self.alpha = D, V0, mu_inf, dmu, alpha
        self.mu0 = mu_inf + dmu
        self.xs = mu_inf + dmu * math.exp(-alpha * V0)  # steady state xi_S = mu(V0)
        self.t_max = t_max
        self.A_u = self._cycle_amplitude()
        self.r_in = 0.5 * self.A_u

    # ---------------------------------------------------------------- model
    def field(self, s):
        D, V0, mu_inf, dmu, alpha = self.D, self.V0, self.mu_inf, self.dmu, self.alpha

        def f(t, y):
            z = min(-alpha * s * (V0 - y[1]), 700.0)  # trial points past w = 0: no overflow
            return [y[1], -2 * D * y[1] - y[0] + s * (mu_inf + dmu * math.exp(z))]

        return f

    def w_event(self, s, t_start=-math.inf):
        # a phase that starts on w = 0 (after a reversal) must not end at its own start: the
        # event is blind for the first 1e-12 time units
        def ev(t, y):
            return s * (self.V0 - y[1]) if t > t_start + 1e-12 else 1.0

        ev.terminal, ev.direction = True, -1
        return ev

    def sticks_at(self, xi):
        return abs(xi + 2 * self.D * self.V0) <= self.mu0

    # ---------------------------------------------------------------- cycle
    def return_map(self, a):
        """Next section amplitude from (xi_S + a, 0) in forward slip (no stick allowed)."""
        f = self.field(1.0)
        y = [self.xs + a, 0.0]
        # a first leg without the section event (xi' < 0 there), then up to the next maximum
        s1 = solve_ivp(
            f,
            (0, 1.0),
            y,
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            events=self.w_event(1.0),
            dense_output=True,
        )
        assert s1.status == 0, "the orbit touches w = 0"

        def sec(t, y):
            return y[1]

        sec.terminal, sec.direction = True, -1
        s2 = solve_ivp(
            f,
            (1.0, 30.0),
            s1.y[:, -1],
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            events=[sec, self.w_event(1.0)],
            dense_output=True,
        )
        assert s2.status == 1 and len(s2.t_events[0]) == 1, "no clean section return"
        return s2.y_events[0][0][0] - self.xs, s1, s2

    def _cycle_amplitude(self):
        gamma = self.dmu * math.exp(-self.alpha * self.V0)

        def g(A):
            return -self.D * A + gamma * i1(self.alpha * A)

        a0 = brentq(g, 1e-3 * self.V0, 0.999 * self.V0)  # averaging closed form
        h = lambda a: self.return_map(a)[0] - a
        lo, hi = 0.85 * a0, 1.15 * a0
        assert h(lo) < 0 < h(hi), "the averaging guess does not bracket the cycle"
        return brentq(h, lo, hi, xtol=1e-13, rtol=1e-13)

    def cycle_orbit(self, n):
        """n points of the unstable cycle's orbit at uniformly spaced times."""
        _, s1, s2 = self.return_map(self.A_u)
        T = s2.t_events[0][0]
        ts = np.linspace(0, T, n, endpoint=False)
        pts = []
        for t in ts:
            p = s1.sol(t) if t <= 1.0 else s2.sol(t)
            pts.append(p)
        return np.array(pts), T

    # ---------------------------------------------------------------- classification
    def label(self, y0):
        xi, v = float(y0[0]), float(y0[1])
        if math.hypot(xi - self.xs, v) < self.r_in:
            return STEADY
        w = self.V0 - v
        if w == 0:
            if self.sticks_at(xi):
                return STICK
            w = -(xi + 2 * self.D * self.V0 - self.mu0)  # leaves to the side of the net force
        s = 1.0 if w > 0 else -1.0
        t = 0.0
        amps = []

        def disc(t, y):
            return math.hypot(y[0] - self.xs, y[1]) - self.r_in

        disc.terminal, disc.direction = True, -1

        def sec(t, y):
            return y[1]

        sec.direction = -1
        while t < self.t_max:
            sol = solve_ivp(
                self.field(s),
                (t, self.t_max),
                [xi, v],
                method="DOP853",
                rtol=RTOL,
                atol=ATOL,
                events=[self.w_event(s, t), disc, sec],
            )
            amps += [p[0] - self.xs for p in sol.y_events[2] if p[0] > self.xs]
            if len(amps) >= 6 and np.ptp(amps[-6:]) < 1e-9:
                return CYCLE
            if sol.status != 1:
                return UNRES
            if len(sol.t_events[1]):
                return STEADY
            t = float(sol.t_events[0][0])
            xi, v = float(sol.y_events[0][0][0]), self.V0
            if self.sticks_at(xi):
                return STICK
            s = -s  # reversal through w = 0
        return UNRES

    def check_stick_exit_sticks_again(self):
        """After a stick phase the mass leaves at (mu(0) - 2 D V0, V0) in forward slip; that
        orbit must stick again (a stick-slip cycle), so every sticking state ends there."""
        xi, v, s, t = self.mu0 - 2 * self.D * self.V0, self.V0, 1.0, 0.0
        for _ in range(20):
            sol = solve_ivp(
                self.field(s),
                (t, t + 200.0),
                [xi, v],
                method="DOP853",
                rtol=RTOL,
                atol=ATOL,
                events=self.w_event(s, t),
                first_step=1e-6,
            )
            if sol.status != 1:
                return False
            t, xi = float(sol.t_events[0][0]), float(sol.y_events[0][0][0])
            if self.sticks_at(xi):
                return True
            s = -s
        return False


def make_case(name):
    if name == "paper":
        osc = jf.BeltOscillator.paper_example(D=0.04)
        t_max = 4000.0  # the cycle's multiplier is ~1.04: slow escape near it
    else:
        osc = jf.BeltOscillator(D=0.05, V0=1.5, law=jf.ExponentialDecay(0.5, 0.5, 2))
        t_max = 1500.0
    law = osc.law
    ref = Reference(
        float(osc.D), float(osc.V0), float(law.mu_inf), float(law.dmu), float(law.alpha), t_max
    )
    return osc, ref


def box(name, ref, n, rng):
    if name == "paper":
        return np.stack([ref.xs + rng.uniform(-1.0, 1.0, n), rng.uniform(-1.0, 1.0, n)], -1)
    return np.stack([rng.uniform(-2.0, 2.0, n), rng.uniform(0.0, 2.0, n)], -1)


def near_cycle(ref, n, rng):
    """Points of the cycle's orbit scaled radially by 1 + delta, 0.2 % <= |delta| <= 2 %."""
    orbit, _ = ref.cycle_orbit(64)
    k = rng.integers(0, len(orbit), n)
    delta = rng.uniform(0.002, 0.02, n) * rng.choice([-1.0, 1.0], n)
    c = np.array([ref.xs, 0.0])
    return c + (1 + delta)[:, None] * (orbit[k] - c), delta


_cases = {}


def case(name):
    if name not in _cases:
        osc, ref = make_case(name)
        orbit, _ = ref.cycle_orbit(64)
        _cases[name] = (osc, ref, orbit)
    return _cases[name]


def check_reference_preconditions(ref, orbit):
    # the disc r < A_u / 2 lies inside the unstable cycle's orbit
    assert np.min(np.hypot(orbit[:, 0] - ref.xs, orbit[:, 1])) > 1.2 * ref.r_in
    # no other sliding cycle inside: the return map is below the diagonal on (0, A_u)
    for a in np.linspace(0.1, 0.95, 8) * ref.A_u:
        assert ref.return_map(a)[0] < a
    # and above it (up to 20 % more) it grows: the cycle is unstable
    for a in np.linspace(1.02, 1.2, 3) * ref.A_u:
        if a < ref.V0:
            assert ref.return_map(a)[0] > a
    assert ref.check_stick_exit_sticks_again()


def run_comparison(name, n_box, n_near, seed):
    osc, ref, orbit = case(name)
    check_reference_preconditions(ref, orbit)
    rng = np.random.default_rng(seed)
    near, delta = near_cycle(ref, n_near, rng)
    states = np.concatenate([box(name, ref, n_box, rng), near])
    ref_lab = np.array([ref.label(s) for s in states])
    # the reference itself: inside the cycle -> steady sliding, outside -> stick-slip
    np.testing.assert_array_equal(ref_lab[n_box:], np.where(delta < 0, STEADY, STICK))
    resolved = ref_lab != UNRES
    assert np.mean(resolved) >= 0.98, np.unique(ref_lab, return_counts=True)
    assert {STEADY, STICK} <= set(ref_lab[:n_box].tolist()) or n_box < 20
    bm = jf.basins(osc, states)
    lab = np.asarray(bm.labels)
    # jaxfric's own (independently found) unstable cycle sits at the reference amplitude
    (cyc,) = [c for c in bm.attractors.cycles if not c.stable]
    assert abs(float(cyc.section_amplitude) - ref.A_u) < 1e-5 * ref.A_u
    bad = np.flatnonzero(resolved & (lab != ref_lab))
    assert bad.size == 0, [(states[i].tolist(), int(ref_lab[i]), int(lab[i])) for i in bad[:10]]
    return ref


def test_reference_cycle_amplitude_refines_the_averaging_closed_form():
    # first-order averaging is close to the shot cycle, not equal to it (a real refinement)
    for name in ("paper", "belt"):
        _, ref, _ = case(name)
        gamma = ref.dmu * math.exp(-ref.alpha * ref.V0)
        a0 = brentq(lambda A: -ref.D * A + gamma * i1(ref.alpha * A), 1e-3, 0.999 * ref.V0)
        assert 1e-7 < abs(ref.A_u - a0) < 0.1 * a0


@pytest.mark.parametrize("name,n_box,n_near", [("paper", 20, 12), ("belt", 18, 10)])
def test_basin_labels_equal_the_event_driven_reference_quick(name, n_box, n_near):
    run_comparison(name, n_box, n_near, seed=1)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "belt"])
def test_basin_labels_equal_the_event_driven_reference_300_states(name):
    run_comparison(name, n_box=180, n_near=120, seed=2)
