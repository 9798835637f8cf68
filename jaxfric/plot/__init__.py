"""Matplotlib figures for jaxfric (the only part of jaxfric that imports matplotlib).

Each figure function takes data objects returned by the library (or a few arrays), draws on a
given `ax` (or a new figure), and returns `(fig, ax)`. Importing this module does not change
the matplotlib backend. Figure functions are named after what they draw, with the suffix
`_figure`.
"""

from .._deprecated import module_getattr as _module_getattr
from ._basins import (
    basin_map_figure as basin_map_figure,
    basin_sweep_figure as basin_sweep_figure,
)
from ._bifurcation import numerical_bifurcation_figure as numerical_bifurcation_figure
from ._common import (
    physical_axes as physical_axes,
    physical_parameter_axis as physical_parameter_axis,
    save_figure as save_figure,
)
from ._fit import fit_figure as fit_figure
from ._maps import (
    amplitude_rate_figure as amplitude_rate_figure,
    averaged_bifurcation_figure as averaged_bifurcation_figure,
    averaged_section_figure as averaged_section_figure,
    friction_plane_map_figure as friction_plane_map_figure,
    friction_planes_figure as friction_planes_figure,
    quadrant_map_figure as quadrant_map_figure,
    stability_map_figure as stability_map_figure,
)
from ._phase import (
    phase_portrait_figure as phase_portrait_figure,
    time_series_figure as time_series_figure,
)


# Old names, for one release (a DeprecationWarning on use; not in dir() or the API reference).
__getattr__ = _module_getattr(
    "jaxfric.plot",
    {
        "bifurcation_diagram": (
            numerical_bifurcation_figure,
            "jaxfric.plot.numerical_bifurcation_figure",
        ),
        "phase_portrait": (phase_portrait_figure, "jaxfric.plot.phase_portrait_figure"),
        "time_series": (time_series_figure, "jaxfric.plot.time_series_figure"),
        "friction_plane_section_figure": (
            friction_plane_map_figure,
            "jaxfric.plot.friction_plane_map_figure",
        ),
        "portrait_section_figure": (
            averaged_section_figure,
            "jaxfric.plot.averaged_section_figure",
        ),
    },
)
