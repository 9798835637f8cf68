"""jaxfric: friction-induced vibration of the mass-on-a-belt oscillator, in JAX.

Public API; implementation lives in the private modules.
"""

import importlib.metadata
import warnings as _warnings

from ._averaging import (
    amplitude_rate as amplitude_rate,
    AveragedCycle as AveragedCycle,
    Averaging as Averaging,
    averaging as averaging,
    bifurcation_diagram as bifurcation_diagram,
    BifurcationDiagram as BifurcationDiagram,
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
    QUADRANT_LABELS as QUADRANT_LABELS,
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
    label_name as label_name,
    load_basins as load_basins,
    LoadedBasinMap as LoadedBasinMap,
    save_basins as save_basins,
    SLIDING_CYCLE as SLIDING_CYCLE,
    SlidingCycle as SlidingCycle,
    STEADY_SLIDING as STEADY_SLIDING,
    STICK_SLIP as STICK_SLIP,
    StickSlipOrbit as StickSlipOrbit,
    UniformSamples as UniformSamples,
    UNRESOLVED as UNRESOLVED,
)
from ._cache import enable_compilation_cache as enable_compilation_cache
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
    student_t_quantile as student_t_quantile,
    TrajectoryFit as TrajectoryFit,
    UncertainValue as UncertainValue,
)
from ._friction import (
    AbstractFrictionLaw as AbstractFrictionLaw,
    all_law_types as all_law_types,
    Cubic as Cubic,
    ExponentialDecay as ExponentialDecay,
    law_from_name as law_from_name,
    PoppStelter as PoppStelter,
    RationalDecay as RationalDecay,
    Stribeck as Stribeck,
    Tabulated as Tabulated,
)
from ._integrate import (
    ButcherTableau as ButcherTableau,
    DP5 as DP5,
    init_lanes as init_lanes,
    lane_step as lane_step,
    LaneState as LaneState,
    RK4 as RK4,
    rk_step as rk_step,
    SaveAt as SaveAt,
    simulate as simulate,
    SLIP_BACKWARD as SLIP_BACKWARD,
    SLIP_FORWARD as SLIP_FORWARD,
    smooth_sign as smooth_sign,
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
    __version__ = importlib.metadata.version("jaxfric")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+unknown"


# Deprecated names of the result-code vocabulary (one release; each use warns). To be merged into
# the package's one deprecation table when there is one.
_ENUM_ALIASES = {"ORBIT_RESULTS": (RESULTS, "jaxfric.RESULTS")}


def __getattr__(name):
    if name in _ENUM_ALIASES:
        obj, new = _ENUM_ALIASES[name]
        _warnings.warn(
            f"jaxfric.{name} is deprecated; use {new} (removed in 0.3)",
            DeprecationWarning,
            stacklevel=2,
        )
        return obj
    raise AttributeError(f"module 'jaxfric' has no attribute {name!r}")
