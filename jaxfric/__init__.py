"""jaxfric: friction-induced vibration of the mass-on-a-belt oscillator, in JAX.

Public API; implementation lives in the private modules.
"""

import importlib.metadata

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
from ._oscillator import (
    BeltOscillator as BeltOscillator,
    LinearStability as LinearStability,
    Scales as Scales,
)


try:
    __version__ = importlib.metadata.version("jaxfric")
except importlib.metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+unknown"
