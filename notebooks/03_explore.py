# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 — Explore: initial conditions, critical values by gradient, sensitivities
#
# 1. The explorer (`lj.explore`): a domain map whose cells you click to see that start run
#    again (trajectory, angle, strain, class and diagnostics), two at a time; an animation.
# 2. A gradient search for a critical spin rate (`lj.critical_omega(method="gradient")`):
#    Newton on a smooth indicator of the taut boundary, with exact derivatives by
#    `jax.jvp` through the solve, and its convergence history (`BoundarySearch.history`).
# 3. Sensitivities of the critical value to the physical parameters by the
#    implicit-function theorem (`lj.critical_sensitivities`), checked by finite differences.
# 4. The taut boundary as a curve over `theta0` (`lj.boundary_curve`) on a domain map.
# 5. The same map with the fixed-step symplectic splitting (`solver="blanes_moan4"`).
# 6. Where each run of a map ended.
# 7. Spin-up by thrust, designed by gradient (`ltsf_jax.analyses.spin_up`, docs/model.md
#    §12.1): a tangential thrust program below the gravity gradient's torque that pumps the
#    swing into a spin, found by `optax` through the solve, against the bang-off baseline.
# 8. Deployment by reel, designed by gradient (`ltsf_jax.analyses.deployment`, docs/model.md
#    §11.3): a payout from 5 % of `L0` that arrives at rest with the tethers taut, against
#    Kissel's exponential law and bang-bang at the same rate bound.
#
# **Sizes.** `SMOKE` (env `LTSF_SMOKE`, default `1`): 2-orbit horizon, 3 points on the
# boundary curve, a 5 x 13 map, 3 design steps of a small spin-up (500 N, to -2.5). Full size (`LTSF_SMOKE=0 python notebooks/run.py 03`):
# **10 orbits** (the paper's horizon), 9 boundary points, a 13 x 49 map; the committed copy is
# that run (5.3 minutes on 2 cores). In it both situation-1 boundaries (`omega0 < 0`) are
# accepted by gradient (taut boundaries 1.337045 and 1.822611, in 8 and 12 indicator
# solves), the implicit-function
# `d omega_c/d EA` of the pendulum boundary is 9.03e-10 per N against 8.99e-10 by central
# differences, and the spinning boundary continues over `theta0` in `[0, 1.2]` along the
# edge of the spinning domain.

# %%
import os
import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import HTML, display

import ltsf_jax as lj
from ltsf_jax import plotting

SMOKE = os.environ.get("LTSF_SMOKE", "1") == "1"
if SMOKE:
    ORBITS = 2.0
    CURVE_THETA0 = np.linspace(0.0, 0.6, 3)
    MAP_THETA0, MAP_OMEGA = np.linspace(-1.4, 1.4, 5), np.linspace(-6.0, 0.0, 13)
else:
    ORBITS = 10.0
    CURVE_THETA0 = np.linspace(0.0, 1.2, 9)
    MAP_THETA0, MAP_OMEGA = np.linspace(-1.5, 1.5, 13), np.linspace(-6.0, 0.0, 49)
params = lj.FormationParams()
T0 = time.perf_counter()
print(f"{'smoke' if SMOKE else 'full'} size (SMOKE = {SMOKE}): horizon {ORBITS:g} orbits, {CURVE_THETA0.size} points on the boundary curve, "
      f"map {MAP_THETA0.size} x {MAP_OMEGA.size}")


def show(name, fig=None):
    """Draw ``fig`` (default: pyplot's current figure); at full size also save it as
    docs/figures/NAME.png (docs/figures.md)."""
    if not SMOKE:
        os.makedirs("../docs/figures", exist_ok=True)
        (fig or plt.gcf()).savefig(f"../docs/figures/{name}.png", dpi=100)
    if fig is None:
        plt.show()
    else:
        display(fig)

# %% [markdown]
# ## 1. Explore a map: click a cell, watch it move
#
# `lj.explore(ds)` shows a domain map; a click on a cell runs that start again on the spot,
# with the map's own parameters and settings, and shows it beside the map: S1 and S2 about
# S0 in the situation's plane, the angle and each tether's strain over time, the class and
# its diagnostics (the class recomputed by the same batched loop as the map). A second click
# compares two cells; **animate** adds an animation of the latest one. Clicks need the
# interactive backend: run `%matplotlib widget` (ipympl) before this cell. With the static
# inline backend (this committed copy, or CI) type a start into the boxes and press
# **simulate**; below, `select` does what a click does, from Python. `ds` can as well be a
# store read back: `lj.explore(lj.open_store("map.zarr"))`.

# %%
t = time.perf_counter()
ds = lj.sweep(params, 1, MAP_THETA0, MAP_OMEGA, orbits=ORBITS, progress=False)
print(f"map {MAP_THETA0.size} x {MAP_OMEGA.size}, {ORBITS:g} orbits: {time.perf_counter() - t:.1f} s")
explorer = lj.explore(ds)
display(explorer)

# %%
for theta0, omega_ratio in ((0.0, -1.0), (0.5, -2.0)):   # what two clicks do
    cell = explorer.select(theta0, omega_ratio)
    print(f"{cell.label} (class in the map: {cell.stored.label})")
show("explorer_example", explorer.figure)
display(HTML(explorer.table()))

# %% [markdown]
# The animation of the second cell (`plotting.animate`: an HTML5 video in the notebook,
# `.save("run.gif")` or `.mp4` for a file; on the command line
# `ltsf simulate --theta0 0.5 --omega -2 --animate run.gif`). A taut tether is drawn solid,
# coloured by its strain; a slack one dashed grey; each sub-satellite trails its last quarter orbit.

# %%
t = time.perf_counter()
movie = plotting.animate(cell.trajectory, rest_lengths_m=params.rest_lengths_m, title=cell.label)
if not SMOKE:
    movie.save("../docs/figures/animation.gif")
print(f"{movie.frames} frames at {movie.fps} per second, {time.perf_counter() - t:.1f} s")
movie

# %% [markdown]
# ## 2. A critical value by gradient search
#
# `critical_omega` first brackets the class change on a coarse class scan (`step`), then
# runs a safeguarded Newton iteration on the smooth *taut-boundary* indicator `g` of
# `ltsf_jax.boundary` (a soft minimum of tether-tension and angle/spin margins along the
# pre-stretched run; `g > 0` on the regular side). Derivatives `dg/d|omega0|` are exact
# (`jax.jvp` through `diffrax.diffeqsolve`). The root, the *taut boundary*, is accepted
# where two class runs at `root ± check_width` straddle the class change (`check="local"`;
# `check="bisection"` runs the whole class search instead); otherwise the class boundary
# is returned, with the reason in `note` and Newton's history kept. Each result names its
# `quantity` and carries the `interval` in which the class changes.

# %%
t = time.perf_counter()
result = lj.critical_omega(params, 1, sign=-1, method="gradient", orbits=ORBITS)
print(f"situation 1, theta0 = 0, omega0 < 0, {ORBITS:g} orbits: {time.perf_counter() - t:.1f} s")
for s in (result.pendulum, result.spinning):
    print(f"  {s.describe(6)} by {s.method}, converged by {s.converged_by or '-'}, "
          f"{s.solves} indicator solves" + (f"\n            note: {s.note}" if s.note else ""))

# %%
fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
for s, colour in ((result.pendulum, "C0"), (result.spinning, "C1")):
    if not s.history:
        continue
    h = np.array(s.history)                  # rows: (|omega0/Omega|, g, dg/d|omega0/Omega|)
    k = np.arange(len(h))
    axes[0].semilogy(k, np.abs(h[:, 1]), "o-", color=colour, label=s.boundary)
    err = np.abs(h[:-1, 0] - h[-1, 0])       # distance of each iterate from the last one
    axes[1].semilogy(k[:-1], np.where(err > 0, err, np.nan), "o-", color=colour,
                     label=f"{s.boundary}: root {h[-1, 0]:.6f}")
axes[0].axhline(1e-9, color="k", lw=0.5, ls=":")
axes[0].set_xlabel("indicator solve (value + jvp)")
axes[0].set_ylabel("|g| (indicator units)")
axes[0].set_title("indicator at each iterate (dotted: gtol)")
axes[0].legend()
axes[1].set_xlabel("indicator solve (value + jvp)")
axes[1].set_ylabel(r"$|x_k - x_{\rm last}|$")
axes[1].set_title(r"iterates $x_k = |\omega_0/\Omega|$: quadratic convergence once bracketed")
axes[1].legend()
show("gradient_convergence")

# %%
# The iterations as a table
pd.concat({s.boundary: pd.DataFrame(np.array(s.history), columns=["|omega0/Omega|", "g", "dg/d|omega0/Omega|"])
           for s in (result.pendulum, result.spinning) if s.history}, names=["boundary", "solve"])

# %% [markdown]
# ## 3. Sensitivities of the critical value
#
# At a converged root `g(omega_c(p), p) = 0`, so `d omega_c/dp = -(dg/dp)/(dg/d omega)`:
# one extra `jvp` per parameter direction (`lj.critical_sensitivities`). The dimensionless
# equations depend on the parameters only through `rho = r_O/L0` and
# `kappa = EA/(m Omega^2 L0)`, so the elasticities `(p/omega_c) d omega_c/dp` of `EA` and
# `m` must be equal and opposite. A finite-difference check re-runs the whole search with
# `EA` changed by ±1 %.

# %%
converged = [s for s in (result.pendulum, result.spinning) if s.method == "gradient" and s.converged_by == "residual"]
if not converged:
    print("no converged gradient search at this horizon: the implicit-function theorem needs a smooth root")
else:
    search = converged[0]
    t = time.perf_counter()
    sens = lj.critical_sensitivities(params, 1, search, sign=-1, orbits=ORBITS)
    print(f"{search.boundary} boundary |omega_c/Omega| = {search.value:.6f}; sensitivities in {time.perf_counter() - t:.1f} s")
    values = {"axial_stiffness_N": params.axial_stiffness_N, "rest_length_m": params.rest_length_m,
              "mass_kg": params.mass_kg, "orbit_rate_rad_s": params.orbit_rate_rad_s}
    table = pd.DataFrame({
        "d|omega_c/Omega|/dp": sens,
        "elasticity (p/omega_c) d omega_c/dp": {k: sens[k] * values[k] / search.value for k in sens},
    })
    # finite-difference check for EA (+-1 %), whole search re-run
    h = 0.01
    fd = []
    for f in (1 + h, 1 - h):
        p_h = lj.FormationParams(axial_stiffness_N=params.axial_stiffness_N * f)
        r_h = lj.critical_omega(p_h, 1, sign=-1, method="gradient", orbits=ORBITS)
        fd.append(getattr(r_h, search.boundary).value)
    fd_ea = (fd[0] - fd[1]) / (2 * h * params.axial_stiffness_N)
    print(f"d omega_c/d EA: implicit function {sens['axial_stiffness_N']:.4e} per N, central difference (+-1 %) {fd_ea:.4e} per N")
    display(table)

# %% [markdown]
# ## 4. The taut boundary over `theta0`, on a domain map
#
# `lj.boundary_curve` continues the root of the indicator from `theta0 = 0` outwards, each
# Newton search started from its neighbour's root; `plotting.boundary_overlay` draws it
# on the domain map of the same horizon (unstretched start in the map, pre-stretched in
# the curve: the two differ by the brief slack the unstretched start excites).

# %%
t = time.perf_counter()
boundary = "spinning" if result.spinning.method == "gradient" else "pendulum"
start = getattr(result, boundary).history[-1][0] if getattr(result, boundary).history else None
curve = lj.boundary_curve(params, 1, boundary, CURVE_THETA0, sign=-1, start=start, orbits=ORBITS)
print(f"{boundary} boundary at {CURVE_THETA0.size} theta0 values in {time.perf_counter() - t:.1f} s")
display(curve.to_dataframe())
ax = plotting.domain_map(ds)  # the map of section 1
classes_legend = ax.get_legend()
plotting.boundary_overlay(ax, curve, marker="o", ms=3)
ax.legend(loc="upper left", fontsize="small")
ax.add_artist(classes_legend)
show("taut_boundary_on_map")

# %% [markdown]
# ## 5. A faster map: the fixed-step symplectic splitting
#
# `solver="blanes_moan4"` steps every run with a fourth-order symplectic splitting
# (Blanes & Moan's SRKN6b) whose flights turn the velocities by the Coriolis term exactly,
# at `steps_per_orbit` fixed steps, instead of the adaptive Tsit5. It keeps the Jacobi
# integral bounded and needs no error control, so every lane takes the same steps. On a
# 64 x 64 situation-1 map of 10 orbits it is several times faster at 97-98 % class
# agreement with a tight reference (Tsit5 at rtol 1e-8: 98.5 %); its runs are less
# accurate where the tethers go slack and taut again (`benchmarks/README.md`). Below: the
# map of section 4 both ways, and the cells whose class differs.

# %%
timings = {}
for label, kw in (("tsit5 (default)", {}), ("blanes_moan4", dict(solver="blanes_moan4", steps_per_orbit=1024))):
    lj.sweep(params, 1, MAP_THETA0, MAP_OMEGA, orbits=ORBITS, progress=False, **kw)  # compiles: time the second call
    t = time.perf_counter()
    timings[label] = (lj.sweep(params, 1, MAP_THETA0, MAP_OMEGA, orbits=ORBITS, progress=False, **kw), time.perf_counter() - t)
fast = timings["blanes_moan4"][0]
agree = float((fast["motion"] == ds["motion"]).mean())
print(", ".join(f"{k}: {v[1]:.1f} s" for k, v in timings.items()) + f"; classes agree on {100 * agree:.1f} % of {ds['motion'].size} cells")
fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
for ax, (label, (d, _)) in zip(axes, timings.items()):
    plotting.domain_map(d, ax=ax, title=label)
differ = np.argwhere(np.asarray(fast["motion"] != ds["motion"]))
axes[1].plot(MAP_OMEGA[differ[:, 1]], MAP_THETA0[differ[:, 0]], "kx", ms=8, label="class differs")
show("splitting_map")

# %% [markdown]
# ## 6. Where each run ended
#
# Besides the diagnostics, every run of a map keeps its final state: `final_position`
# (over `L0`) and `final_velocity` (over `Omega L0`), with dims `body` (S0, S1, S2) and
# `axis` (x, y, z) of the orbital frame, at `final_time` (`Omega t`: the horizon, or the
# last accepted step of a failed solve). Below: where S1 ended relative to the mother on
# the map of section 4, coloured by class (pendulum-like runs end near the local
# vertical, spinning ones anywhere on the circle, irregular ones also inside it).

# %%
rel = ds.final_position.sel(body="S1") - ds.final_position.sel(body="S0")
fig, ax = plt.subplots(figsize=(4.5, 4.5))
for m in lj.Motion:
    cells = (ds["motion"] == int(m)).values
    if cells.any():
        ax.plot(rel.sel(axis="x").values[cells], rel.sel(axis="z").values[cells], ".", color=plotting.COLOURS[m], label=m.label)
ax.set(xlabel="x (S1 - S0) / L0", ylabel="z (S1 - S0) / L0", aspect="equal", title=f"after {ORBITS:g} orbits")
ax.legend(fontsize="small")
show("run_endings")

# ## 7. Spin-up by thrust, designed by gradient
#
# The formation hangs on the local vertical, swinging a little (three perturbed starts, each at
# its static stretch). Tangential thrust on both sub-satellites, at most `F_max`, should bring it
# into a spin at `omega/Omega = -3` in minimum time with the tethers taut. At 200 N the thrust is
# below the gravity gradient's largest torque (`(3/2) m Omega^2 L0` = 356 N): pushing steadily
# only tilts the pendulum, so the program must pump the swing. `design_spin_up` minimises
# time + spin error + slack with Adam through the differentiable solve (reverse mode); every
# figure below is the plain `simulate` of the program (`spin_up_figures`). The baseline is
# bang-off: full thrust while the swing moves the target's way, none while it swings back,
# found for the first start.

# %%
from ltsf_jax.analyses.spin_up import SpinUpGoal, design_spin_up, pumping_schedule, spin_up_figures

if SMOKE:
    goal = SpinUpGoal(target_spin=-2.5, max_force_N=500.0, knots=3, starts=((0.0, 0.0),), coast_orbits=0.05)
    design = design_spin_up(params, goal, iterations=3, initial_orbits=0.4, progress=False)
    programs = {"designed": design.schedule}
else:
    goal = SpinUpGoal()
    design = design_spin_up(params, goal, iterations=400, progress=False)
    programs = {"designed": design.schedule, "bang-off baseline": pumping_schedule(params, goal)}
rows = {name: spin_up_figures(params, sched, goal) for name, sched in programs.items()}
display(pd.DataFrame(rows).T[["time_orbits", "peak_force_N", "least_strain", "final_spins", "spin_error", "worst_spin_error"]])

# %%
W = params.orbit_rate_rad_s
runs = {name: lj.simulate(params, 1, *goal.starts[0], orbits=sched.duration_s * W / (2 * math.pi) + goal.coast_orbits,
                          thrust=sched, prestretch=True) for name, sched in programs.items()}
axes = plotting.spin_up(runs, target=goal.target_spin)
axes[0].set_title(f"start {goal.starts[0]}, |F| <= {goal.max_force_N:g} N; loss {design.history['loss'][0]:.2f} -> {design.history['loss'].min():.2f}")
show("spin_up")

# %% [markdown]
# ## 8. Deployment by reel, designed by gradient
#
# The formation starts at 5 % of its length near the local vertical (three perturbed starts,
# each at its static stretch), and the reels, at most 5 m/s, should pay it out to `L0` in
# minimum time, arriving at rest on the local vertical (`w = 0`) with the tethers taut.
# `design_deployment` minimises time + final swing + slack + rate excess with Adam through the
# differentiable solve, starting from an S-curve over two orbits; every figure below is the plain
# `simulate` of the program (`deployment_figures`). The baselines at the same bound, Kissel's
# exponential law `L' = c L` and bang-bang, both stop at speed: the undamped tethers then snap
# slack and taut, and the formation swings.

# %%
from ltsf_jax.analyses.deployment import DeploymentGoal, baselines, deployment_figures, design_deployment

if SMOKE:
    goal = DeploymentGoal(start_fraction=0.5, knots=4, starts=((0.0, 0.0),), coast_orbits=0.05, max_rate_m_s=8.0)
    design = design_deployment(params, goal, iterations=3, initial_orbits=0.5, progress=False)
else:
    goal = DeploymentGoal()
    design = design_deployment(params, goal, iterations=300, progress=False)
programs = {"designed": design.schedule, **baselines(params, goal)}
rows = {name: deployment_figures(params, sched, goal) for name, sched in programs.items()}
display(pd.DataFrame(rows).T[["time_orbits", "peak_rate_m_s", "peak_tension_N", "least_strain", "slack_share", "spin_error"]])

# %%
runs = {name: lj.simulate(params, 1, *goal.starts[0], orbits=sched.duration_s * W / (2 * math.pi) + goal.coast_orbits,
                          reel=sched, prestretch=True) for name, sched in programs.items()}
axes = plotting.deployment(runs, target=goal.target_spin)
axes[0].set_title(f"start {goal.starts[0]}, |L'| <= {goal.max_rate_m_s:g} m/s; loss {design.history['loss'][0]:.2f} -> {design.history['loss'].min():.2f}")
show("deployment")

# %%
print(f"notebook total: {time.perf_counter() - T0:.0f} s (SMOKE = {SMOKE})")
