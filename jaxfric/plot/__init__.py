"""Matplotlib figures for jaxfric (the only part of jaxfric that imports matplotlib).

Each figure function takes data objects returned by the library (or a few arrays), draws on a
given `ax` (or a new figure), and returns `(fig, ax)`. Importing this module does not change
the matplotlib backend.
"""

from ._basins import (
    basin_map_figure as basin_map_figure,
    basin_sweep_figure as basin_sweep_figure,
)
from ._bifurcation import bifurcation_diagram as bifurcation_diagram
from ._common import (
    physical_axes as physical_axes,
    physical_parameter_axis as physical_parameter_axis,
    save_figure as save_figure,
)
from ._fit import fit_figure as fit_figure
from ._maps import (
    amplitude_rate_figure as amplitude_rate_figure,
    averaged_bifurcation_figure as averaged_bifurcation_figure,
    friction_plane_section_figure as friction_plane_section_figure,
    friction_planes_figure as friction_planes_figure,
    portrait_section_figure as portrait_section_figure,
    quadrant_map_figure as quadrant_map_figure,
    stability_map_figure as stability_map_figure,
)
from ._phase import phase_portrait as phase_portrait, time_series as time_series
