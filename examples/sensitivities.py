r"""Use case: exact parameter sensitivities by automatic differentiation, checked by finite differences.

Three kinds of derivative for the paper's example (section 3.3, exponential law eq. 2):

1. The Hopf border $D^* = -\mu'(V_0)/2$ (eqs. 9, 22; $D^* = 0.03654$) differentiated with
   respect to $V_0$ and the law's parameters by `jf.sensitivities` (`jax.grad`).
2. The averaged cycle amplitude $A_2$ at D = 0.04 (the unstable cycle of Fig. 11b, a root of
   the amplitude equation $A' = g(A)$, eqs. 15-18) differentiated with respect to every
   parameter by `jf.sensitivities` (implicit function theorem through the root find). The
   derivative with respect to the friction slope $\mu'(V_0)$ is checked by the identity
   $dA_2/d\mu' = \tfrac12\,dA_2/dD$ ($\mu'$ enters $g$ only through $K_1 = 2D + \mu'$, eq. 8),
   that of $D^*$ by the closed form $-1/2$.
3. Functionals of a simulated stick-slip motion at D = 0.03 (exact Filippov switch,
   `jf.simulate`): the time-averaged energy $\bar E = \langle (\xi'^2 + (\xi - \xi_S)^2)/2
   \rangle$ and the position $\xi(t_1)$, differentiated with respect to $D$ and $\alpha$ through
   the integrator (event times included). Quick mode uses forward mode (`jax.jvp` with
   `kind="lax"`, cheap to compile); full mode adds reverse mode (`jax.jacrev`, i.e. `jax.grad`
   of each functional, through the default checkpointed loop).

Every derivative is printed next to a central finite difference. The figure shows the
elasticities $(q/f)\,\partial f/\partial q$ (relative sensitivities, comparable across
parameters) as bars, the finite differences as black markers.

Run: `python examples/sensitivities.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)


def strong(osc):
    """The same oscillator with every parameter a strongly typed float64 array (and no physical
    scales), so that perturbed copies share one compiled function."""
    names = ("D", "V0", *osc.law.parameter_names)
    return osc.replace(**{q: jnp.asarray(float(osc.parameter(q))) for q in names})


def central(fun, x, rel=1e-6):
    """Central finite difference of a scalar function of a scalar."""
    h = rel * max(abs(x), 1e-2)
    return (fun(jnp.asarray(x + h)) - fun(jnp.asarray(x - h))) / (2 * h)


def row(label, ad, fd):
    rel = abs(ad - fd) / max(abs(fd), 1e-12)
    print(f"  {label:<24} {ad:>+15.8g} {fd:>+15.8g}   {rel:.1e}")
    return rel


LABELS = {
    "D": "$D$",
    "V0": "$V_0$",
    "mu_inf": r"$\mu_\infty$",
    "dmu": r"$\Delta\mu$",
    "alpha": r"$\alpha$",
    "slope": r"$\mu'(V_0)$",
}
header = f"  {'derivative':<24} {'autodiff':>15} {'central FD':>15}   rel. diff"

# %% 1-2. Averaging: Hopf border and cycle amplitude (jf.sensitivities)
osc = strong(jf.BeltOscillator.paper_example(D=0.04))
with _common.Timer("jf.sensitivities"):
    s = jf.sensitivities(osc)
Dstar, A2 = float(s.hopf_border), float(s.cycle_amplitude)
slope = float(osc.friction_slope())
print(f"Hopf border D* = {Dstar:.6g}; averaged cycle amplitude A2 = {A2:.6g} at D = 0.04")
print(header)
bars = {}  # panel -> list of (label, elasticity by autodiff, elasticity by FD)
worst = 0.0
with _common.Timer("finite differences (averaging)"):
    panel = bars.setdefault("Hopf border $D^*$ (eq. 22)", [])
    for q in ("V0", "mu_inf", "dmu", "alpha"):
        x = float(osc.parameter(q))
        ad = float(s.d_hopf_border[q])
        fd = float(central(lambda p: jf.hopf_border(osc.replace(**{q: p}), "D"), x))
        worst = max(worst, row(f"dD*/d{q}", ad, fd) if abs(fd) > 1e-12 else 0.0)
        panel.append((q, x / Dstar * ad, x / Dstar * fd))
    ad = float(s.d_hopf_border["friction_slope"])
    worst = max(worst, row("dD*/dmu'(V0) [FD: -1/2]", ad, -0.5))
    panel.append(("slope", slope / Dstar * ad, slope / Dstar * -0.5))

    panel = bars.setdefault("cycle amplitude $A_2$ (D = 0.04)", [])
    fds = {}
    for q in ("D", "V0", "mu_inf", "dmu", "alpha"):
        x = float(osc.parameter(q))
        ad = float(s.d_cycle_amplitude[q])
        fds[q] = fd = float(central(lambda p: jf.cycle_amplitude(osc.replace(**{q: p}), A2), x))
        worst = max(worst, row(f"dA2/d{q}", ad, fd) if abs(fd) > 1e-9 else 0.0)
        panel.append((q, x / A2 * ad, x / A2 * fd))
    ad = float(s.d_cycle_amplitude["friction_slope"])
    worst = max(worst, row("dA2/dmu'(V0) [FD: dD/2]", ad, fds["D"] / 2))
    panel.append(("slope", slope / A2 * ad, slope / A2 * fds["D"] / 2))

# %% 3. A simulated stick-slip motion: derivatives through the exact integrator
sim_osc = strong(jf.BeltOscillator.paper_example(D=0.03))
# start in forward slip, 0.05 beyond the stick exit state (a start exactly on the stick
# boundary is a non-smooth point of the flow map)
y0 = sim_osc.stick_exit_state() + jnp.array([0.05, 0.0])
t1 = 10.0 if opts.quick else 15.0
ts = jnp.linspace(0.0, t1, int(20 * t1) + 1)
p0 = jnp.array([float(sim_osc.D), float(sim_osc.law.alpha)])


def functionals(p, kind):
    """(E_bar, xi(t1), number of stick phases) of the motion with D, alpha = p."""
    o = sim_osc.replace(D=p[0], alpha=p[1])
    sol = jf.simulate(o, y0, t1, dt=0.01, saveat=jf.SaveAt(ts=ts), kind=kind)
    xi, v = sol.ys[:, 0], sol.ys[:, 1]
    energy = jnp.mean(0.5 * (v**2 + (xi - o.steady_state()) ** 2))
    return jnp.stack([energy, sol.y1[0], sol.n_sticks.astype(energy.dtype)])


# forward mode: one compiled jax.jvp gives the values (for the finite differences, too) and the
# derivative along a direction; jax.jacfwd would be the same jvp, vmapped over both directions
jvp = jax.jit(lambda p, dp: jax.jvp(lambda q: functionals(q, "lax"), (p,), (dp,)))
eye = jnp.eye(2)
with _common.Timer("jax.jvp through jf.simulate (lax loop)"):
    F0, dF = (np.asarray(a) for a in jvp(p0, eye[0]))
    J = np.stack([dF, np.asarray(jvp(p0, eye[1])[1])], axis=1)[:2]
print(
    f"simulated motion at D = 0.03 from {np.round(np.asarray(y0), 4)} to t1 = {t1:g}: "
    f"{int(F0[2])} stick phase(s)"
)
grads = {"fwd": J}
if not opts.quick:
    # reverse mode: jax.jacrev = jax.grad of each output (one compilation for both)
    with _common.Timer("jax.jacrev through jf.simulate (checkpointed loop)"):
        grads["rev"] = np.asarray(
            jax.jit(jax.jacrev(lambda p: functionals(p, "checkpointed")[:2]))(p0)
        )
with _common.Timer("finite differences (simulation)"):
    FD = np.zeros((2, 2))
    for j, h in enumerate((1e-6, 1e-5)):
        fp = np.asarray(jvp(p0 + h * eye[j], eye[j])[0])
        fm = np.asarray(jvp(p0 - h * eye[j], eye[j])[0])
        assert fp[2] == fm[2] == F0[2], "a stick phase appeared or vanished: smaller step"
        FD[:, j] = (fp[:2] - fm[:2]) / (2 * h)
print(f"E_bar = {F0[0]:.8g}, xi(t1) = {F0[1]:.8g}")
print(header)
names_f = ("E_bar", "xi(t1)")
for key, Jk in grads.items():
    for i, fn in enumerate(names_f):
        for j, q in enumerate(("D", "alpha")):
            worst = max(worst, row(f"d{fn}/d{q} [{key}]", Jk[i, j], FD[i, j]))
for i, fn in enumerate(("$\\bar E$", "$\\xi(t_1)$")):
    panel = bars.setdefault(f"simulation (D = 0.03): {fn}", [])
    for j, q in enumerate(("D", "alpha")):
        el = float(p0[j]) / F0[i]
        panel.append((q, el * J[i, j], el * FD[i, j]))
print(f"largest relative difference autodiff vs finite differences: {worst:.1e}")

# %% Figure: elasticities, autodiff bars vs finite-difference markers
fig, axes = plt.subplots(1, len(bars), figsize=(13, 4.2), layout="constrained")
for ax, (title, entries) in zip(axes, bars.items()):
    labels = [LABELS[e[0]] for e in entries]
    x = np.arange(len(entries))
    ax.bar(x, [e[1] for e in entries], color="tab:blue", label="autodiff")
    ax.plot(x, [e[2] for e in entries], "k_", ms=18, mew=2, label="central FD")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(x, labels)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
axes[0].set_ylabel(r"elasticity $(q/f)\,\partial f/\partial q$")
axes[0].legend(fontsize=8)
fig.suptitle("Sensitivities by jax.grad vs central finite differences (paper example)")
_common.save(fig, opts, "sensitivities.png")
