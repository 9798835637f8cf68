"""`jaxfric.basin_sweep`: basin fractions and the minimal disturbance against a parameter."""

from __future__ import annotations

import os

import numpy as np

from .._averaging import averaging, hopf_border
from .._oscillator import require_single
from .._report import ResultModule
from ._codes import DIVERGED, SLIDING_CYCLE, STEADY_SLIDING, STICK_SLIP, UNRESOLVED
from ._runner import basins


class BasinSweep(ResultModule):
    r"""Basin fractions against one parameter.

    **Fields:**

    - `name`: the parameter (`"D"`, `"V0"` or a friction-law field); `values`: `(m,)`.
    - `label_codes`: the label columns of `fractions` (steady sliding, stick-slip, sliding
      cycles 0..k, diverged, unresolved).
    - `fractions`, `stderr`: `(m, len(label_codes))` (stderr is NaN unless sampled states).
    - `min_disturbance`: `(m,)` from the labelled states; `min_disturbance_exact`: `(m,)` from the
      unstable cycle bounding steady sliding's basin (0 where steady sliding is unstable).
    - `cycle_amplitudes`: list of per-value arrays of sliding-cycle section amplitudes;
      `cycle_stable`: matching booleans.
    - `averaged_amplitude`: `(m,)` first-order averaging cycle amplitude (`jf.averaging`, NaN if
      none or unavailable); `hopf_border`: value of the parameter at the Hopf border
      (`jf.hopf_border`; NaN if unavailable).
    """

    name: str
    values: np.ndarray
    label_codes: tuple
    fractions: np.ndarray
    stderr: np.ndarray
    min_disturbance: np.ndarray
    min_disturbance_exact: np.ndarray
    cycle_amplitudes: list
    cycle_stable: list
    averaged_amplitude: np.ndarray
    hopf_border: float

    def fraction(self, label: int) -> np.ndarray:
        """Column of `fractions` for `label` (zeros if it never occurs)."""
        if int(label) not in self.label_codes:
            return np.zeros(len(self.values))
        return self.fractions[:, self.label_codes.index(int(label))]


def _averaged_amplitude(osc):
    """The first averaged cycle amplitude, NaN without a cycle or where averaging does not
    apply to the oscillator (its `ValueError`)."""
    try:
        av = averaging(osc)
    except ValueError:
        return np.nan
    amps = [float(c.amplitude) for c in av.cycles]
    return amps[0] if amps else np.nan


def _hopf_border(osc, name):
    """The Hopf border in `name`, NaN where averaging does not apply (its `ValueError`)."""
    try:
        return float(hopf_border(osc, name))
    except ValueError:
        return np.nan


def basin_sweep(osc, name: str, values, grid_or_samples, **basins_kwargs) -> BasinSweep:
    r"""Basin fractions and the minimal disturbance for each value of one parameter.

    **Arguments:**

    - `osc`: the base [`jaxfric.BeltOscillator`][].
    - `name`: `"D"`, `"V0"` or a friction-law field name (see `BeltOscillator.replace`).
    - `values`: 1-D array of parameter values.
    - `grid_or_samples`: as in [`jaxfric.basins`][] (the same states for every value).
    - `basins_kwargs`: passed to [`jaxfric.basins`][] (`method`, `dt`, `chunk_size`, ...;
      a `checkpoint` directory gets one sub-directory per value).

    **Returns:** a [`jaxfric.BasinSweep`][].
    """
    require_single(
        osc,
        "basin_sweep",
        hint="vary one parameter with name= and values=, and loop over the others",
    )
    osc.parameter(name)  # validates the name
    values = np.atleast_1d(np.asarray(values, float))
    if values.ndim != 1 or values.size < 1:
        raise ValueError("values must be a non-empty 1-D array")
    ckpt = basins_kwargs.pop("checkpoint", None)
    maps = []
    for k, val in enumerate(values):
        o = osc.replace(**{name: val})
        kw = dict(basins_kwargs)
        if ckpt is not None:
            kw["checkpoint"] = os.path.join(os.fspath(ckpt), f"value_{k:04d}")
        maps.append(basins(o, grid_or_samples, **kw))
    n_cyc = max([len(m.attractors.stable_cycles) for m in maps] + [0])
    codes = (
        (STEADY_SLIDING, STICK_SLIP)
        + tuple(SLIDING_CYCLE + k for k in range(n_cyc))
        + (DIVERGED, UNRESOLVED)
    )
    fr = np.array([[m.fraction(c) for c in codes] for m in maps])
    se = np.array([[m.fraction_stderr.get(c, np.nan) for c in codes] for m in maps])
    if maps and maps[0].kind == "samples":
        n = maps[0].n
        se = np.sqrt(fr * (1 - fr) / n)
    return BasinSweep(
        name=name,
        values=values,
        label_codes=codes,
        fractions=fr,
        stderr=se,
        min_disturbance=np.array([m.min_disturbance for m in maps]),
        min_disturbance_exact=np.array([m.min_disturbance_exact for m in maps]),
        cycle_amplitudes=[
            np.array([c.section_amplitude for c in m.attractors.cycles]) for m in maps
        ],
        cycle_stable=[np.array([c.stable for c in m.attractors.cycles]) for m in maps],
        averaged_amplitude=np.array([_averaged_amplitude(m.osc) for m in maps]),
        hopf_border=_hopf_border(osc, name),
    )
