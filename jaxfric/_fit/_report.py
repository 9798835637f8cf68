"""Readable reprs and plain-data dicts of the fit results (the shared ones of
`jaxfric._report`)."""

from __future__ import annotations

from .._report import to_data, values_repr


__all__ = ["to_data", "values_repr"]
