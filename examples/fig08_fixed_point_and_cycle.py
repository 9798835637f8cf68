r"""Fig. 8 of the paper: (a) unstable fixed point, (b) stable fixed point and unstable cycle.

For the exponential law the slope of the amplitude equation at A = 0 is -D + gamma alpha / 2
(eq. 27). (a) Below the Hopf border (D = 0.03 < D* = 0.03654) it is positive: the steady
state is unstable and there is no valid cycle (eq. 22), every motion grows. (b) Above it
(D = 0.04) the steady state is stable and surrounded by an unstable limit cycle of amplitude
A2 (eqs. 21, 26): a subcritical Hopf bifurcation. Top: A' = g(A) with the direction of the
amplitude flow; bottom: trajectories of the exact (Filippov) system from `jf.simulate` in the
shifted coordinates z = xi - xi_S, with the averaged cycle z^2 + z'^2 = A2^2 dashed.

Run: `python examples/fig08_fixed_point_and_cycle.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)

cases = {"(a) D = 0.03": 0.03, "(b) D = 0.04": 0.04}
t1 = 150.0 if opts.quick else 400.0
ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
fig, axes = plt.subplots(
    2, 2, figsize=(10, 8), layout="constrained", gridspec_kw={"height_ratios": [1, 1.6]}
)
th = np.linspace(0, 2 * np.pi, 300)

# %%
for col, (title, D) in enumerate(cases.items()):
    osc = jf.BeltOscillator.paper_example(D=D)
    V0, xs = float(osc.V0), float(osc.steady_state())
    av = jf.averaging(osc, amplitude_range=(1e-6 * V0, 0.999 * V0))
    cycles = [c for c in av.cycles if bool(c.valid)]
    print(
        f"{title}: g'(0) = {float(av.slope_at_zero):+.6g} "
        f"({'stable' if bool(av.steady_state_stable) else 'unstable'} steady state), "
        f"valid cycles: {[round(float(c.amplitude), 6) for c in cycles]}"
    )

    # top: amplitude growth with flow arrows on the A axis
    ax = axes[0, col]
    A = jnp.linspace(0.0, V0, 300)
    g = np.asarray(av.rate(A))
    ax.plot(A, g, "k", lw=1.5)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.plot(0, 0, "o", color="k", mfc="k" if bool(av.steady_state_stable) else "white", ms=7)
    for c in cycles:
        ax.plot(float(c.amplitude), 0, "o", color="k", mfc="k" if bool(c.stable) else "white", ms=7)
    stops = np.r_[0.0, [float(c.amplitude) for c in cycles], V0]
    for a, b in zip(stops[:-1], stops[1:]):
        m = 0.5 * (a + b)
        sgn = np.sign(float(av.rate(jnp.asarray(m))))
        ax.annotate(
            "",
            xy=(m + 0.08 * sgn * (b - a), 0),
            xytext=(m - 0.08 * sgn * (b - a), 0),
            arrowprops=dict(arrowstyle="-|>", color="tab:blue", lw=1.5),
        )
    ax.set_xlabel("$A$")
    ax.set_ylabel("$A'$")
    ax.set_title(f"{title}: amplitude growth")

    # bottom: simulated trajectories in shifted coordinates
    ax = axes[1, col]
    if cycles:
        A2 = float(cycles[0].amplitude)
        starts = [0.75 * A2, 1.25 * A2]
        ax.plot(
            A2 * np.sin(th),
            A2 * np.cos(th),
            "k--",
            lw=1.2,
            label=f"averaged unstable cycle $A_2$ = {A2:.4f}",
        )
    else:
        starts = [0.1, 0.35]
    y0 = jnp.array([[xs + a, 0.0] for a in starts])
    sol = jf.simulate(osc, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))
    ys, modes = np.asarray(sol.ys), np.asarray(sol.modes)
    for k, a in enumerate(starts):
        z, v = ys[k, :, 0] - xs, ys[k, :, 1]
        fate = "sticks" if np.isfinite(float(sol.first_stick_time[k])) else "no stick"
        ax.plot(z, v, lw=0.35, label=f"start $z_0$ = {a:.3f} ({fate})")
        stick = modes[k] == jf.STICK
        ax.plot(np.where(stick, z, np.nan), np.where(stick, v, np.nan), color="tab:red", lw=3)
        print(
            f"  start z0 = {a:.4f}: first stick at tau = {float(sol.first_stick_time[k]):.4g}, "
            f"final |z| = {float(np.hypot(z[-1], v[-1])):.4g}"
        )
    ax.axhline(V0, color="k", ls=":", lw=1.0, label=r"stick line $\xi' = V_0$")
    ax.plot(0, 0, "k+", ms=10, mew=1.5)
    ax.set_aspect("equal")
    ax.set_xlabel(r"$z = \xi - \xi_S$")
    ax.set_ylabel(r"$z'$")
    ax.set_title(f"{title}: exact integration (stick red)")
    ax.legend(fontsize=7, loc="lower left", framealpha=0.95)

_common.save(fig, opts, "fig08_fixed_point_and_cycle.png")
