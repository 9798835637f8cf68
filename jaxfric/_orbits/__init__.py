r"""Periodic orbits of the belt oscillator: return map, shooting, Floquet multipliers,
the stick-slip cycle, continuation and bifurcation data.

**Sliding cycles.** A *sliding* limit cycle stays in forward slip ($w = V_0 - \xi' > 0$), so it
is a periodic orbit of the smooth forward-sliding flow (the dimensionless equation (11) of the
paper, in forward slip)

$$\xi'' + 2 D \xi' + \xi = \mu(V_0 - \xi').$$

It is found on the Poincare section $\Sigma = \{\xi' = 0,\ \xi > \xi_S\}$ through the steady
state $\xi_S = \mu(V_0)$ (eq. 5). With the *section amplitude* $A = \xi - \xi_S > 0$, the return
map $P(A)$ follows the orbit from $(\xi_S + A, 0)$ once around the steady state to its next
crossing of $\Sigma$ (the second zero of $\xi'$). Fixed points $P(A) = A$ are the cycles; for a
planar autonomous flow the nontrivial Floquet multiplier of the cycle equals $P'(A)$, so the
cycle is stable iff $|P'(A)| < 1$ (the map is monotone, $P' > 0$).

**Numerics.** Everything steps on the stick/slip core (`jaxfric._integrate`): its lanes,
tableaus (default: the order-8 DOP853), event location and switch interface. The sliding
return map uses `_section.ForwardSlidingSwitch`, a switch of the core's interface for the
smooth forward-sliding flow in the shifted coordinate $z = \xi - \xi_S$ (round-off scales with
the amplitude, which matters near the Hopf point) that stops at the section; the stick-slip
cycle uses the core's exact switch with its stops at the section and at the first stick.
Every event (the return to $\Sigma$, the stick line $w = 0$, the velocity extrema) is located
inside the step where it happens by Newton's method on the *length of that RK step*: the
located point is exactly a point of the discrete flow, and its gradient comes from the
implicit function theorem (the converged length is a `stop_gradient`, corrected by one Newton
step whose divisor is also stopped). Everything is differentiable in forward mode
(`jax.jvp`, `jax.jacfwd`: the loops are `lax.while_loop`s); the Floquet multiplier is a
`jax.jvp` of the return map through the located crossing.

Modules: `_results` (result types and codes), `_section` (the use of the core), `_return_map`,
`_search` (the fixed-point search shared with the basins' attractor search), `_cycles`
(shooting, `find_limit_cycles`), `_stick_slip`, `_continuation`, `_diagram`.

**The stick-slip cycle.** Every stick phase ends at the same state
$y_e = (\mu(0) - 2 D V_0,\ V_0)$ (stick ends exactly when $\xi + 2DV_0 = \mu(0)$). The orbit
from $y_e$ slips forward; when $w$ returns to $0$ the stick test $|\xi + 2 D V_0| \le \mu(0)$
decides stick or reversal. Once it sticks, the analytic stick phase ($\xi' = V_0$) brings it back to $y_e$ exactly: the stick-slip
cycle exists. If instead its section amplitude decreases from one crossing of $\Sigma$ to the
next without sticking, the orbit is nested inside its previous loop forever (planar flow, monotone
return map) and never sticks again: the cycle does not exist (the exit orbit decays to a sliding
attractor).
"""

from ._continuation import continue_cycles as continue_cycles
from ._cycles import find_limit_cycles as find_limit_cycles, limit_cycle as limit_cycle
from ._diagram import numerical_bifurcation_diagram as numerical_bifurcation_diagram
from ._results import (
    CycleBranch as CycleBranch,
    LimitCycle as LimitCycle,
    NumericalBifurcationDiagram as NumericalBifurcationDiagram,
    ReturnMap as ReturnMap,
    StickSlipBranch as StickSlipBranch,
    StickSlipCycle as StickSlipCycle,
)
from ._return_map import return_map as return_map
from ._stick_slip import (
    stick_slip_branch as stick_slip_branch,
    stick_slip_cycle as stick_slip_cycle,
)
