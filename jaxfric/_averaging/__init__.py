r"""First-order averaging of the mass-on-a-belt oscillator for any friction law
(the paper's eqs. (12)-(49)).

With $z = \xi - \xi_S$ the sliding equation is $z'' + z = f(z, z')$,

$$f = -2 D z' + \operatorname{sign}(w)\,\mu(|w|) - \mu(V_0), \qquad w = V_0 - z'.$$

The harmonic ansatz $z = A \sin\theta$, $z' = A\cos\theta$ and first-order averaging give the
amplitude equation (eqs. 15, 34)

$$A' = g(A) = \frac{1}{2\pi}\int_0^{2\pi} f(A\sin\theta, A\cos\theta)\cos\theta\,d\theta
       = -D A + \frac{1}{2\pi}\int_0^{2\pi}\big[F(V_0 - A\cos\theta) - \mu(V_0)\big]\cos\theta\,d\theta,$$

$F(w) = \operatorname{sign}(w)\mu(|w|)$, and $\psi' = 0$ (eq. 19). Everything here is derived
from $g$:

- [`jaxfric.amplitude_rate`][] evaluates $g$ by quadrature for any law, or by a closed form
  (exponential: $-DA + \gamma I_1(\alpha A)$; the paper's series eq. (18); rational; cubic eq. 34);
- [`jaxfric.averaging`][] finds the stationary amplitudes (the steady state $A = 0$ and the limit
  cycles), their stability and validity, and the Hopf type;
- [`jaxfric.hopf_border`][] solves $g'(0) = 0$ for a parameter;
- [`jaxfric.cubic_coefficients`][], [`jaxfric.K_from_k`][], [`jaxfric.k_from_K`][] and
  [`jaxfric.friction_planes`][] are the generalised (cubic) analysis of section 4 (eqs. 33, 47-49);
- [`jaxfric.sensitivities`][] and [`jaxfric.cycle_amplitude`][] differentiate it all;
- [`jaxfric.stability_map`][], [`jaxfric.bifurcation_diagram`][], [`jaxfric.quadrant_map`][],
  [`jaxfric.friction_plane_map`][] are the parameter maps of Figs. 9, 10, 12/15, 14, 16-17 as data
  (the figures are in `jaxfric.plot`).

**Accuracy of the quadrature.** On the sliding branch $A \le V_0$ the integrand is as smooth as
$\mu$ and $2\pi$-periodic; the trapezoidal rule with `n_nodes` points is exact for
trigonometric polynomials of degree `< n_nodes` (so exact for the cubic law, to rounding) and
converges geometrically for analytic laws (exponential, rational, Popp-Stelter). For
$A > V_0$ the motion would cross $w = 0$ (where the real system sticks; the cycle is then
invalid, cond. 3) and $F$ jumps at $|A\cos\theta|$ crossing $V_0$; there the integral is split
at the kinks $\theta_k = \pm\arccos(V_0/A)$ and each smooth piece gets Gauss-Legendre with
`n_nodes` points, again geometrically convergent for analytic laws. Laws with limited
smoothness ([`jaxfric.Tabulated`][]: $C^1$ PCHIP; [`jaxfric.Stribeck`][] with `delta < 1`)
converge algebraically; raise `n_nodes` for them. $g$ is continuous at $A = V_0$ but has an
infinite right slope there.
"""

from ._amplitude import amplitude_rate as amplitude_rate
from ._cubic import (
    cubic_coefficients as cubic_coefficients,
    CubicCoefficients as CubicCoefficients,
    friction_planes as friction_planes,
    FrictionPlanes as FrictionPlanes,
    K_from_k as K_from_k,
    k_from_K as k_from_K,
)
from ._cycles import (
    AveragedCycle as AveragedCycle,
    Averaging as Averaging,
    averaging as averaging,
    cycle_amplitude as cycle_amplitude,
    OUTSIDE_STICK_SLIP as OUTSIDE_STICK_SLIP,
    stick_slip_radius as stick_slip_radius,
    TOUCHES_STICK as TOUCHES_STICK,
    VALID as VALID,
)
from ._hopf import hopf_border as hopf_border
from ._maps import (
    bifurcation_diagram as bifurcation_diagram,
    BifurcationDiagram as BifurcationDiagram,
    CENTER as CENTER,
    friction_plane_map as friction_plane_map,
    FrictionPlaneMap as FrictionPlaneMap,
    QUADRANT_LABELS as QUADRANT_LABELS,
    quadrant_map as quadrant_map,
    QuadrantMap as QuadrantMap,
    S_U as S_U,
    S_X as S_X,
    stability_map as stability_map,
    StabilityMap as StabilityMap,
    STABLE_FOCUS as STABLE_FOCUS,
    STABLE_NODE as STABLE_NODE,
    U_S as U_S,
    U_X as U_X,
    UNSTABLE_FOCUS as UNSTABLE_FOCUS,
    UNSTABLE_NODE as UNSTABLE_NODE,
)
from ._sensitivities import (
    _with_slope_perturbation as _with_slope_perturbation,
    Sensitivities as Sensitivities,
    sensitivities as sensitivities,
)
