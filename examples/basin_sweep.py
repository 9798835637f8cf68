r"""Use case: basin fractions and the minimal disturbance against the damping D.

For the paper's example (exponential law, section 3.3) steady sliding is linearly stable for
D > D* = 0.03654 (eq. 22), but only inside the unstable limit cycle; `jf.basin_sweep` runs
`jf.basins` for each D on the same box of initial states and reports the fraction that ends
in steady sliding or in stick-slip, and the minimal disturbance (distance from the steady
state to the nearest state that goes to stick-slip). The averaged cycle amplitude A2 (eq. 21)
is the first-order estimate of that distance. Drawn by `jp.basin_sweep_figure`.

Run: `python examples/basin_sweep.py [--quick] [--out DIR]`.
"""

# %%
import _common
import equinox as eqx
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf
import jaxfric.plot as jp


opts = _common.options(__doc__)
osc = jf.BeltOscillator.paper_example(D=0.04)
D_values = np.linspace(0.03, 0.065, 5 if opts.quick else 11)
shape = (32, 32) if opts.quick else (80, 80)
# the same box for every D: the default grid of the middle value
xg, vg = jf.basin_grid(osc, shape)

# %%
with _common.Timer(f"basin sweep over {len(D_values)} values of D, {shape[0]}x{shape[1]} states"):
    sw = jf.basin_sweep(osc, "D", D_values, (xg, vg))
print(f"Hopf border D* = {sw.hopf_border:.6g}")
# the averaged cycle that bounds the basin: the valid one (A2 < V0, cond. 3) if any
A2_valid = []
for D in sw.values:
    valid = [c for c in jf.averaging(osc.replace(D=float(D))).cycles if bool(c.valid)]
    A2_valid.append(float(valid[0].amplitude) if valid else float("nan"))
A2_valid = np.array(A2_valid)
print("    D      steady   stick-slip   min. disturbance (map / boundary orbit)   averaged A2")
for k, D in enumerate(sw.values):
    A2 = A2_valid[k]
    print(
        f"  {D:.4f}   {sw.fraction(jf.STEADY_SLIDING)[k]:.4f}   {sw.fraction(jf.STICK_SLIP)[k]:.4f}"
        f"       {sw.min_disturbance[k]:.4g} / {sw.min_disturbance_exact[k]:.4g}"
        f"                      {A2:.4g}"
    )

# %% Figure (with the valid averaged amplitude: BasinSweep.averaged_amplitude may hold an
# invalid root A2 >= V0 of the amplitude equation where steady sliding is unstable)
sw = eqx.tree_at(lambda s: s.averaged_amplitude, sw, A2_valid)
fig, ax = plt.subplots(figsize=(7.5, 5), layout="constrained")
jp.basin_sweep_figure(sw, ax=ax)
ax.set_title("Basin fractions and minimal disturbance vs D (paper example)")
_common.save(fig, opts, "basin_sweep.png")
