r"""Fig. 9 of the paper: the parameter discussion f(D, alpha) = 2D - gamma*alpha.

For the exponential law (section 3.2.1) the function f(D, alpha) = 2D - gamma(alpha) alpha with
gamma = dmu exp(-alpha V0) is the extended damping (eqs. 8, 22). Its contour lines separate
the phase-portrait types: cond. 2, f = 0, is the Hopf border (eq. 22); cond. 1 and cond. 4,
f = +2 and f = -2, are where the linearised fixed point changes between node and focus
(eq. 28); cond. 3 (dashed) is A2 = V0, where the unstable limit cycle touches the stick line
and is caught by the stick-slip cycle (eq. 23). The map is `jf.stability_map` for the paper's
example (V0 = 0.5556, dmu = 0.15, section 3.3), with alpha and D varied. Left: the
physically damped range around the Hopf border; right: a wide range in D (negative D means
negative viscous damping) showing cond. 1 and cond. 4.

Run: `python examples/fig09_stability_map.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)
osc = jf.BeltOscillator.paper_example(D=0.04)
n = 41 if opts.quick else 161
alpha = jnp.linspace(0.05, 12.0, n)

# %% Near the Hopf border: cond. 2 and cond. 3
with _common.Timer("stability_map (near border)"):
    sm = jf.stability_map(osc, ("D", jnp.linspace(0.0, 0.12, n)), ("alpha", alpha), method="closed")
# %% Wide range: cond. 1 and cond. 4
with _common.Timer("stability_map (wide)"):
    sw = jf.stability_map(
        osc, ("D", jnp.linspace(-1.3, 1.3, n)), ("alpha", alpha), method="closed", n_scan=50
    )

f = np.asarray(sm.extended_damping)
i_a = int(np.argmin(np.abs(np.asarray(sm.y) - float(osc.law.alpha))))
print(
    f"paper example alpha = {float(osc.law.alpha):.4g}: Hopf border D* = "
    f"{float(jf.hopf_border(osc, 'D')):.6g}"
)
print(
    f"largest border over the map: D* = max(gamma alpha)/2 = {-np.min(f[:, 0]) / 2:.6g} "
    f"at alpha = {float(sm.y[np.argmin(f[:, 0])]):.4g} (= 1/V0 = {1 / float(osc.V0):.4g})"
)

# %% Figure
fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.8), layout="constrained")
for ax, m, levels in ((axes[0], sm, [0.0]), (axes[1], sw, [-2.0, 0.0, 2.0])):
    X, Y = np.meshgrid(np.asarray(m.x), np.asarray(m.y))
    F = np.asarray(m.extended_damping)
    lim = np.max(np.abs(F))
    pc = ax.pcolormesh(X, Y, F, cmap="RdBu", vmin=-lim, vmax=lim, shading="auto")
    fig.colorbar(pc, ax=ax, label=r"$f(D, \alpha) = 2D - \gamma\alpha$")
    cs = ax.contour(X, Y, F, levels=levels, colors="k", linewidths=1.5, linestyles="solid")
    names = {-2.0: "cond. 4", 0.0: "cond. 2", 2.0: "cond. 1"}
    ax.clabel(cs, fmt=lambda v: names[float(v)], fontsize=8)
    if m is sm:
        # cond. 3: A2 = V0. No cycle where f < 0 (margin +); on the stable side a cycle beyond
        # the search range (A2 > 2 V0) is certainly invalid (margin -).
        margin = np.asarray(m.cycle_margin)
        margin = np.where(np.isnan(margin), np.where(F > 0, -1.0, 1.0), margin)
        c3 = ax.contour(X, Y, margin, levels=[0.0], colors="k", linestyles="--", linewidths=1.2)
        ax.clabel(c3, fmt=lambda v: "cond. 3", fontsize=8)
    ax.set_xlabel("damping $D$")
    ax.set_ylabel(r"slope parameter $\alpha$")
for D, mk in ((0.03, "v"), (0.04, "^")):
    axes[0].plot(
        D, float(osc.law.alpha), mk, color="gold", mec="k", ms=8, label=f"paper example, D = {D}"
    )
axes[0].text(0.003, 10.5, "U/x: unstable,\nstick-slip", fontsize=8)
axes[0].text(0.041, 4.6, "S/U", fontsize=9)
axes[0].text(0.075, 5.0, "stable; cycle $A_2 > V_0$\ncaught by stick-slip", fontsize=8)
axes[0].legend(fontsize=8, loc="upper right")
axes[0].set_title(r"Fig. 9: $f(D,\alpha)$ near the Hopf border")
axes[1].set_title("wide range: node/focus borders (cond. 1, 4)")
_common.save(fig, opts, "fig09_stability_map.png")
