"""Shared plotting helpers. Importing `jaxfric.plot` never selects a matplotlib backend."""

from __future__ import annotations

import os

import matplotlib.pyplot as plt
import numpy as np


def new_axes(ax=None, *, figsize=(6.0, 4.5)):
    """Return `(fig, ax)`: the given axes' figure, or a new figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax


def save_figure(fig, path, *, dpi: int = 130) -> str:
    """Save `fig` (a figure, or the `(fig, ax)` a figure function returns) to `path` (folders
    created), close it, and return the path."""
    if isinstance(fig, tuple):
        fig = fig[0]
    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _scale(value) -> float:
    return float(np.asarray(value))


def physical_axes(ax, osc, *, length_unit: str = "mm", speed_unit: str = "m/s"):
    r"""Add secondary axes in physical units to axes drawn in $(\xi, \xi')$: the position
    $x = \xi L$ on top and the velocity $\dot x = \xi' \omega_0 L$ on the right (needs an
    oscillator with physical scales). **Returns:** `(top, right)` secondary axes."""
    sc = osc.scales
    if sc is None:
        raise ValueError("physical_axes needs an oscillator built with physical scales")
    factors = {"m": 1.0, "mm": 1e3, "um": 1e6}
    speeds = {"m/s": 1.0, "mm/s": 1e3}
    if length_unit not in factors or speed_unit not in speeds:
        raise ValueError(f"units: length in {list(factors)}, speed in {list(speeds)}")
    fx = _scale(sc.L) * factors[length_unit]
    fv = _scale(sc.velocity) * speeds[speed_unit]
    top = ax.secondary_xaxis("top", functions=(lambda x: x * fx, lambda x: x / fx))
    top.set_xlabel(f"x [{length_unit}]")
    right = ax.secondary_yaxis("right", functions=(lambda v: v * fv, lambda v: v / fv))
    right.set_ylabel(f"velocity [{speed_unit}]")
    return top, right


def physical_parameter_axis(ax, osc, name: str):
    """Add a top axis with the physical value of parameter `name` (`D` as the damping d in
    N s/m, `V0` as the belt speed v0 in m/s); other parameters are left alone. **Returns:** the
    secondary axes or None."""
    sc = osc.scales
    if sc is None:
        return None
    if name == "D":
        f, label = 2 * _scale(sc.m) * _scale(sc.omega0), "damping d [N s/m]"
    elif name == "V0":
        f, label = _scale(sc.velocity), "belt speed v0 [m/s]"
    else:
        return None
    top = ax.secondary_xaxis("top", functions=(lambda x: x * f, lambda x: x / f))
    top.set_xlabel(label)
    return top
