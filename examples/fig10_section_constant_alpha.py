r"""Fig. 10 of the paper: a section of Fig. 9 at constant alpha (H1), D varied.

Along the line alpha = 3.6 (the paper's example, section 3.3) the averaged analysis gives the
sequence of phase portraits: for D < D* = gamma alpha / 2 (eq. 22) an unstable focus (no
valid cycle; motions grow into stick-slip); above D* a stable focus inside an unstable limit
cycle A2 (eq. 21) while A2 < V0 (eq. 23, cond. 3); beyond cond. 3 the cycle would cross the
stick line; for f = 2D - gamma alpha > 2 (cond. 1, eq. 28) the fixed point becomes a stable
node. Top: the averaged bifurcation diagram (`jf.averaged_bifurcation_diagram` of the averaging
module) with the portrait type as background, the numerically continued sliding cycle
(`jf.continue_cycles`, velocity amplitude) and the stick-slip cycle (`jf.stick_slip_branch`).
Bottom: one computed phase portrait (exact integrator) per type.

Run: `python examples/fig10_section_constant_alpha.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf
import jaxfric.plot as jp


opts = _common.options(__doc__)
# the averaged diagram (the lead may rename it; both spellings are tried)
averaged_diagram = jf.averaged_bifurcation_diagram

osc = jf.BeltOscillator.paper_example(D=0.04)
V0 = float(osc.V0)
n = 60 if opts.quick else 240
D_grid = jnp.linspace(0.0, 0.08, n)

# %% Averaged diagram, stick-slip branch, continued sliding cycle
with _common.Timer("averaged diagram"):
    bd = averaged_diagram(osc, "D", D_grid, method="closed")
with _common.Timer("stick-slip branch"):
    ssb = jf.stick_slip_branch(osc, "D", D_grid[:: 4 if opts.quick else 2])
branches = ()
if not opts.quick:  # shooting + continuation compiles for ~20 s: full mode only
    with _common.Timer("continue the sliding cycle"):
        branches = tuple(
            jf.continue_cycles(osc, "D", parameter_range=(0.0, 0.08), direction=d) for d in (-1, 1)
        )
D_star = float(jf.hopf_border(osc, "D"))
amps = np.asarray(bd.amplitudes)
valid = np.asarray(bd.valid)
Dg = np.asarray(D_grid)
beyond = (Dg > D_star) & ~(np.isfinite(amps[:, 0]) & valid[:, 0])
cond3 = float(Dg[np.argmax(beyond)]) if beyond.any() else float(Dg[-1])
print(f"Hopf border D* = {D_star:.6g}")
for b in branches:
    print(
        f"  continued sliding cycle: {b.stop_reason} at D = "
        f"{float(b.hopf if b.stop_reason == 'hopf' else b.grazing):.6g}"
    )
print(f"averaged cycle reaches A2 = V0 (cond. 3) near D = {cond3:.4g}")
D_node = float(D_star + 1.0)  # f = 2 D - gamma alpha = 2 (cond. 1)
print(f"cond. 1 (stable node from here on): D = 1 + D* = {D_node:.6g}")
for lab, D in zip(bd.portrait_labels()[:: n // 8], np.asarray(D_grid)[:: n // 8]):
    print(f"  D = {D:.4f}: {lab}")

# %% Figure
fig = plt.figure(figsize=(12, 7.5), layout="constrained")
gs = fig.add_gridspec(2, 4, height_ratios=[1.15, 1])
ax = fig.add_subplot(gs[0, :])
ax.axvspan(0, D_star, color="tab:red", alpha=0.08)
ax.axvspan(D_star, cond3, color="tab:blue", alpha=0.08)
ax.axvspan(cond3, Dg[-1], color="tab:green", alpha=0.08)
ax.text(0.002, 0.03, "unstable focus\n(stick-slip)", fontsize=8)
ax.text(D_star + 0.001, 0.03, "stable focus +\nunstable cycle", fontsize=8)
ax.text(
    cond3 + 0.002,
    0.03,
    "stable focus only: beyond cond. 3 the cycle\nhas met the stick-slip cycle",
    fontsize=8,
)
ax.plot(
    Dg,
    np.where(valid[:, 0], amps[:, 0], np.nan),
    "k--",
    lw=1.2,
    zorder=5,
    label="averaged unstable cycle $A_2$ (eq. 21)",
)
ax.plot(
    Dg,
    np.where(~valid[:, 0], amps[:, 0], np.nan),
    ":",
    color="0.4",
    lw=1.2,
    label="averaged $A_2 > V_0$ (invalid)",
)
for b, lab in zip(branches, ["sliding cycle by continuation (max $|\\xi'|$)", None]):
    ax.plot(
        np.asarray(b.parameter),
        np.asarray(b.velocity_amplitude),
        color="tab:orange",
        lw=2,
        label=lab,
    )
ex = np.asarray(ssb.cycles.exists)
ax.plot(
    np.asarray(ssb.parameter)[ex],
    np.asarray(ssb.cycles.amplitude)[ex],
    "s",
    color="tab:red",
    ms=3,
    label="stick-slip cycle (max $|\\xi'|$)",
)
ax.axhline(V0, color="k", lw=0.8)
ax.text(0.0005, V0 + 0.01, "$V_0$", fontsize=9)
ax.axvline(D_star, color="k", lw=1.0)
ax.set_xlim(Dg[0], Dg[-1])
ax.set_ylim(0, 0.75)
ax.set_xlabel("damping $D$")
ax.set_ylabel("cycle amplitude")
ax.set_title(
    rf"Fig. 10: section $\alpha$ = {float(osc.law.alpha):.3g} of Fig. 9 "
    f"(Hopf border D* = {D_star:.5f}; stable node beyond D = {D_node:.3f})"
)
ax.legend(fontsize=8, loc="upper right", ncol=2)

# %% One phase portrait per type (exact integration)
t1 = 100.0 if opts.quick else 300.0
ts = jnp.linspace(0.0, t1, int(t1 / 0.05) + 1)
for k, D in enumerate([0.03, 0.045, 0.07, 1.2]):
    o = osc.replace(D=D)
    xs = float(o.steady_state())
    y0 = jnp.array([[xs + 0.25, 0.0], [xs + 0.55, 0.0], [xs - 0.1, 0.3]])
    sol = jf.simulate(o, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts))
    a = fig.add_subplot(gs[1, k])
    jp.phase_portrait_figure(o, sol, ax=a, linewidth=0.4)
    kind = averaged_diagram(o, "D", jnp.array([D]), method="closed").portrait_labels()[0]
    a.set_title(f"D = {D}:\n{kind}", fontsize=9)
    a.legend().remove() if k else a.legend(fontsize=6, loc="lower left")
_common.save(fig, opts, "fig10_section_constant_alpha.png")
