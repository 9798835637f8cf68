r"""Fitting friction laws to measured data, with uncertainties and their consequences.

One file per concept, each readable alone:

- `_statistics`: outcome codes (`FIT_RESULTS`), the Student $t$ quantile and the linearised
  covariance with the one identifiability diagnosis both fits use;
- `_reparam`: bounds by reparameterisation, shared by both fits;
- `_initial_guess`: heuristic starting laws;
- `_curve`: `fit_friction` and `FitResult` (a law fitted to a measured curve $\mu(w_i)$);
- `_compare`: `compare_laws` and `LawComparison` (ranking by AIC/BIC);
- `_consequences`: `stability_consequences` (friction slope, Hopf border, Hopf type with
  intervals);
- `_trajectory`: `fit_trajectory` and `TrajectoryFit` (parameters from a recorded motion);
- `_csv`: `load_friction_csv`;
- `_report`: readable reprs and plain-data dicts of the results.
"""

from ._compare import compare_laws as compare_laws, LawComparison as LawComparison
from ._consequences import (
    stability_consequences as stability_consequences,
    StabilityConsequences as StabilityConsequences,
    UncertainValue as UncertainValue,
)
from ._csv import load_friction_csv as load_friction_csv
from ._curve import fit_friction as fit_friction, FitResult as FitResult
from ._initial_guess import initial_guess as initial_guess
from ._statistics import (
    FIT_RESULTS as FIT_RESULTS,
    IdentifiabilityWarning as IdentifiabilityWarning,
)
from ._trajectory import fit_trajectory as fit_trajectory, TrajectoryFit as TrajectoryFit
