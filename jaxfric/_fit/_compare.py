"""Law comparison: several friction laws fitted to the same data, ranked by AIC or BIC."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import equinox as eqx
import numpy as np
from jaxtyping import ArrayLike

from .._friction import AbstractFrictionLaw
from .._report import ResultModule
from ._curve import fit_friction, FitResult


__all__ = ["LawComparison", "compare_laws"]


class LawComparison(ResultModule):
    r"""Several laws fitted to the same data, ranked by an information criterion.

    **Fields:**

    - `fits`: tuple of [`jaxfric.FitResult`][], best first.
    - `criterion`: `"aic"` or `"bic"` (static).

    The Akaike-type weights are $e^{-\Delta_i/2} / \sum_j e^{-\Delta_j/2}$ with $\Delta_i$ the
    criterion minus the best one.
    """

    fits: tuple[FitResult, ...]
    criterion: str = eqx.field(static=True)

    @property
    def best(self) -> FitResult:
        """The best-ranked fit."""
        return self.fits[0]

    @property
    def scores(self) -> np.ndarray:
        """The criterion of each fit, in ranked order."""
        return np.array([float(getattr(f, self.criterion)) for f in self.fits])

    @property
    def delta(self) -> np.ndarray:
        """Criterion minus the best criterion."""
        s = self.scores
        return s - s[0]

    @property
    def weights(self) -> np.ndarray:
        """Akaike (or Schwarz) weights of the ranked fits."""
        e = np.exp(-0.5 * self.delta)
        return e / e.sum()

    def table(self) -> str:
        """A ranked table: law, p, R^2, AIC, BIC, Delta and weight."""
        c = self.criterion.upper()
        lines = [
            f"{'rank':<5}{'law':<18}{'p':>3}{'R^2':>12}{'AIC':>13}{'BIC':>13}"
            f"{'Delta ' + c:>12}{'weight':>9}  parameters"
        ]
        for i, (f, d, wt) in enumerate(zip(self.fits, self.delta, self.weights)):
            params = ", ".join(f"{n}={float(v):.4g}" for n, v in zip(f.names, f.values))
            flag = "" if bool(f.identifiable) else "  (not identifiable)"
            if not bool(f.success):
                flag += f"  (optimiser: {f.result_name})"
            lines.append(
                f"{i + 1:<5}{type(f.law).__name__:<18}{len(f.names):>3}"
                f"{float(f.r_squared):>12.6f}{float(f.aic):>13.4f}{float(f.bic):>13.4f}"
                f"{d:>12.4f}{wt:>9.4f}  {params}{flag}"
            )
        return "\n".join(lines)

    def summary(self) -> str:
        """The ranked table as text (see `table`)."""
        return self.table()

    def to_dict(self) -> dict:
        """Plain data: the criterion, the ranked fits (each as `FitResult.to_dict`), their
        scores, Delta values and weights."""
        return {
            "criterion": self.criterion,
            "fits": [f.to_dict() for f in self.fits],
            "scores": self.scores.tolist(),
            "delta": self.delta.tolist(),
            "weights": self.weights.tolist(),
        }

    def __repr__(self):
        laws = ", ".join(type(f.law).__name__ for f in self.fits)
        return f"LawComparison(criterion={self.criterion!r}, fits=({laws}), scores={self.scores})"

    def __str__(self):
        return self.table()


def compare_laws(
    laws: Sequence[AbstractFrictionLaw | str | type[AbstractFrictionLaw]],
    w: ArrayLike,
    mu: ArrayLike,
    *,
    criterion: str = "aic",
    **fit_kwargs: Any,
) -> LawComparison:
    r"""Fit several friction laws to the same data and rank them by AIC or BIC.

    **Arguments:**

    - `laws`: starting laws, law classes or names (see [`jaxfric.fit_friction`][]).
    - `w`, `mu`: the data (1-D).
    - `criterion`: `"aic"` (default) or `"bic"`.
    - `fit_kwargs`: passed to every `fit_friction` call (`weights`, `starts`, ...).

    **Returns:** a [`jaxfric.LawComparison`][] (`.fits` best first, `.table()`).
    """
    if criterion not in ("aic", "bic"):
        raise ValueError(f"criterion must be 'aic' or 'bic', got {criterion!r}")
    if len(laws) == 0:
        raise ValueError("compare_laws: give at least one law")
    if np.ndim(mu) != 1:
        raise ValueError("compare_laws: mu must be 1-D (one data set)")
    fits = [fit_friction(law, w, mu, **fit_kwargs) for law in laws]
    score = [float(getattr(f, criterion)) for f in fits]
    score = [s if np.isfinite(s) else np.inf for s in score]
    order = np.argsort(score, kind="stable")
    return LawComparison(fits=tuple(fits[i] for i in order), criterion=criterion)
