r"""Use case: the basin of attraction of steady sliding at D = 0.04 (the paper's example).

Near the Hopf border a linearly stable steady state can sit inside an unstable limit cycle
(the subcritical Hopf bifurcation of section 3, eq. 22; Fig. 11b), so a finite disturbance
throws the system into stick-slip. `jf.basins` labels every initial state of a grid by the
attractor it goes to (exact Filippov switch; labelled at the first return to the section
through the steady state, whose monotone return map is known from the computed cycles). The
unstable sliding cycle from shooting (`jf.find_limit_cycles`) is the basin boundary; it is
drawn over the map together with the stick-slip cycle and the first-order averaged cycle
(`jp.basin_map_figure`). Printed: the basin fractions and the minimal disturbance that
leads to stick-slip.

Run: `python examples/basin_map.py [--quick] [--out DIR]`.
"""

# %%
import _common
import matplotlib.pyplot as plt

import jaxfric as jf
import jaxfric.plot as jp


opts = _common.options(__doc__)
osc = jf.BeltOscillator.paper_example(D=0.04)
V0 = float(osc.V0)

# %% The cycles by shooting (the basin boundary) and the averaged prediction
cycles = jf.find_limit_cycles(osc, amplitude_range=(0.01, 0.9 * V0), n=24)
for c in cycles:
    print(
        f"sliding cycle (shooting): section amplitude {float(c.section_amplitude):.6g}, "
        f"multiplier {float(c.multiplier):.6g} ({'stable' if bool(c.stable) else 'unstable'})"
    )
av = jf.averaging(osc)
print(f"averaged cycle: A2 = {float(av.cycles[0].amplitude):.6g} ({av.hopf_type} Hopf)")

# %% The basin map
shape = (64, 64) if opts.quick else (256, 256)
xg, vg = jf.basin_grid(osc, shape)
with _common.Timer(f"basins on a {shape[0]} x {shape[1]} grid"):
    bm = jf.basins(osc, (xg, vg), cycles=[float(c.section_amplitude) for c in cycles])
print(bm.summary())
info = bm.info
print(
    f"time: attractors {info['time_attractors']:.2f} s, labelling {info['time_labelling']:.2f} s "
    f"(includes compilation) for {bm.n} states"
)

# %% Figure
fig, ax = plt.subplots(figsize=(7.5, 6), layout="constrained")
jp.basin_map_figure(bm, ax=ax)
ax.set_title(f"Basins at D = 0.04 (paper example), {shape[0]} x {shape[1]} states")
_common.save(fig, opts, "basin_map.png")
