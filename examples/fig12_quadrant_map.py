r"""Fig. 12 of the paper: the (K1, K3) plane of the cubic analysis, coded U/S/x.

For the cubic law mu = mu0 + k1 w + k2 w^2 + k3 w^3 (eq. 29) the standard form
z'' + z = -K1 z' - K2 z'^2 - K3 z'^3 (eq. 33) averages to A' = -K1 A/2 - 3 K3 A^3/8 (eq. 34).
A1 = 0 is stable iff K1 > 0 (eq. 41); a cycle A2 = sqrt(-4 K1 / (3 K3)) exists iff
K1 K3 < 0 (eqs. 36-38) and is stable iff K1 < 0. The quadrants are coded by
(steady-state stability / cycle): S/x, S/U, U/S, U/x (U unstable, S stable, x no cycle).
The cycle stays in sliding only while A2 < V0 (eq. 44): the border B1,
K3 = -4 K1 / (3 V0^2) (eqs. 45-46); jaxfric's harmonic estimate of the stick-slip cycle radius R
gives B2, K3 = -4 K1 / (3 R^2). The map is `jf.quadrant_map`; the markers are the local K of
the paper's exponential law at D = 0.04 (`jf.cubic_coefficients`) and of a Popp-Stelter law
(eq. 31).

Run: `python examples/fig12_quadrant_map.py [--quick] [--out DIR]`.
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
V0 = float(osc.V0)
R = float(jf.stick_slip_radius(osc))
n = 101 if opts.quick else 401
K1 = jnp.linspace(-0.2, 0.2, n)
K3 = jnp.linspace(-1.0, 1.0, n)
qm = jf.quadrant_map(K1, K3, V0=V0, stick_slip_radius=R)

# %% Two laws placed in the plane
ps = jf.BeltOscillator(D=0.07, V0=V0, law=jf.PoppStelter(mu0=0.4, dmu=0.15, vm=1.0))
points = {"exponential law, D = 0.04": osc, "Popp-Stelter law, D = 0.07": ps}
code = np.asarray(qm.code)
for (name, o), mk in zip(points.items(), ("o", "s")):
    K = jf.cubic_coefficients(o)
    k1, k3 = float(K.K1), float(K.K3)
    q = jf.quadrant_map(
        jnp.array([k1]),
        jnp.array([k3]),
        V0=float(o.V0),
        stick_slip_radius=float(jf.stick_slip_radius(o)),
    )
    lab = jf.QUADRANT.message_of(int(q.code[0, 0])).split(":")[0]
    print(
        f"{name}: K1 = {k1:.5g}, K2 = {float(K.K2):.5g}, K3 = {k3:.5g} -> {lab}, "
        f"A2 = {float(q.amplitude[0, 0]):.5g} (validity code {int(q.validity_code[0, 0])})"
    )
fracs = {
    jf.QUADRANT.message_of(c).split(":")[0]: float(np.mean(code == c))
    for c in (jf.S_X, jf.S_U, jf.U_S, jf.U_X)
}
print("area fractions of the window:", {k: round(v, 3) for k, v in fracs.items()})
print(f"V0 = {V0:.6g} (B1), stick-slip radius R = {R:.6g} (B2)")

# %% Figure
fig, ax = plt.subplots(figsize=(7.2, 5.6), layout="constrained")
cmap = ListedColormap(["#cfe8cf", "#cfd8f0", "#f5e3c0", "#f3c9c9"])
ax.pcolormesh(np.asarray(K1), np.asarray(K3), code, cmap=cmap, vmin=-0.5, vmax=3.5, shading="auto")
vc = np.asarray(qm.validity_code)
ax.contourf(
    np.asarray(K1),
    np.asarray(K3),
    (vc >= jf.TOUCHES_STICK).astype(float),
    levels=[0.5, 1.5],
    hatches=["///"],
    colors="none",
)
kk = np.linspace(-0.2, 0.2, 50)
for K1s in (kk[kk >= 0], kk[kk <= 0]):
    ax.plot(K1s, np.asarray(qm.border_B1(K1s)), "k-", lw=1.3)
    ax.plot(K1s, np.asarray(qm.border_B2(K1s)), "k--", lw=1.0)
ax.plot([], [], "k-", label=r"B1: $A_2 = V_0$ (eqs. 45-46)")
ax.plot([], [], "k--", label=r"B2: $A_2 = R$ (stick-slip radius)")
ax.axhline(0, color="k", lw=0.6)
ax.axvline(0, color="k", lw=0.6)
for c, (x, y) in {
    jf.S_X: (0.12, 0.6),
    jf.S_U: (0.06, -0.75),
    jf.U_S: (-0.06, 0.7),
    jf.U_X: (-0.12, -0.6),
}.items():
    ax.text(x, y, jf.QUADRANT.message_of(c).split(":")[0], fontsize=14, ha="center", weight="bold")
for (name, o), mk in zip(points.items(), ("o", "s")):
    K = jf.cubic_coefficients(o)
    ax.plot(float(K.K1), float(K.K3), mk, color="gold", mec="k", ms=8, label=name)
ax.set_xlim(-0.2, 0.2)
ax.set_ylim(-1, 1)
ax.set_xlabel("$K_1$ (extended damping $2D + \\mu'(V_0)$)")
ax.set_ylabel(r"$K_3$")
ax.set_title("Fig. 12: steady-state stability / cycle (hatched: cycle beyond B1)")
ax.legend(fontsize=8, loc="lower left")
_common.save(fig, opts, "fig12_quadrant_map.png")
