r"""Fig. 11 of the paper: simulated phase portraits at D = 0.03 and D = 0.04.

The paper's example (section 3.3: N = 9000 N, m = 1 kg, omega0 = 5000 rad/s, v0 = 1 m/s,
exponential law mu_inf = 0.25, dmu = 0.15, a = 2 s/m) integrated with jaxfric's exact
(Filippov) integrator `jf.simulate` instead of the paper's ode45; stick phases are marked red.
(a) D = 0.03, below the Hopf border D* = 0.03654 (eq. 22): the steady state is unstable and
the motion ends on the stick-slip cycle. (b) D = 0.04: the steady state is stable and is
surrounded by an unstable sliding limit cycle (found by shooting, `jf.find_limit_cycles`,
drawn dashed); motions started inside it decay, motions outside grow into stick-slip.
Axes are in physical units (x in mm, x' in m/s), as in the paper.

Run: `python examples/fig11_phase_portraits.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)
t1 = 150.0 if opts.quick else 400.0
ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.8), layout="constrained")

# %%
for ax, D, tag in ((axes[0], 0.03, "(a)"), (axes[1], 0.04, "(b)")):
    osc = jf.BeltOscillator.paper_example(D=D)
    xs, V0 = float(osc.steady_state()), float(osc.V0)
    st = osc.linear_stability()
    print(
        f"{tag} D = {D}: xi_S = {xs:.6g} (x_S = {1e3 * float(osc.to_physical_state(jnp.array([xs, 0.0]))[0]):.5g} mm), "
        f"extended damping {float(st.extended_damping):+.5g} ({'stable' if bool(st.stable) else 'unstable'})"
    )
    cycles = jf.find_limit_cycles(osc, amplitude_range=(0.01, 0.9 * V0), n=24)
    ss = jf.stick_slip_cycle(osc)
    for c in cycles:
        print(
            f"  sliding cycle: section amplitude {float(c.section_amplitude):.6g}, period "
            f"{float(c.period):.6g}, multiplier {float(c.multiplier):.6g} "
            f"({'stable' if bool(c.stable) else 'unstable'})"
        )
    print(
        f"  stick-slip cycle: exists = {bool(ss.exists)}, period {float(ss.period):.6g}, "
        f"stick time {float(ss.stick_time):.4g}"
    )
    if cycles:
        A = float(cycles[0].section_amplitude)
        starts = [0.6 * A, 1.4 * A]
    else:
        starts = [0.2]
    y0 = jnp.array([[xs + a, 0.0] for a in starts])
    sol = jf.simulate(osc, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))
    phys = np.asarray(sol.physical_ys(osc))  # (x [m], x' [m/s])
    modes = np.asarray(sol.modes)
    for k, a in enumerate(starts):
        x, v = 1e3 * phys[k, :, 0], phys[k, :, 1]
        ax.plot(x, v, lw=0.4, label=f"start $\\xi - \\xi_S$ = {a:.3f}")
        stick = modes[k] == jf.STICK
        ax.plot(
            np.where(stick, x, np.nan),
            v,
            color="tab:red",
            lw=3,
            label="stick" if k == 0 and stick.any() else None,
        )
    if cycles:  # one period of the unstable cycle, from its state on the section
        c = cycles[0]
        tc = jnp.linspace(0.0, float(c.period), 400)
        sc = jf.simulate(osc, c.section_state, float(c.period), dt=0.005, saveat=jf.SaveAt(ts=tc))
        pc = np.asarray(sc.physical_ys(osc))
        ax.plot(1e3 * pc[:, 0], pc[:, 1], "k--", lw=1.5, label="unstable cycle (shooting)")
    if bool(ss.exists):  # one period of the stick-slip cycle, from the common stick-exit state
        te = jnp.linspace(0.0, float(ss.period), 400)
        se = jf.simulate(
            osc, osc.stick_exit_state(), float(ss.period), dt=0.005, saveat=jf.SaveAt(ts=te)
        )
        pe = np.asarray(se.physical_ys(osc))
        ax.plot(1e3 * pe[:, 0], pe[:, 1], color="tab:red", lw=1.2, label="stick-slip cycle")
    xS = np.asarray(osc.to_physical_state(jnp.array([xs, 0.0])))
    ax.plot(1e3 * xS[0], 0, "k+", ms=10, mew=1.5, label="steady state")
    ax.axhline(float(osc.scales.v0), color="k", ls=":", lw=1, label="belt speed $v_0$")
    ax.set_xlabel("$x$ [mm]")
    ax.set_ylabel(r"$\dot x$ [m/s]")
    ax.set_title(f"Fig. 11{tag}: D = {D}")
    ax.legend(fontsize=7, loc="lower left")
_common.save(fig, opts, "fig11_phase_portraits.png")
