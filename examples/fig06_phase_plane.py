r"""Fig. 6 of the paper: the phase plane at D = 0, the sliding region S0 and trajectories.

The paper's Fig. 6 sketches the phase plane of the shifted coordinate z = xi - xi_S: the
averaging ansatz (eqs. 12-13) holds in the circle S0 of radius r = V0 about the steady state,
which touches the stick line xi' = V0 (eq. 23, cond. 3). Here it is computed: the paper's
example (exponential law, section 3.3) at D = 0, where steady sliding is unstable
(f = 2D - gamma*alpha < 0, eq. 22), integrated with the exact (Filippov) integrator
`jf.simulate`. Trajectories started inside S0 spiral outwards almost circularly (weakly
non-linear), leave S0 and end on the stick-slip cycle (stick phases marked red).

Run: `python examples/fig06_phase_plane.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf
import jaxfric.plot as jp


opts = _common.options(__doc__)

# %% The paper's example at D = 0
osc = jf.BeltOscillator.paper_example(D=0.0)
xs = float(osc.steady_state())
V0 = float(osc.V0)
st = osc.linear_stability()
av = jf.averaging(osc)
print(f"D = 0: xi_S = {xs:.6g}, V0 = {V0:.6g} (radius of S0)")
print(
    f"  extended damping 2D + mu'(V0) = {float(st.extended_damping):.6g} "
    f"({'stable' if bool(st.stable) else 'unstable'}), g'(0) = {float(av.slope_at_zero):.6g}, "
    f"averaged cycles: {len(av.cycles)}"
)

# %% Trajectories from inside S0 (exact switch)
t1 = 60.0 if opts.quick else 160.0
ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
amps = [0.1, 0.25] if opts.quick else [0.05, 0.15, 0.3, 0.45]
y0 = jnp.array([[xs + a, 0.0] for a in amps])
with _common.Timer("simulate"):
    sol = jf.simulate(osc, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))
print(
    f"  results {jf.RESULTS.name_of(sol.result)}, first stick times "
    f"{np.round(np.asarray(sol.first_stick_time), 3).tolist()}"
)

# %% Figure
fig, ax = plt.subplots(figsize=(6.4, 5.2), layout="constrained")
jp.phase_portrait_figure(osc, sol, ax=ax, linewidth=0.7)
th = np.linspace(0, 2 * np.pi, 400)
ax.fill(xs + V0 * np.sin(th), V0 * np.cos(th), color="tab:green", alpha=0.12, lw=0)
ax.plot(
    xs + V0 * np.sin(th),
    V0 * np.cos(th),
    "--",
    color="tab:green",
    lw=1.2,
    label=r"$S_0$: $|z| < V_0$ (eq. 23)",
)
ax.set_aspect("equal")
ax.set_title(r"Fig. 6: phase plane at $D = 0$ (exact integration), sliding region $S_0$")
ax.legend(loc="lower left", fontsize=8)
_common.save(fig, opts, "fig06_phase_plane.png")
