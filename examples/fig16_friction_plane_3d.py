r"""Fig. 16 of the paper: the bifurcation plane S1 = 0 in the space of friction parameters.

The map k -> K of eq. (47) is linear and invertible, so the Hopf border K1 = 0 and the plane
K3 = 0 become planes S1(k) = 0 and S2(k) = 0 in the space of the (dimensionless) cubic
friction parameters k = (k1, k2, k3) (eqs. 48-49). In Hessian normal form S1(k) is the signed
distance from the plane: S1 > 0 (the side of the origin, for D > 0) means a stable steady
state ("above" S1, Fig. 16a), S1 < 0 an unstable one (Fig. 16b). The planes are
`jf.friction_planes` for the paper's V0 = 0.5556 and D = 0.04; the dots are random parameter
triples coloured by the sign of S1 and checked against the linear stability of the
oscillator built from them.

Run: `python examples/fig16_friction_plane_3d.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)
D, V0 = 0.04, 0.5556
planes = jf.friction_planes(D=D, V0=V0)
n1, c1 = np.asarray(planes.normal1), float(planes.offset1)
print(
    f"S1: n1 = {np.round(n1, 6).tolist()}, offset {c1:.6g} (distance of the origin "
    f"from the plane: {c1:.6g}); S2: n2 = {np.asarray(planes.normal2).tolist()}"
)

# %% Random friction parameters, classified by S1 and by linear stability
n = 200 if opts.quick else 600
k = np.asarray(jax.random.uniform(jax.random.key(0), (n, 3), minval=-1.0, maxval=1.0))
s1 = np.asarray(planes.S1(jnp.asarray(k)))


def linearly_stable(kk):
    law = jf.Cubic(mu0=2.0, k1=kk[0], k2=kk[1], k3=kk[2])
    return jf.BeltOscillator(D=D, V0=V0, law=law).linear_stability().stable


stable = np.asarray(jax.vmap(linearly_stable)(jnp.asarray(k)))
agree = np.mean((s1 > 0) == stable)
print(
    f"{n} random k in [-1, 1]^3: {np.mean(s1 > 0):.3f} above S1 (stable); sign(S1) agrees "
    f"with the linear stability of the oscillator for a fraction {agree:.4f}"
)
in_wedge = np.asarray(planes.S1(jnp.asarray(k)) * planes.S2(jnp.asarray(k))) < 0
print(f"fraction in the wedge S1 * S2 < 0 (limit cycles exist, eq. 38): {np.mean(in_wedge):.3f}")

# %% Figure: the plane k1 = -(2D + 2 V0 k2 + 3 V0^2 k3) and the plane k3 = 0
fig = plt.figure(figsize=(8, 6.5), layout="constrained")
ax = fig.add_subplot(projection="3d")
g = np.linspace(-1, 1, 15)
K2, K3 = np.meshgrid(g, g)
K1 = -(c1 + n1[1] * K2 + n1[2] * K3) / n1[0]
K1 = np.where(np.abs(K1) <= 1.6, K1, np.nan)
ax.plot_surface(K1, K2, K3, color="tab:blue", alpha=0.35, lw=0)
ax.plot_surface(
    *np.meshgrid(np.linspace(-1.6, 1.6, 2), g),
    np.zeros((15, 2)),
    color="tab:gray",
    alpha=0.15,
    lw=0,
)
ax.scatter(
    k[s1 > 0, 0],
    k[s1 > 0, 1],
    k[s1 > 0, 2],
    s=4,
    color="tab:green",
    label=r"$S_1(k) > 0$: stable steady state",
)
ax.scatter(
    k[s1 <= 0, 0],
    k[s1 <= 0, 1],
    k[s1 <= 0, 2],
    s=4,
    color="tab:red",
    label=r"$S_1(k) < 0$: unstable",
)
ax.plot([], [], "s", color="tab:blue", alpha=0.5, label="$S_1 = 0$ (Hopf border $K_1 = 0$)")
ax.plot([], [], "s", color="tab:gray", alpha=0.4, label="$S_2 = 0$ ($K_3 = 0$)")
ax.set_xlabel("$k_1$")
ax.set_ylabel("$k_2$")
ax.set_zlabel("$k_3$")
ax.set_xlim(-1.6, 1.6)
ax.view_init(elev=18, azim=-60)
ax.set_title(f"Fig. 16: bifurcation plane $S_1$ in $(k_1, k_2, k_3)$, D = {D}, $V_0$ = {V0}")
ax.legend(fontsize=8, loc="upper left")
_common.save(fig, opts, "fig16_friction_plane_3d.png")
