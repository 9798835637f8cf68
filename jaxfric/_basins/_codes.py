r"""Label codes of a basin map (module constants, as in Attractors.jl: -1 = unresolved).

- `STEADY_SLIDING = 1`: the trajectory converges to steady sliding $(\xi_S, 0)$.
- `STICK_SLIP = 2`: the trajectory ends on the stick-slip cycle (it sticks, and the orbit that
  leaves stick at $(\mu(0) - 2 D V_0, V_0)$ returns to stick).
- `DIVERGED = 3`: the state became non-finite or left every bounded region.
- `SLIDING_CYCLE = 4`: the first (smallest) *stable* pure-sliding limit cycle; the $k$-th stable
  sliding cycle (by increasing section amplitude, $k = 0, 1, \dots$) has label
  `SLIDING_CYCLE + k`.
- `UNRESOLVED = -1`: not classified within the time horizon.
"""

from __future__ import annotations


UNRESOLVED = -1
"""Basin label -1 ([`jaxfric.BASIN_LABELS`][] `unresolved`): not classified within the time horizon."""
STEADY_SLIDING = 1
r"""Basin label 1 ([`jaxfric.BASIN_LABELS`][] `steady_sliding`): converges to steady sliding $(\xi_S, 0)$."""
STICK_SLIP = 2
"""Basin label 2 ([`jaxfric.BASIN_LABELS`][] `stick_slip`): ends on the stick-slip cycle."""
DIVERGED = 3
"""Basin label 3 ([`jaxfric.BASIN_LABELS`][] `diverged`): the state became non-finite or left every bounded region."""
SLIDING_CYCLE = 4
"""Basin label 4 ([`jaxfric.BASIN_LABELS`][] `sliding_cycle`): the smallest stable pure-sliding limit cycle; the $k$-th stable sliding cycle (by increasing section amplitude) has label `SLIDING_CYCLE + k`."""

# internal: "keep integrating" in the interval table of the fast path (never an output label)
_CONTINUE = -2
# internal: lane not finished
_NOT_DONE = -3


def label_name(label: int) -> str:
    """A readable name for a label code (e.g. `"sliding cycle 1"` for `SLIDING_CYCLE + 1`)."""
    label = int(label)
    if label == UNRESOLVED:
        return "unresolved"
    if label == STEADY_SLIDING:
        return "steady sliding"
    if label == STICK_SLIP:
        return "stick-slip"
    if label == DIVERGED:
        return "diverged"
    if label >= SLIDING_CYCLE:
        return f"sliding cycle {label - SLIDING_CYCLE}"
    raise ValueError(f"unknown basin label {label}")
