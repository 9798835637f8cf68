r"""Fig. 17 of the paper: the section k2 = 0 of friction-parameter space with S1, S2 and the
wedge where limit cycles exist.

In the (k1, k3) plane at k2 = 0 the Hopf plane S1 = 0 (K1 = 2D + k1 + 3 V0^2 k3 = 0, eq. 48)
and the plane S2 = 0 (K3 = k3 = 0, eq. 49) are straight lines. Limit cycles around the steady
state exist only where K1 and K3 have opposite signs (eq. 38): in the two acute wedges
between S1 and S2; there the cycle is unstable above S1 (subcritical side, S/U) and stable
below it (supercritical side, U/S). Hatched: the cycle amplitude A2 exceeds V0 (beyond B1,
eq. 44; it would touch the stick line). The map is `jf.friction_plane_map` for D = 0.04 and
the paper's V0; the thin contours show the signed distance S1(k). The script also prints where
the Taylor cubic of the paper's exponential law (`jf.Cubic.from_exponential`, eq. 30) lies
(it has k2 != 0, so it is not in this section).

Run: `python examples/fig17_friction_plane_section.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

import jaxfric as jf


opts = _common.options(__doc__)
osc = jf.BeltOscillator.paper_example(D=0.04)
D, V0 = float(osc.D), float(osc.V0)
n = 101 if opts.quick else 401
k1 = jnp.linspace(-1.0, 1.0, n)
k3 = jnp.linspace(-1.0, 1.0, n)
fm = jf.friction_plane_map(k1, k3, D=D, V0=V0, k2=0.0)
code = np.asarray(fm.code)
wedge = (code == jf.S_U) | (code == jf.U_S)
print(
    f"D = {D:.4g}, V0 = {V0:.6g}: S1 = 0 is k1 = -2D - 3 V0^2 k3 = {-2 * D:.4g} "
    f"{-3 * V0**2:+.4g} k3 (at k2 = 0)"
)
print(
    f"fraction of the window inside the wedge (cycles exist): {wedge.mean():.3f}; "
    f"of those with A2 < V0: {np.mean(np.asarray(fm.validity_code)[wedge] == jf.VALID):.3f}"
)

# the Taylor cubic of the exponential law (eq. 30), evaluated about w = 0
cub = jf.Cubic.from_exponential(osc.law)
kc = np.array([float(cub.k1), float(cub.k2), float(cub.k3)])
pl = fm.planes
print(
    f"Taylor cubic of the exponential law: k = {np.round(kc, 4).tolist()}, "
    f"S1 = {float(pl.S1(jnp.asarray(kc))):+.4g}, S2 = {float(pl.S2(jnp.asarray(kc))):+.4g}"
)

# %% Figure
fig, ax = plt.subplots(figsize=(7.2, 5.8), layout="constrained")
cmap = ListedColormap(["#cfe8cf", "#cfd8f0", "#f5e3c0", "#f3c9c9"])
ax.pcolormesh(np.asarray(k1), np.asarray(k3), code, cmap=cmap, vmin=-0.5, vmax=3.5, shading="auto")
ax.contourf(
    np.asarray(k1),
    np.asarray(k3),
    (np.asarray(fm.validity_code) >= jf.TOUCHES_STICK).astype(float),
    levels=[0.5, 1.5],
    hatches=["///"],
    colors="none",
)
cs = ax.contour(
    np.asarray(k1),
    np.asarray(k3),
    np.asarray(fm.S1),
    levels=np.arange(-1, 1.01, 0.25),
    colors="0.4",
    linewidths=0.5,
)
ax.clabel(cs, fontsize=6, fmt="%.2f")
ax.contour(np.asarray(k1), np.asarray(k3), np.asarray(fm.S1), levels=[0], colors="k", linewidths=2)
ax.axhline(0, color="k", lw=2, ls="--")
ax.plot([], [], "k-", lw=2, label="$S_1 = 0$ (Hopf border, eq. 48)")
ax.plot([], [], "k--", lw=2, label="$S_2 = 0$ ($K_3 = 0$, eq. 49)")
ax.plot([], [], "s", color="#cfd8f0", label="S/U: stable + unstable cycle")
ax.plot([], [], "s", color="#f5e3c0", label="U/S: unstable + stable cycle")
ax.text(0.5, 0.55, "S/x", fontsize=13, weight="bold")
ax.text(-0.75, -0.6, "U/x", fontsize=13, weight="bold")
ax.text(-0.9, 0.3, "U/S", fontsize=11, weight="bold")
ax.text(0.7, -0.45, "S/U", fontsize=11, weight="bold")
ax.set_xlabel("$k_1$")
ax.set_ylabel("$k_3$")
ax.set_title(
    "Fig. 17: section $k_2 = 0$; cycles only in the wedges between $S_1$ and $S_2$", fontsize=10
)
ax.legend(fontsize=7, loc="lower right")
_common.save(fig, opts, "fig17_friction_plane_section.png")
