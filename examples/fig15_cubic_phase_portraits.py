r"""Fig. 15 of the paper: phase portraits of the cubic law in the quadrants of (K1, K3).

The paper's Fig. 15 sketches the global phase portrait for each quadrant of Fig. 12, with the
borders B1 (the cycle A2 reaches the stick line, eqs. 44-46) and B2. Here they are computed:
for each quadrant the cubic law of Fig. 13 (built with `jf.k_from_K`, eq. 47) is integrated
with the exact (Filippov) integrator from several initial states; the averaged cycle A2
(eq. 36, from `jf.averaging`) is dashed and the sliding region |z| < V0 (S0, eq. 35) dotted.
S/x: everything slides to rest; S/U: rest inside an unstable cycle, outside it stick-slip;
U/S: motions settle on the stable cycle; U/x: everything grows into stick-slip.

Run: `python examples/fig15_cubic_phase_portraits.py [--quick] [--out DIR]`.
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
t1 = 120.0 if opts.quick else 300.0
ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
th = np.linspace(0, 2 * np.pi, 300)
fig, axes = plt.subplots(2, 2, figsize=(9.5, 9), layout="constrained", sharex=True, sharey=True)

# %%
quadrants = {(-1, +1): (0, 0), (+1, +1): (0, 1), (-1, -1): (1, 0), (+1, -1): (1, 1)}
for (s1, s3), (r, c) in quadrants.items():
    K = jnp.array([s1 * K1m, 0.0, s3 * K3m])
    k1, k2, k3 = (float(x) for x in jf.k_from_K(K, D=D, V0=V0))
    osc = jf.BeltOscillator(D=D, V0=V0, law=jf.Cubic(mu0=mu0, k1=k1, k2=k2, k3=k3))
    xs = float(osc.steady_state())
    Kc = jf.cubic_coefficients(osc)
    code = int(
        jf.quadrant_map(jnp.array([float(Kc.K1)]), jnp.array([float(Kc.K3)]), V0=V0).code[0, 0]
    )
    lab = jf.QUADRANT.message_of(code).split(":")[0]
    av = jf.averaging(osc, amplitude_range=(1e-4, 0.999 * V0))
    starts = [0.1, 0.35, 0.52]
    y0 = jnp.array([[xs + a, 0.0] for a in starts])
    sol = jf.simulate(osc, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))
    ys, modes = np.asarray(sol.ys), np.asarray(sol.modes)
    ax = axes[r, c]
    fates = []
    for k, a in enumerate(starts):
        z, v = ys[k, :, 0] - xs, ys[k, :, 1]
        ax.plot(z, v, lw=0.45)
        ax.plot(z[0], v[0], "o", ms=3, color=ax.lines[-1].get_color())
        stick = modes[k] == jf.STICK
        ax.plot(np.where(stick, z, np.nan), v, color="tab:red", lw=3)
        r_end = float(np.hypot(z[-1], v[-1]))
        fates.append("stick-slip" if int(sol.n_sticks[k]) > 0 else f"|z| -> {r_end:.3f}")
    for cy in av.cycles:
        A2 = float(cy.amplitude)
        ax.plot(
            A2 * np.sin(th),
            A2 * np.cos(th),
            "k--",
            lw=1.3,
            label=f"averaged {'stable' if bool(cy.stable) else 'unstable'} cycle $A_2$ = {A2:.3f}",
        )
    ax.plot(
        V0 * np.sin(th),
        V0 * np.cos(th),
        ":",
        color="tab:green",
        lw=1.2,
        label=r"$S_0$: $|z| = V_0$",
    )
    ax.axhline(V0, color="k", ls=":", lw=0.8)
    ax.plot(0, 0, "k+", ms=9, mew=1.5)
    ax.set_aspect("equal")
    ax.set_title(f"{lab}: $K_1$ = {float(Kc.K1):+.2f}, $K_3$ = {float(Kc.K3):+.2f}")
    ax.legend(fontsize=7, loc="lower left")
    print(
        f"{lab}: starts z0 = {starts} -> {fates}; averaged cycles "
        f"{[round(float(cy.amplitude), 5) for cy in av.cycles]}"
    )
for ax in axes[1]:
    ax.set_xlabel(r"$z = \xi - \xi_S$")
for ax in axes[:, 0]:
    ax.set_ylabel("$z'$")
fig.suptitle("Fig. 15: cubic law, phase portraits per quadrant (exact integration, stick red)")
_common.save(fig, opts, "fig15_cubic_phase_portraits.png")
