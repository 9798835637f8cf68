"""jaxfric: friction-induced vibration of the mass-on-a-belt oscillator, in JAX.

Public API; implementation lives in the private modules.
"""

import importlib.metadata as _metadata

from . import _averaging, _basins, _fit, _integrate
from ._averaging import (
    amplitude_rate as amplitude_rate,
    averaged_bifurcation_diagram as averaged_bifurcation_diagram,
    AveragedBifurcationDiagram as AveragedBifurcationDiagram,
    AveragedCycle as AveragedCycle,
    Averaging as Averaging,
    averaging as averaging,
    CENTER as CENTER,
    cubic_coefficients as cubic_coefficients,
    CubicCoefficients as CubicCoefficients,
    cycle_amplitude as cycle_amplitude,
    friction_plane_map as friction_plane_map,
    friction_planes as friction_planes,
    FrictionPlaneMap as FrictionPlaneMap,
    FrictionPlanes as FrictionPlanes,
    hopf_border as hopf_border,
    K_from_k as K_from_k,
    k_from_K as k_from_K,
    OUTSIDE_STICK_SLIP as OUTSIDE_STICK_SLIP,
    quadrant_map as quadrant_map,
    QuadrantMap as QuadrantMap,
    S_U as S_U,
    S_X as S_X,
    Sensitivities as Sensitivities,
    sensitivities as sensitivities,
    stability_map as stability_map,
    StabilityMap as StabilityMap,
    STABLE_FOCUS as STABLE_FOCUS,
    STABLE_NODE as STABLE_NODE,
    stick_slip_radius as stick_slip_radius,
    TOUCHES_STICK as TOUCHES_STICK,
    U_S as U_S,
    U_X as U_X,
    UNSTABLE_FOCUS as UNSTABLE_FOCUS,
    UNSTABLE_NODE as UNSTABLE_NODE,
    VALID as VALID,
)
from ._basins import (
    Attractors as Attractors,
    basin_grid as basin_grid,
    basin_sweep as basin_sweep,
    BasinMap as BasinMap,
    basins as basins,
    BasinSweep as BasinSweep,
    clear_attractor_memo as clear_attractor_memo,
    DIVERGED as DIVERGED,
    find_attractors as find_attractors,
    load_basins as load_basins,
    LoadedBasinMap as LoadedBasinMap,
    save_basins as save_basins,
    SLIDING_CYCLE as SLIDING_CYCLE,
    STEADY_SLIDING as STEADY_SLIDING,
    STICK_SLIP as STICK_SLIP,
    UniformSamples as UniformSamples,
    UNRESOLVED as UNRESOLVED,
)
from ._cache import enable_compilation_cache as enable_compilation_cache
from ._deprecated import module_getattr as _module_getattr
from ._enum import (
    BASIN_LABELS as BASIN_LABELS,
    CYCLE_VALIDITY as CYCLE_VALIDITY,
    MODE as MODE,
    PORTRAIT as PORTRAIT,
    QUADRANT as QUADRANT,
    RESULTS as RESULTS,
)
from ._fit import (
    compare_laws as compare_laws,
    fit_friction as fit_friction,
    FIT_RESULTS as FIT_RESULTS,
    fit_trajectory as fit_trajectory,
    FitResult as FitResult,
    IdentifiabilityWarning as IdentifiabilityWarning,
    initial_guess as initial_guess,
    LawComparison as LawComparison,
    load_friction_csv as load_friction_csv,
    stability_consequences as stability_consequences,
    StabilityConsequences as StabilityConsequences,
    TrajectoryFit as TrajectoryFit,
    UncertainValue as UncertainValue,
)
from ._friction import (
    AbstractFrictionLaw as AbstractFrictionLaw,
    all_law_types as all_law_types,
    Cubic as Cubic,
    ExponentialDecay as ExponentialDecay,
    law_from_name as law_from_name,
    law_type as law_type,
    PoppStelter as PoppStelter,
    RationalDecay as RationalDecay,
    Stribeck as Stribeck,
    Tabulated as Tabulated,
)
from ._integrate import (
    ButcherTableau as ButcherTableau,
    SaveAt as SaveAt,
    simulate as simulate,
    SLIP_BACKWARD as SLIP_BACKWARD,
    SLIP_FORWARD as SLIP_FORWARD,
    Solution as Solution,
    STICK as STICK,
)
from ._io import (
    open_result as open_result,
    save_result as save_result,
    to_dataset as to_dataset,
)
from ._orbits import (
    continue_cycles as continue_cycles,
    CycleBranch as CycleBranch,
    find_limit_cycles as find_limit_cycles,
    limit_cycle as limit_cycle,
    LimitCycle as LimitCycle,
    numerical_bifurcation_diagram as numerical_bifurcation_diagram,
    NumericalBifurcationDiagram as NumericalBifurcationDiagram,
    return_map as return_map,
    ReturnMap as ReturnMap,
    stick_slip_branch as stick_slip_branch,
    stick_slip_cycle as stick_slip_cycle,
    StickSlipBranch as StickSlipBranch,
    StickSlipCycle as StickSlipCycle,
)
from ._oscillator import (
    BeltOscillator as BeltOscillator,
    LinearStability as LinearStability,
    Scales as Scales,
)


try:
    __version__ = _metadata.version("jaxfric")
except _metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+unknown"


# Renamed and privatised names, for one release: each use warns (DeprecationWarning). They are
# served by a module `__getattr__`, so they cost nothing at import and are not in `dir()`.
__getattr__ = _module_getattr(
    "jaxfric",
    {
        # renamed
        "bifurcation_diagram": (
            averaged_bifurcation_diagram,
            "jaxfric.averaged_bifurcation_diagram",
        ),
        "BifurcationDiagram": (AveragedBifurcationDiagram, "jaxfric.AveragedBifurcationDiagram"),
        "SlidingCycle": (LimitCycle, "jaxfric.LimitCycle"),
        "StickSlipOrbit": (StickSlipCycle, "jaxfric.StickSlipCycle"),
        # internals, private from 0.3
        "rk_step": (_integrate.rk_step, "jaxfric.simulate (rk_step is internal)"),
        "init_lanes": (_integrate.init_lanes, "jaxfric.simulate (init_lanes is internal)"),
        "lane_step": (_integrate.lane_step, "jaxfric.simulate (lane_step is internal)"),
        "LaneState": (_integrate.LaneState, "jaxfric.simulate (LaneState is internal)"),
        "smooth_sign": (_integrate.smooth_sign, 'jaxfric.simulate(switch="smooth", eps=...)'),
        "RK4": (_integrate.RK4, 'the solver name solver="rk4"'),
        "DP5": (_integrate.DP5, 'the solver name solver="dopri5"'),
        "student_t_quantile": (
            _fit._statistics.student_t_quantile,
            "scipy.stats.t.ppf (student_t_quantile is internal)",
        ),
        "label_name": (_basins._codes.label_name, "the basin label codes' names"),
        "ORBIT_RESULTS": (RESULTS, "jaxfric.RESULTS"),
        "QUADRANT_LABELS": (
            _averaging._maps.QUADRANT_LABELS,
            "jaxfric.QUADRANT (its items' names and messages: QUADRANT.name_of(code), "
            "QUADRANT.message_of(code))",
        ),
    },
)
