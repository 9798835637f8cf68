r"""Fig. 13 of the paper: amplitude growth of the cubic law in the four quadrants of (K1, K3).

A' = -K1 A / 2 - 3 K3 A^3 / 8 (eq. 34): K1 gives the slope at A = 0 (eq. 41), K3 the curvature
(eq. 42). For each sign combination a cubic friction law mu = mu0 + k1 w + k2 w^2 + k3 w^3
(eq. 29) is built from K = (K1, 0, K3) by inverting the linear map of eq. (47)
(`jf.k_from_K`); the curves are `jf.amplitude_rate` (closed form = quadrature for this law).
The dots are the growth per revolution of the exact sliding flow from the return map,
(P(A) - A) / T (`jf.return_map`), which first-order averaging approximates.

Run: `python examples/fig13_cubic_amplitude_growth.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)
D, V0, mu0 = 0.05, 0.5556, 0.4
K1m, K3m = 0.05, 0.3
A = jnp.linspace(0.0, V0, 200)
A_rm = jnp.linspace(0.05, 0.9 * V0, 6 if opts.quick else 16)
fig, axes = plt.subplots(2, 2, figsize=(9.5, 7), layout="constrained", sharex=True)

# %% One cubic law per quadrant
quadrants = {(-1, +1): (0, 0), (+1, +1): (0, 1), (-1, -1): (1, 0), (+1, -1): (1, 1)}
for (s1, s3), (r, c) in quadrants.items():
    K = jnp.array([s1 * K1m, 0.0, s3 * K3m])
    k1, k2, k3 = (float(x) for x in jf.k_from_K(K, D=D, V0=V0))
    osc = jf.BeltOscillator(D=D, V0=V0, law=jf.Cubic(mu0=mu0, k1=k1, k2=k2, k3=k3))
    Kc = jf.cubic_coefficients(osc)  # round trip: K from the law
    code = int(
        jf.quadrant_map(jnp.array([float(Kc.K1)]), jnp.array([float(Kc.K3)]), V0=V0).code[0, 0]
    )
    lab = jf.QUADRANT.message_of(code).split(":")[0]
    av = jf.averaging(osc, amplitude_range=(1e-4, 0.999 * V0))
    g = jf.amplitude_rate(osc, A, method="closed")
    gq = jf.amplitude_rate(osc, A, method="quadrature")
    rm = jf.return_map(osc, A_rm)
    growth = (np.asarray(rm.image) - np.asarray(A_rm)) / np.asarray(rm.period)
    ok = np.asarray(rm.valid)
    print(
        f"{lab}: K1 = {float(Kc.K1):+.4g}, K3 = {float(Kc.K3):+.4g} (k = {k1:.4g}, {k2:.4g}, "
        f"{k3:.4g}); hopf type {av.hopf_type}; cycles "
        f"{[(round(float(cy.amplitude), 5), 'stable' if bool(cy.stable) else 'unstable') for cy in av.cycles]}; "
        f"max |closed - quadrature| = {float(jnp.max(jnp.abs(g - gq))):.1e}"
    )
    ax = axes[r, c]
    ax.plot(A, g, "k", lw=1.6, label="averaged, eq. (34)")
    ax.plot(
        np.asarray(A_rm)[ok],
        growth[ok],
        "o",
        color="tab:orange",
        ms=4,
        label="exact flow: $(P(A) - A)/T$",
    )
    ax.axhline(0, color="0.5", lw=0.6)
    ax.axvline(V0, color="0.3", ls="--", lw=1)
    ax.plot(0, 0, "o", color="k", mfc="k" if bool(av.steady_state_stable) else "white", ms=7)
    for cy in av.cycles:
        ax.plot(
            float(cy.amplitude),
            0,
            "o",
            color="tab:blue",
            mfc="tab:blue" if bool(cy.stable) else "white",
            ms=8,
        )
    ax.set_title(f"{lab}:  $K_1 {'>' if s1 > 0 else '<'} 0$, $K_3 {'>' if s3 > 0 else '<'} 0$")
    ax.set_ylabel("$A'$")
    if r == 1:
        ax.set_xlabel("amplitude $A$ (dashed: $V_0$)")
axes[0, 0].legend(fontsize=8, loc="best")
fig.suptitle("Fig. 13: cubic law, amplitude growth per quadrant (filled: stable, open: unstable)")
_common.save(fig, opts, "fig13_cubic_amplitude_growth.png")
