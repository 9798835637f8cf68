r"""Fig. 14 of the paper: bifurcation diagrams, subcritical (exponential law) and
supercritical (cubic law), averaged and numerical.

(a) The paper's exponential law (section 3.3) over D: at the Hopf border D* = gamma alpha / 2
(eq. 22) an unstable sliding cycle is born on the stable side (subcritical); it grows with D
until it touches the stick line (A = V0, cond. 3 / B1), where it meets the stick-slip cycle.
(b) A cubic law (eq. 29) with K3 > 0 (eq. 33): the Hopf point K1 = 0 (eq. 39) is supercritical,
a stable cycle A2 = sqrt(-4 K1 / (3 K3)) (eq. 36) exists on the unstable side until it reaches
B1 and is caught by stick-slip. Both panels are `jf.numerical_bifurcation_diagram`: sliding
cycles by shooting and pseudo-arclength continuation (velocity amplitude max |xi'|), the
stick-slip cycle, and the first-order averaged amplitudes, drawn by `jp.numerical_bifurcation_figure`.

Run: `python examples/fig14_bifurcation_diagrams.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf
import jaxfric.plot as jp


opts = _common.options(__doc__)
n = 13 if opts.quick else 41
kw = dict(n=n, n_starts=1 if opts.quick else 2, max_points=30 if opts.quick else 200)

# %% (a) exponential law: subcritical
osc_a = jf.BeltOscillator.paper_example(D=0.045)
# %% (b) cubic law with K3 > 0 whose Hopf point is at D = 0.05: supercritical
V0, D_h, K3 = float(osc_a.V0), 0.05, 0.3
k1, k2, k3 = (float(x) for x in jf.k_from_K(jnp.array([0.0, 0.0, K3]), D=D_h, V0=V0))
osc_b = jf.BeltOscillator(D=0.03, V0=V0, law=jf.Cubic(mu0=0.4, k1=k1, k2=k2, k3=k3))

fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained")
for ax, osc, rng, tag in (
    (axes[0], osc_a, (0.02, 0.07), "(a) exponential law"),
    (axes[1], osc_b, (0.0, 0.07), "(b) cubic law, $K_3 > 0$"),
):
    av = jf.averaging(osc)
    with _common.Timer(f"numerical bifurcation diagram {tag}"):
        bd = jf.numerical_bifurcation_diagram(osc, "D", rng, **kw)
    print(
        f"{tag}: Hopf type (averaging) {av.hopf_type}; Hopf border D* = "
        f"{float(jf.hopf_border(osc, 'D')):.6g}; linear border on the grid "
        f"{float(bd.linear_border):.6g}"
    )
    for b in bd.branches:
        st = np.asarray(b.stable)
        print(
            f"  branch: {len(st)} points, D in [{float(np.min(b.parameter)):.5g}, "
            f"{float(np.max(b.parameter)):.5g}], {'stable' if st.all() else 'unstable' if not st.any() else 'mixed'}; "
            f"Hopf at {float(b.hopf):.6g}, grazing at {float(b.grazing):.6g} ({b.stop_reason})"
        )
    ex = np.asarray(bd.stick_slip.cycles.exists)
    P = np.asarray(bd.stick_slip.parameter)
    print(
        f"  stick-slip cycle exists for D in [{P[ex].min():.4g}, {P[ex].max():.4g}] on the grid"
        if ex.any()
        else "  no stick-slip cycle on the grid"
    )
    jp.numerical_bifurcation_figure(
        bd, ax=ax, title=f"Fig. 14{tag}: {av.hopf_type} Hopf bifurcation"
    )
    ax.set_xlabel("damping $D$")
_common.save(fig, opts, "fig14_bifurcation_diagrams.png")
