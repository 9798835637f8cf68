r"""Fig. 7 of the paper: amplitude growth A' = g(A) for the exponential law.

First-order averaging (eqs. 15-18) gives the amplitude equation
A' = -D A + gamma * sum_k alpha^(2k-1) <C^2k> A^(2k-1) / ((2k-1)! 2 pi), which sums to
A' = -D A + gamma I1(alpha A). Its slope at A = 0 is -D + gamma alpha / 2 (eq. 27): below the
Hopf border D* = gamma alpha / 2 (eq. 22) the steady state A1 = 0 is unstable and there is no
valid cycle; above it A1 = 0 is stable and surrounded by an unstable limit cycle A2 (eq. 21),
valid while A2 < V0 (eq. 23). This script evaluates g for the paper's example (section 3.3)
at D below, at and above the border, by the closed form, the paper's series (eq. 18, three
terms) and quadrature, and marks the stationary amplitudes found by `jf.averaging`.

Run: `python examples/fig07_amplitude_growth.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt

import jaxfric as jf


opts = _common.options(__doc__)

# %% The border and the amplitude equation at several D
osc = jf.BeltOscillator.paper_example(D=0.04)
V0 = float(osc.V0)
D_star = float(jf.hopf_border(osc, "D"))
print(f"Hopf border D* = gamma alpha / 2 = {D_star:.6g} (paper: 0.03654)")
D_values = [0.03, D_star, 0.04, 0.05]
A = jnp.linspace(0.0, 1.05 * V0, 120 if opts.quick else 400)

fig, ax = plt.subplots(figsize=(6.6, 4.6), layout="constrained")
colors = ["tab:red", "k", "tab:blue", "tab:purple"]
for D, color in zip(D_values, colors):
    o = osc.replace(D=D)
    av = jf.averaging(o, amplitude_range=(1e-6 * V0, 0.999 * V0))
    g_closed = jf.amplitude_rate(o, A, method="closed")
    g_series = jf.amplitude_rate(o, A, method="series", n_terms=3)
    g_quad = jf.amplitude_rate(o, A, method="quadrature")
    err = float(jnp.max(jnp.where(A <= V0, jnp.abs(g_closed - g_quad), 0.0)))
    label = f"D = {D:.4g}" + (" (border)" if D == D_star else "")
    ax.plot(A, g_closed, color=color, lw=1.5, label=label)
    ax.plot(A, g_series, ":", color=color, lw=1.0)
    line = f"D = {D:.5g}: g'(0) = {float(av.slope_at_zero):+.5g}"
    for c in av.cycles if D != D_star else ():  # at the border itself A = 0 is a double root
        a2 = float(c.amplitude)
        ax.plot(a2, 0.0, "o", mfc="white" if not bool(c.stable) else color, mec=color, ms=7)
        kind = "stable" if bool(c.stable) else "unstable"
        line += f", cycle A2 = {a2:.5g} ({kind}, {jf.CYCLE_VALIDITY.name_of(c.validity)})"
    print(line + f"; max |closed - quadrature| on A <= V0: {err:.1e}")
ax.plot(0, 0, "ko", ms=5)
ax.axhline(0.0, color="0.5", lw=0.6)
ax.axvline(V0, color="0.3", ls="--", lw=1.0)
ax.text(V0, ax.get_ylim()[1] * 0.9, r" $A = V_0$ (eq. 23)", fontsize=8, va="top")
ax.plot([], [], "k:", lw=1.0, label="series eq. (18), 3 terms")
ax.plot([], [], "o", mfc="white", mec="k", label="unstable cycle $A_2$")
ax.set_xlabel("amplitude $A$")
ax.set_ylabel(r"$A' = g(A) = -DA + \gamma I_1(\alpha A)$")
ax.set_title("Fig. 7: amplitude growth, exponential law (paper example)")
ax.legend(fontsize=8, loc="upper left")
_common.save(fig, opts, "fig07_amplitude_growth.png")
