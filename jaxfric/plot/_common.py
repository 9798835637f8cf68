"""Shared plotting helpers."""

from __future__ import annotations

import os

import matplotlib


if os.environ.get("MPLBACKEND") is None:
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402


def new_axes(ax=None, *, figsize=(6.0, 4.5)):
    """Return `(fig, ax)`: the given axes' figure, or a new figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax


def save_figure(fig, path, *, dpi: int = 130) -> str:
    """Save `fig` to `path` (folders created), close it, and return the path."""
    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
