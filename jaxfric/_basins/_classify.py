r"""The labelling loops: a work queue of lanes inside one `lax.while_loop`.

Both classifiers step with the integrator core (`jaxfric._integrate`: the exact switch on
structure-of-arrays lanes, every lane stopping at its first crossing of the section
$\xi' = 0,\ \xi > \xi_S$ and at its first stick, both located inside the step) and share the
queue:

- `"brute"` (the reference): integrate with the exact switch and stop a trajectory as soon as
  it is classified: it sticks (label of the stick-exit orbit's fate), it converged to steady
  sliding (distance to $(\xi_S, 0)$ below `fp_tol` and decreasing, steady sliding linearly
  stable), or its section amplitude came within `cycle_tol` of a stable sliding cycle.
- `"fast"`: the same integration, but a trajectory is labelled at its first return to the
  section $\xi' = 0,\ \xi > \xi_S$ with amplitude $A < A_\text{stick}$ by the interval table
  of the monotone return map (or at its first stick).

Lanes that finish write their label and pull the next initial state by index (a cumulative
sum over the finished lanes), so long and short trajectories share the lanes. The refill runs
every `refill_every` steps (16), and the RK4 proposal of the next step is carried through
the loop (the switch's `propose` / `accept`): on a 2-core CPU this made the labelling about
4x cheaper per state than one refill per step, with the same labels. A lane stopped at a
section crossing that does not decide its label is resumed at once.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._integrate import (
    _cast_osc,
    ExactSwitch,
    init_lanes,
    LaneState,
    RESULTS,
    resume,
    RK4,
    STOP_SECTION,
    STOP_STICK,
    where_lanes,
)
from ._codes import _CONTINUE, _NOT_DONE, DIVERGED, STEADY_SLIDING, UNRESOLVED


MAX_CYCLES = 8


class Tables(eqx.Module):
    """Everything the classifiers need, as arrays (so a parameter sweep does not recompile)."""

    dt: Array
    t_max: Array
    r_max: Array
    fp_stable: Array
    fp_tol: Array
    a_stick: Array
    bounds: Array  # (MAX_CYCLES,) cycle section amplitudes, ascending, padded with +inf
    interval_labels: Array  # (MAX_CYCLES + 1,) label of (bounds[k-1], bounds[k]) (CONTINUE ok)
    cycle_labels: Array  # (MAX_CYCLES,) label of each cycle if stable, else CONTINUE
    cycle_tol: Array  # (MAX_CYCLES,)
    stick_label: Array  # label of every trajectory that sticks


# the core's exact switch as the labellers use it: RK4, stop at the section and at the
# first stick (every stick ends at the same exit state, so its label is known)
_SWITCH = ExactSwitch(tab=RK4, stop_at_section=True, stop_at_stick=True, stats=False)


def _classify(method: str, tb: Tables, old: LaneState, new: LaneState, osc):
    """The label each lane earns in this iteration (`_NOT_DONE` if none), and whether a lane
    stopped at a section crossing goes on (its label is not decided there)."""
    xs = osc.steady_state()
    r0 = jnp.hypot(old.xi - xs, old.v)
    r1 = jnp.hypot(new.xi - xs, new.v)
    diverged = (new.result != RESULTS.success) | (r1 > tb.r_max)
    fp = tb.fp_stable & (r1 < tb.fp_tol) & (r1 < r0)
    at_section = (new.stop == STOP_SECTION) & (old.stop != STOP_SECTION)
    A = new.xi - xs
    if method == "brute":
        diff = jnp.abs(A[:, None] - tb.bounds[None, :])
        hit = (diff < tb.cycle_tol[None, :]) & (tb.cycle_labels[None, :] != _CONTINUE)
        k = jnp.argmax(hit, axis=1)
        sec_label = jnp.where(jnp.any(hit, axis=1), tb.cycle_labels[k], _CONTINUE)
    elif method == "fast":
        # compare_all: a few bounds; the default scan method is a nested while loop per step
        k = jnp.searchsorted(tb.bounds, jnp.maximum(A, 0.0), method="compare_all")
        sec_label = jnp.where(A < tb.a_stick, tb.interval_labels[k], _CONTINUE)
    else:  # pragma: no cover
        raise ValueError(method)
    sec_done = at_section & (sec_label != _CONTINUE)
    timeout = new.t >= tb.t_max
    label = jnp.full(r1.shape, _NOT_DONE, jnp.int32)
    label = jnp.where(timeout, UNRESOLVED, label)
    label = jnp.where(fp, STEADY_SLIDING, label)
    label = jnp.where(sec_done, sec_label, label)
    label = jnp.where((new.stop == STOP_STICK) & (old.stop != STOP_STICK), tb.stick_label, label)
    label = jnp.where(diverged, DIVERGED, label)
    return label, at_section & ~sec_done


def _pre_label(osc, tb: Tables, xi, v):
    """Labels known before integrating: on the stick segment, exactly at the steady state, or
    non-finite."""
    xs = osc.steady_state()
    on_stick = (v == osc.V0) & osc.can_stick(xi)
    lab = jnp.full(xi.shape, _NOT_DONE, jnp.int32)
    lab = jnp.where((xi == xs) & (v == 0), STEADY_SLIDING, lab)
    lab = jnp.where(on_stick, tb.stick_label, lab)
    lab = jnp.where(~(jnp.isfinite(xi) & jnp.isfinite(v)), DIVERGED, lab)
    return lab


def label_states(
    osc,
    tb: Tables,
    xi0: Array,
    v0: Array,
    *,
    method: str,
    lanes: int,
    use_pre: bool = True,
    refill_every: int = 16,
    return_states: bool = False,
):
    """Label the states `(xi0[k], v0[k])` with a lane work queue. Traceable (call under jit).

    The lanes take `refill_every` steps between two refills (a lane that finishes inside
    such a block keeps its first label and idles to the block's end); the refill (gather of
    fresh states, scatter of labels, prefix sum) then costs a fraction of a step per lane.
    A trajectory's label depends on its own steps only, so it does not depend on
    `refill_every` or `lanes`.

    **Returns:** `(labels (n,) int32, lane steps)`; with `return_states`, also the time and
    state `(t, xi, v)` (each `(n,)`) of every trajectory's lane when it was retired: for a
    trajectory labelled at a section crossing or at a stick, that event (the lane stops
    there).
    """
    n = xi0.shape[0]
    L = min(lanes, n)
    k_steps = max(1, int(refill_every))

    osc = _cast_osc(osc, xi0.dtype)
    dt = tb.dt.astype(xi0.dtype)
    t_max = jnp.broadcast_to(tb.t_max.astype(xi0.dtype), (L,))
    sw = _SWITCH

    def load(idx):
        ii = jnp.clip(idx, 0, n - 1)
        xi, v = xi0[ii], v0[ii]
        ln = init_lanes(osc, xi, v, 0.0)
        pre = _pre_label(osc, tb, xi, v) if use_pre else jnp.full(xi.shape, _NOT_DONE, jnp.int32)
        return ln, pre

    idx0 = jnp.arange(L, dtype=jnp.int32)
    ln0, pre0 = load(idx0)
    labels0 = jnp.full((n,), UNRESOLVED, jnp.int32)
    nan = jnp.full((n,), jnp.nan, xi0.dtype)
    ends0 = (nan, nan, nan) if return_states else ()

    def cond(c):
        return jnp.any(c[1] < n)

    def body(c):
        ln, idx, pre, nxt, labels, it, ends = c

        def inner(_, s):
            # the proposal of the next step is carried (computed once, at the end of this
            # step) so that the event logic reads it instead of recomputing it
            ln, pr, lab = s
            new, _ = sw.accept(osc, ln, pr, t_max)
            got, go_on = _classify(method, tb, ln, new, osc)
            got = jnp.where(pre != _NOT_DONE, pre, got)
            lab = jnp.where(lab == _NOT_DONE, got, lab)
            new = resume(new, go_on & (lab == _NOT_DONE))
            return new, sw.propose(osc, new, t_max, dt), lab

        lab0 = jnp.full(idx.shape, _NOT_DONE, jnp.int32)
        pr0 = sw.propose(osc, ln, t_max, dt)
        new, _, lab = jax.lax.fori_loop(0, k_steps, inner, (ln, pr0, lab0))
        active = idx < n
        done = active & (lab != _NOT_DONE)
        labels = labels.at[jnp.where(done, idx, n)].set(lab, mode="drop")
        if return_states:
            ends = tuple(
                e.at[jnp.where(done, idx, n)].set(x, mode="drop")
                for e, x in zip(ends, (new.t, new.xi, new.v))
            )
        rank = jnp.cumsum(done.astype(jnp.int32)) - 1
        nid = nxt + rank
        take = done & (nid < n)
        fresh, fpre = load(nid)
        new = where_lanes(take, fresh, new)
        pre = jnp.where(take, fpre, jnp.where(done, _NOT_DONE, pre))
        idx = jnp.where(done, jnp.where(take, nid, n), idx)
        nxt = nxt + jnp.sum(done, dtype=jnp.int32)
        return new, idx, pre, nxt, labels, it + k_steps, ends

    c0 = (ln0, idx0, pre0, jnp.asarray(L, jnp.int32), labels0, jnp.asarray(0, jnp.int32), ends0)
    _, _, _, _, labels, it, ends = jax.lax.while_loop(cond, body, c0)
    if return_states:
        return (labels, it) + ends
    return labels, it
