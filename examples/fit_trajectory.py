r"""Use case: recover the friction law from a noisy recording of a stick-slip motion.

A synthetic "measurement": the paper's example at D = 0.03 (section 3.3; below the Hopf border
D* = 0.03654, so the motion is the stick-slip cycle of Fig. 11a) is simulated on a fine step
and sampled like a displacement sensor would: positions x(t) in metres at 120 instants over 2.6 ms,
about two periods of the cycle (quick mode: 60 over one period), with 1 micrometre of white
noise (about 1 % of the amplitude). The oscillator (m, c, d, N, v0; so D) is taken as known, the
three parameters of the exponential law (eq. 2: mu_inf, dmu and the decay rate a, dimensionless
alpha = a omega0 L) are fitted from a wrong start by `jf.fit_trajectory`: Levenberg-Marquardt
on the sampled positions, differentiating (forward mode) through `jf.simulate` with the exact
(Filippov) switch, whose stick-entry and stick-exit event times move smoothly with the
parameters. Full mode repeats the fit with the smoothed switch (`switch="smooth"`, width
eps = 1e-3), the differentiable-everywhere alternative; it replaces sticking by slow creep, a
model error that shows as a small bias of its estimates (of the order of their standard errors
here), which the exact switch does not have. Printed: estimates, standard errors
and 95 % intervals (Student t) against the truth. Figure: data and fitted trajectory with the
stick phases, residuals, and the estimates with intervals relative to the truth.

Run: `python examples/fit_trajectory.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)
rng = np.random.default_rng(11)
truth = jf.BeltOscillator.paper_example(D=0.03)
names = truth.law.parameter_names  # ("mu_inf", "dmu", "alpha")
# law parameters as strong float64 arrays, like the fitted ones: the simulation of the
# recording and that of the fitted model then share one compilation
truth = truth.replace(**{k: jnp.asarray(float(truth.parameter(k))) for k in names})
true_values = np.array([float(truth.parameter(k)) for k in names])
L = float(truth.scales.L)

# %% The recording (physical units), starting on the stick-slip cycle in forward slip
duration, n = (1.3e-3, 60) if opts.quick else (2.6e-3, 120)  # seconds, samples
tau_off = 1.0  # start 1.0 after a stick exit: on the cycle, in forward slip
tau1 = float(truth.from_physical_time(duration))
n_dense = 10 * n
tau_d = jnp.linspace(0.0, tau1, n_dense + 1)  # dense grid; every 10th point is a sample
kw = dict(dt=0.005, max_steps=2 * round((tau_off + tau1) / 0.005) + 4 * n_dense + 2048)
ref = jf.simulate(
    truth,
    truth.stick_exit_state(),
    tau_off + tau1,
    saveat=jf.SaveAt(ts=jnp.concatenate([jnp.array([tau_off]), tau_off + tau_d[1:]])),
    **kw,
)
y_start = ref.ys[0]
tau = tau_d[10::10]
t_s = np.asarray(truth.to_physical_time(tau))  # seconds
x_true = np.asarray(ref.physical_ys(truth))[10::10, 0]
x_m = x_true + 1e-6 * rng.standard_normal(n)  # metres, 1 um noise
x0_phys = np.asarray(truth.to_physical_state(y_start))  # the recorded initial state
print(
    f"recording: {n} positions over {1e3 * t_s[-1]:.3g} ms "
    f"({int(np.sum(np.diff((np.asarray(ref.modes) == jf.STICK).astype(int)) == 1))} stick "
    f"phase(s)), noise 1 um; x in [{1e3 * x_m.min():.4f}, {1e3 * x_m.max():.4f}] mm"
)

# %% Back to the dimensionless form the fit works in, and fit from a wrong start
ts = np.asarray(truth.from_physical_time(t_s))
xi = x_m / L
y0 = np.asarray(truth.from_physical_state(x0_phys))
start = truth.replace(mu_inf=0.22, dmu=0.18, alpha=2.5)
fits = {}
with _common.Timer("fit_trajectory, exact switch"):
    fits["exact switch"] = jf.fit_trajectory(start, ts, xi, y0=y0, switch="exact", dt=0.02)
if not opts.quick:
    with _common.Timer("fit_trajectory, smoothed switch (eps = 1e-3)"):
        fits["smoothed switch"] = jf.fit_trajectory(
            start, ts, xi, y0=y0, switch="smooth", eps=1e-3, dt=0.002
        )
for label, fit in fits.items():
    print(f"{label}: {fit.summary()}")
    v_scale = float(truth.scales.velocity)
    a, a_se = float(fit.values[2]) / v_scale, float(fit.stderr[2]) / v_scale
    print(
        f"  decay rate a = alpha / (omega0 L) = {a:.4g} +- {a_se:.2g} s/m (truth 2 s/m); "
        f"noise estimate s L = {1e6 * float(fit.sigma) * L:.3g} um (truth 1 um)"
    )
    for k, val, (lo, hi), tv in zip(
        names, np.asarray(fit.values), np.asarray(fit.ci95), true_values
    ):
        print(
            f"  {k:<7} {val:.5g} in [{lo:.5g}, {hi:.5g}]; true {tv:.5g} "
            f"{'inside' if lo <= tv <= hi else 'OUTSIDE'}"
        )

# %% The fitted trajectory on the dense grid (same shapes as the recording: no recompilation)
fit = fits["exact switch"]
dense = jf.simulate(fit.osc, y0, tau1, saveat=jf.SaveAt(ts=tau_d), **kw)
t_d = 1e3 * np.asarray(truth.to_physical_time(tau_d))
x_d = 1e3 * L * np.asarray(dense.ys[:, 0])
stick = np.asarray(dense.modes) == jf.STICK

# %% Figure
fig = plt.figure(figsize=(12, 6.5), layout="constrained")
gs = fig.add_gridspec(2, 2, width_ratios=(2.2, 1), height_ratios=(2.2, 1))
ax = fig.add_subplot(gs[0, 0])
ax.plot(1e3 * t_s, 1e3 * x_m, "k.", ms=4, label=r"recording (1 $\mu$m noise)")
ax.plot(t_d, x_d, color="tab:blue", lw=1.2, label="fit, exact switch")
ax.plot(t_d, np.where(stick, x_d, np.nan), color="tab:red", lw=3, label="stick phases (fit)")
ax.set_ylabel("$x$ [mm]")
ax.set_title("Data and fitted trajectory (paper example, D = 0.03)")
ax.legend(fontsize=8)
axr = fig.add_subplot(gs[1, 0], sharex=ax)
for (label, f), mk in zip(fits.items(), ("o", "s")):
    axr.plot(1e3 * t_s, 1e6 * L * np.asarray(f.residuals), mk, ms=3, mfc="none", label=label)
axr.axhline(0, color="k", lw=0.6)
axr.set_xlabel("$t$ [ms]")
axr.set_ylabel(r"residual [$\mu$m]")
axr.legend(fontsize=8, ncol=2)
axp = fig.add_subplot(gs[:, 1])
labels = [r"$\mu_\infty$", r"$\Delta\mu$", r"$\alpha$ ($a$)"]
for j, ((label, f), dy) in enumerate(zip(fits.items(), (0.0, 0.15))):
    rel = np.asarray(f.values) / true_values
    ci = np.asarray(f.ci95) / true_values[:, None]
    y = np.arange(len(names)) + dy
    axp.errorbar(rel, y, xerr=np.abs(ci.T - rel), fmt="os"[j], capsize=4, label=label)
axp.plot(
    np.asarray([start.parameter(k) for k in names], float) / true_values,
    np.arange(len(names)) - 0.2,
    "x",
    color="gray",
    label="start of the fit",
)
axp.axvline(1.0, color="k", lw=1, ls="--", label="truth")
axp.set_yticks(np.arange(len(names)), labels)
axp.set_xlabel("estimate / truth (95 % interval)")
axp.set_title("Recovered parameters")
axp.set_ylim(len(names) - 0.5, -0.5)
axp.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2)
_common.save(fig, opts, "fit_trajectory.png")
