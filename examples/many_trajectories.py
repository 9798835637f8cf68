r"""Use case: integrate 10^5 initial states at once and map the time to the first stick.

`jf.simulate` integrates any batch of initial states with the exact (Filippov) switch of
eqs. (10)-(11) (located stick/slip events, analytic stick phases), one lane per trajectory,
in fixed-size chunks (memory bounded by one chunk; chunks are sharded over all JAX devices, so
`XLA_FLAGS=--xla_force_host_platform_device_count=N` spreads them over N CPU cores). Saving
only the final state, the per-lane summaries `first_stick_time` and `n_sticks` come for free.
Here a 316 x 316 grid (quick mode: 32 x 32) of the (xi, xi') plane around steady sliding of
the paper's example at D = 0.04 (section 3.3; stable steady state inside the unstable cycle,
Fig. 11b) is integrated to t1 = 40 (about six periods). The compilation is timed separately
(a warm-up call with the same shapes), then the throughput in trajectories per second is
printed. Left: the first-stick time over the initial-state plane; white states never stick
before t1: the basin of steady sliding, bounded by the unstable limit cycle (compare
`examples/basin_map.py`). Right: the number of stick phases before t1.

Run: `python examples/many_trajectories.py [--quick] [--out DIR]`.
"""

# %%
import time

import _common
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import jaxfric as jf


opts = _common.options(__doc__)
osc = jf.BeltOscillator.paper_example(D=0.04)
xs, V0 = float(osc.steady_state()), float(osc.V0)
n = 32 if opts.quick else 316  # 316^2 = 99856 states
t1, dt = 40.0, 0.05  # RK4 step; dt = 0.0125 changes first-stick times by ~1e-7 (median)
xg, vg = jf.basin_grid(osc, (n, n))
y0 = jnp.stack(jnp.meshgrid(xg, vg, indexing="xy"), axis=-1)  # (n_v, n_x, 2)
max_steps = 2 * round(t1 / dt) + 1024  # fixed, so that the warm-up call shares the compilation
kw = dict(dt=dt, switch="exact", max_steps=max_steps, throw=False)  # failures counted below
print(
    f"{y0.shape[0] * y0.shape[1]} initial states, t1 = {t1:g}, dt = {dt:g} "
    f"({len(jax.devices())} device(s): {jax.devices()[0].platform})"
)

# %% Warm-up (compilation only: every lane is done after one step), then the timed run
t = time.perf_counter()
jf.simulate(osc, y0, dt, **kw).y1.block_until_ready()
t_compile = time.perf_counter() - t
t = time.perf_counter()
sol = jf.simulate(osc, y0, t1, **kw)
sol.y1.block_until_ready()
t_run = time.perf_counter() - t
n_states = y0.shape[0] * y0.shape[1]
steps = np.asarray(sol.n_steps)
print(
    f"compilation {t_compile:.2f} s; run {t_run:.2f} s: {n_states / t_run:.4g} trajectories/s, "
    f"{steps.sum() / t_run:.4g} steps/s ({steps.mean():.0f} steps per trajectory)"
)
ok = np.asarray(sol.success)
print(f"all trajectories successful: {bool(ok.all())} ({int((~ok).sum())} failed)")

# %% Summaries
fst = np.asarray(sol.first_stick_time)
nst = np.asarray(sol.n_sticks)
sticks = np.isfinite(fst)
print(
    f"fraction that sticks before t1: {sticks.mean():.4f}; first-stick time median "
    f"{np.median(fst[sticks]):.3g}, max {fst[sticks].max():.3g}"
)
print(
    f"stick phases before t1: up to {nst.max()}; final mode stick in "
    f"{np.mean(np.asarray(sol.mode1) == jf.STICK):.3f} of the lanes"
)

# %% Figure
fig, axes = plt.subplots(1, 2, figsize=(12, 5), layout="constrained", sharey=True)
ax = axes[0]
pos = np.where(sticks & (fst > 0), fst, np.nan)
m = ax.pcolormesh(
    xg,
    vg,
    pos,
    shading="nearest",
    cmap="viridis",
    norm=plt.matplotlib.colors.LogNorm(vmin=max(np.nanmin(pos), 1e-2), vmax=t1),
)
fig.colorbar(m, ax=ax, label=r"first-stick time $\tau$ (dimensionless)")
ax.set_title(f"Time to the first stick ({n} x {n} states, white: no stick before {t1:g})")
ax = axes[1]
m = ax.pcolormesh(xg, vg, nst, shading="nearest", cmap="magma")
fig.colorbar(m, ax=ax, label="stick phases before $t_1$")
ax.set_title("Number of stick phases")
for ax, c in zip(axes, ("k", "w")):
    ax.axhline(V0, color="tab:red", lw=1, ls="--", label=r"stick line $\xi' = V_0$")
    ax.plot(xs, 0, "+", color=c, ms=12, mew=2, label="steady state")
    ax.set_xlabel(r"$\xi_0$")
    ax.legend(fontsize=8, loc="lower left")
axes[0].set_ylabel(r"$\xi'_0$")
fig.suptitle(
    f"jf.simulate on {n_states} initial states, paper example at D = 0.04 "
    f"({n_states / t_run:.3g} trajectories/s after {t_compile:.1f} s compilation)"
)
_common.save(fig, opts, "many_trajectories.png")
