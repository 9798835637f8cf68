"""The basin work queue and lane kernel after the speed-ups: labels must not depend on how
often the lanes are refilled or how many lanes there are, and the one-root event step must
reproduce the two-root formulation (separate Hermite roots for the stick line and the section,
earliest wins) bit for bit. The fast path is checked against the brute-force reference."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfric as jf
from jaxfric._basins import _kernel as K
from jaxfric._basins._classify import label_states


@pytest.fixture(scope="module")
def paper04():
    osc = jf.BeltOscillator.paper_example(D=0.04)
    return osc, jf.find_attractors(osc), jf.find_attractors(osc, method="brute")


def _grid_states(osc, n):
    xg, vg = jf.basin_grid(osc, (n, n))
    X, V = np.meshgrid(xg, vg, indexing="ij")
    return jnp.asarray(X.ravel()), jnp.asarray(V.ravel())


@eqx.filter_jit
def _labels(osc, tb, xi, v, method, lanes, refill_every):
    return label_states(osc, tb, xi, v, method=method, lanes=lanes, refill_every=refill_every)[0]


def test_labels_independent_of_refill_and_lanes(paper04):
    osc, att, att_b = paper04
    xi, v = _grid_states(osc, 24)
    tb = att.tables(osc)
    ref = np.asarray(_labels(osc, tb, xi, v, "fast", 64, 1))
    for lanes, every in ((64, 16), (5, 3), (577, 16), (576, 1)):
        got = np.asarray(_labels(osc, tb, xi, v, "fast", lanes, every))
        np.testing.assert_array_equal(got, ref, err_msg=f"lanes={lanes} refill_every={every}")
    # the brute-force reference (its own attractor search, one refill per step) agrees
    brute = np.asarray(_labels(osc, att_b.tables(osc), xi, v, "brute", 64, 1))
    np.testing.assert_array_equal(brute, ref)
    assert set(np.unique(ref)) == {jf.STEADY_SLIDING, jf.STICK_SLIP}


def _two_root_step(osc, ln, dt):
    """The event timing of the kernel written with two root finds (stick line, section) and
    the earlier crossing taken, as before the one-root form."""
    V0 = osc.V0
    pr = K.propose(osc, ln)
    xi1, v1, a1 = pr
    h = ln.h
    retry = ln.pend != K.PEND_NONE
    w0 = ln.d * (V0 - ln.v)
    w1 = ln.d * (V0 - v1)
    line = (~retry) & (((w0 > 0) & (w1 <= 0)) | ((w0 == 0) & (w1 < 0)))
    sec = (~retry) & (ln.d > 0) & (ln.v > 0) & (v1 <= 0)
    inf = jnp.inf
    s_line = jnp.where(line, K.hermite_root(ln.v - V0, v1 - V0, h * ln.a, h * a1), inf)
    s_sec = jnp.where(sec, K.hermite_root(ln.v, v1, h * ln.a, h * a1), inf)
    assert_excl = jnp.all(~(line & sec))
    s = jnp.clip(jnp.minimum(s_line, s_sec), 1e-6, 1.0)
    typ = jnp.where(s_line <= s_sec, K.PEND_LINE, K.PEND_SECTION).astype(jnp.int32)
    event = line | sec
    return event, jnp.where(event, s * h, dt), jnp.where(event, typ, K.PEND_NONE), assert_excl


def test_one_root_step_equals_two_root_form(paper04):
    osc, _, _ = paper04
    rng = np.random.default_rng(3)
    xs = float(osc.steady_state())
    n = 512
    xi = jnp.asarray(xs + rng.uniform(-1.5, 1.5, n))
    v = jnp.asarray(rng.uniform(-1.5, float(osc.V0) + 0.5, n))
    dt = 0.05

    @eqx.filter_jit
    def run(osc, xi, v):
        ln = K.make_lanes(osc, xi, v, dt)

        def body(ln, _):
            event, h_ref, pend_ref, excl = _two_root_step(osc, ln, dt)
            new, ev = K.step(osc, ln, dt)
            ok = jnp.all(new.h == h_ref) & jnp.all(new.pend == pend_ref) & excl
            return new, (ok, jnp.sum(event), jnp.sum(ev.section), jnp.sum(ev.stuck))

        return jax.lax.scan(body, ln, None, length=400)[1]

    ok, n_ev, n_sec, n_stuck = (np.asarray(a) for a in run(osc, xi, v))
    assert ok.all()
    # the comparison covered events of both kinds
    assert n_ev.sum() > 100 and n_sec.sum() > 10 and n_stuck.sum() > 10
