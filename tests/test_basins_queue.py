"""The basin work queue on the integrator core: labels must not depend on how often the lanes
are refilled or how many lanes there are, and a lane retired at a section crossing is exactly
where the core's own section stop puts it. The fast path is checked against the brute-force
reference."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxfric as jf
from jaxfric import _integrate as core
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


def test_retired_lane_is_the_core_section_crossing(paper04):
    """States on the section below the unstable cycle are labelled at their first return; the
    queue's lane is then exactly the core's located crossing (same steps, same events), and the
    crossing is on the section to round-off."""
    osc, att, _ = paper04
    xs = float(osc.steady_state())
    amps = np.linspace(0.06, 0.23, 35)  # (fp_tol = 0.05: not labelled by convergence first)
    xi, v = jnp.asarray(xs + amps), jnp.zeros(amps.size)
    tb = att.tables(osc)
    f = eqx.filter_jit(
        lambda o, t, x, u: label_states(o, t, x, u, method="fast", lanes=8, return_states=True)
    )
    lab, _, t_end, xi_end, v_end = (np.asarray(a) for a in f(osc, tb, xi, v))
    assert np.all(lab == jf.STEADY_SLIDING)
    st = core.init_lanes(osc, xi, v, 0.0)
    st = jax.jit(lambda s: core.run_lanes(osc, s, 1e3, dt=float(tb.dt), stop_at_section=True))(st)
    assert np.all(np.asarray(st.stop) == core.STOP_SECTION)
    np.testing.assert_array_equal(t_end, np.asarray(st.t))
    np.testing.assert_array_equal(xi_end, np.asarray(st.xi))
    assert np.all(v_end == 0.0)
    # one revolution, and the amplitude decays (inside the unstable cycle)
    assert np.all((t_end > 5.5) & (t_end < 7.0))
    assert np.all(xi_end - xs < amps)
