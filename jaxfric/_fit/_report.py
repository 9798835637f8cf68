"""Readable reprs and plain-data dicts of the fit results (the shared ones of
`jaxfric._report`), and the outcome properties both fit results share."""

from __future__ import annotations

from jaxtyping import Array

from .._report import ResultModule, to_data, values_repr
from ._statistics import FIT_RESULTS, indistinguishable, result_name


__all__ = ["FitOutcome", "to_data", "values_repr"]


class FitOutcome(ResultModule):
    """Base of [`jaxfric.FitResult`][] and [`jaxfric.TrajectoryFit`][]: the optimiser's
    outcome (`result`) and the identifiability (`identifiable`, `null_direction` over
    `names`), read as a flag and names."""

    @property
    def success(self) -> Array:
        """True where the optimiser reported success (for the best start of a curve fit)."""
        return self.result == FIT_RESULTS.successful

    @property
    def result_name(self) -> str:
        """Name of the outcome, e.g. `"successful"` (unbatched results only)."""
        return result_name(self.result)

    @property
    def indistinguishable(self) -> tuple[str, ...]:
        """Names of the parameters the data cannot tell apart (empty when identifiable):
        the large components (>= 1/4 of the largest) of `null_direction`. Unbatched only."""
        if bool(self.identifiable):
            return ()
        return indistinguishable(self.names, self.null_direction)
