"""Basins of attraction: exact labels, fractions, sweeps, checkpoints.

Files: `_codes` (label constants), `_classify` (work-queue labelling loops on the integrator
core: brute force and the fast section path),
`_attractors` (return map, cycles, stick-exit orbit, interval table), `_runner` (`basins`:
grids, samples, chunks, shards, checkpoints, processes), `_io` (save/load), `_checkpoint` (zarr store), `_sweep`.
"""

from ._attractors import (
    Attractors as Attractors,
    clear_attractor_memo as clear_attractor_memo,
    find_attractors as find_attractors,
    return_map_numeric as return_map_numeric,
    SlidingCycle as SlidingCycle,
    StickSlipOrbit as StickSlipOrbit,
)
from ._codes import (
    DIVERGED as DIVERGED,
    label_name as label_name,
    SLIDING_CYCLE as SLIDING_CYCLE,
    STEADY_SLIDING as STEADY_SLIDING,
    STICK_SLIP as STICK_SLIP,
    UNRESOLVED as UNRESOLVED,
)
from ._io import (
    load_basins as load_basins,
    LoadedBasinMap as LoadedBasinMap,
    save_basins as save_basins,
)
from ._runner import (
    basin_grid as basin_grid,
    BasinMap as BasinMap,
    basins as basins,
    UniformSamples as UniformSamples,
)
from ._sweep import basin_sweep as basin_sweep, BasinSweep as BasinSweep
