r"""Use case: fit a friction law to a measured mu(v) curve and read off stability.

The paper's Fig. 5 fits the exponential law (eq. 2) to measured mean friction coefficients
(mu_inf = 0.25, dmu = 0.15, a = 2 s/m). Here a synthetic "measurement" is made from that law
with 3 % relative noise, written as a CSV file with speeds in mm/s (as a test rig would), read
back by `jf.load_friction_csv`, fitted by `jf.fit_friction` (Levenberg-Marquardt, standard
errors and 95 % intervals), ranked against other laws by `jf.compare_laws` (AIC), and
turned into stability statements for the paper's oscillator (section 3.3, D = 0.04) by
`jf.stability_consequences`: friction slope, Hopf border D* = -mu'(V0)/2 (eqs. 9, 22) and
the Hopf type, each with an interval. The figure is `jp.fit_figure` (data, fit, confidence
band, residuals).

Run: `python examples/fit_mu_curve.py [--quick] [--out DIR]`.
"""

# %%
import _common
import jax.numpy as jnp
import numpy as np

import jaxfric as jf
import jaxfric.plot as jp


opts = _common.options(__doc__)
rng = np.random.default_rng(2007)

# %% A synthetic measured curve, written as CSV (speeds in mm/s)
truth = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)  # Fig. 5, alpha = a in s/m
v = np.linspace(0.005, 3.0, 25 if opts.quick else 60)  # m/s
mu = np.asarray(truth(jnp.asarray(v))) * (1 + 0.03 * rng.standard_normal(v.size))
csv_path = opts.path("measured_mu.csv")
with open(csv_path, "w") as f:
    f.write("# synthetic friction measurement: exponential law of the paper's Fig. 5 + 3 % noise\n")
    f.write("v [mm/s],mu\n")
    for vi, mi in zip(v, mu):
        f.write(f"{1e3 * vi:.4f},{mi:.6f}\n")
print(f"wrote {csv_path} ({v.size} points)")

# %% Read it back and fit
w, mu_m = jf.load_friction_csv(csv_path)  # speeds back in m/s
fit = jf.fit_friction("exponential", w, mu_m)
print(fit.summary())
for name, val, lohi, t in zip(
    fit.names, np.asarray(fit.values), np.asarray(fit.ci95), [0.25, 0.15, 2.0]
):
    inside = lohi[0] <= t <= lohi[1]
    print(
        f"  {name}: {val:.5g}, 95 % interval [{lohi[0]:.5g}, {lohi[1]:.5g}]; "
        f"true {t} {'inside' if inside else 'OUTSIDE'}"
    )

# %% Which law describes the data best?
cmp = jf.compare_laws(["exponential", "rational", "stribeck"], w, mu_m, warn=False)
print(cmp.table())

# %% Stability consequences for the paper's oscillator at D = 0.04
osc = jf.BeltOscillator.paper_example(D=0.04)
cons = jf.stability_consequences(fit, osc, n_samples=500 if opts.quick else 4000)
print(cons.summary())

# %% Figure
fig = jp.fit_figure(
    fit,
    w,
    mu_m,
    speed_unit="mm/s",
    speed_factor=1e3,
    title="Fit of the exponential law (eq. 2) to a measured curve (Fig. 5)",
)
_common.save(fig, opts, "fit_mu_curve.png")
