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
# # 02 — The ground testbed: similarity, virtual experiment, deviation budget
#
# The paper's air-bearing testbed flies three 9.5 kg simulators on a flat table, joined by
# 0.45 m tethers, and fires cold-gas nozzles to apply the *equivalent* orbital forces
# (gravity gradient, centrifugal, Coriolis; P8–P11) at an emulated orbit rate
# `Omega_g = 0.05 rad/s` (docs/model.md §8). This notebook
#
# 1. derives the testbed from the orbit by dynamic similarity (`similarity.testbed_for`)
#    and tabulates both, with the group mismatch of the real rig;
# 2. runs the virtual experiment (`testbed.run_experiment`: 25 Hz camera with noise and
#    latency, finite-difference velocities and spin rate, PWPF-modulated valves, gas use);
# 3. breaks its deviation from the ideal down into causes (`testbed.deviation_budget`).
#
# **Sizes.** `SMOKE` (env `LTSF_SMOKE`, default `1`): runs of one emulated orbit
# (125.7 s) and two initial conditions. Full size (`LTSF_SMOKE=0 python notebooks/run.py
# 02`): the longest run the gas allows, **150 s**, a budget for both examples, and a
# class comparison orbit vs testbed on **13** spin rates at `theta0 = 0`.

# %%
import os
import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import ltsf_jax as lj
from ltsf_jax import plotting, pwpf, similarity, testbed

SMOKE = os.environ.get("LTSF_SMOKE", "1") == "1"
if SMOKE:
    DURATION_S = None            # None: filled in below as one emulated orbit
    BUDGET_CASES = {"pendulum-like": -1.0}
    COMPARE_OMEGA = np.array([-3.0, -1.0, 1.0])
else:
    DURATION_S = 150.0           # the gas limit of the paper's rig
    BUDGET_CASES = {"pendulum-like": -1.0, "spinning": -3.0}
    COMPARE_OMEGA = np.linspace(-4.5, 4.5, 13)
T0 = time.perf_counter()
print(f"{'smoke' if SMOKE else 'full'} size (SMOKE = {SMOKE}): experiment {'one emulated orbit' if DURATION_S is None else f'{DURATION_S:g} s'}, "
      f"budget cases {list(BUDGET_CASES)}, {COMPARE_OMEGA.size} spin rates compared")


def show(name):
    """Draw the current figure; at full size also save it as docs/figures/NAME.png (docs/figures.md)."""
    if not SMOKE:
        os.makedirs("../docs/figures", exist_ok=True)
        plt.gcf().savefig(f"../docs/figures/{name}.png", dpi=100)
    plt.show()

# %% [markdown]
# ## 1. Similarity: from the orbit to the table
#
# The dimensionless equations (P12–P14) depend only on `r_bar`, `K_bar`, `L0_bar` and
# `F_bar`, with `tau = Omega t = Omega_g t_g`. The testbed's free choices are `m_g`,
# `Omega_g` and `L_g0` (the paper's: `similarity.PAPER_TESTBED`); the equivalent Earth
# (`mu_g`, its centre at `(0, 0, r_Og)`) and the tether stiffness `EA_g` follow.

# %%
orbit = lj.FormationParams()
tbp = similarity.testbed_for(orbit, **similarity.PAPER_TESTBED)
if DURATION_S is None:
    DURATION_S = tbp.orbital_period_s
lab = tbp.formation   # the testbed as an equivalent orbit: every orbital tool applies to it

rows = [
    ("mass m (kg)", orbit.mass_kg, lab.mass_kg),
    ("tether rest length L0 (m)", orbit.rest_length_m, lab.rest_length_m),
    ("axial stiffness EA (N)", orbit.axial_stiffness_N, lab.axial_stiffness_N),
    ("orbit rate Omega (rad/s)", orbit.orbit_rate_rad_s, lab.orbit_rate_rad_s),
    ("one orbit 2 pi/Omega (s)", orbit.orbital_period_s, lab.orbital_period_s),
    ("gravitational parameter mu (m^3/s^2)", orbit.mu_m3_s2, lab.mu_m3_s2),
    ("orbit radius r_O = Earth centre z (m)", orbit.orbit_radius_m, tbp.earth_centre_m[2]),
    ("tether frequency / Omega", orbit.tether_frequency_rad_s / orbit.orbit_rate_rad_s,
     lab.tether_frequency_rad_s / lab.orbit_rate_rad_s),
    ("force unit m Omega^2 l_r (N)", orbit.force_scale_N, lab.force_scale_N),
    ("r_bar", orbit.r_bar, lab.r_bar),
    ("K_bar", orbit.K_bar, lab.K_bar),
    ("L0_bar", orbit.L0_bar, lab.L0_bar),
]
pd.DataFrame(rows, columns=["quantity", "orbit", "testbed"]).set_index("quantity").style.format("{:.6g}")

# %%
print("scales testbed/orbit:")
print(f"  length {tbp.length_ratio:.4g}, time {tbp.time_ratio:.4g}, velocity {tbp.velocity_ratio:.4g}, force {tbp.force_ratio:.4g}")
print(f"  an orbital spin of omega0/Omega = -1 is omega_g0 = {tbp.spin_rate_to_testbed(-1.0):.4g} rad/s on the table")

# %% [markdown]
# ### Group mismatch of the real rig
#
# `testbed_for` derives `EA_g` from `K_bar`, so its groups match exactly. A real tether is
# what it is: with a geometrically scaled one (`EA_g = EA L_g0/L0`) the match reduces to
# the paper's (P16) `m_g Omega_g^2 = m Omega^2`, which the paper's numbers satisfy only to
# 5e-4. The gas the nozzles burn moves the true mass from 9.75 to 9.25 kg during a run.
# The paper's own testbed tether law (P10), read as `T_g = (m_g/m)(L_g0/L0) T`, is
# consistent with similarity only when `Omega_g = Omega` (see `ltsf_jax.similarity`).

# %%
geometric = similarity.geometric_axial_stiffness_N(orbit, rest_length_m=tbp.rest_length_m)
variants = {
    "testbed_for (EA_g from K_bar)": tbp,
    f"geometric tether EA_g = {geometric:.4g} N": similarity.testbed_for(orbit, **similarity.PAPER_TESTBED, axial_stiffness_N=geometric),
    "true mass at start, 9.75 kg": similarity.testbed_for(orbit, **{**similarity.PAPER_TESTBED, "mass_kg": 9.75}, axial_stiffness_N=tbp.axial_stiffness_N),
    "true mass at end, 9.25 kg": similarity.testbed_for(orbit, **{**similarity.PAPER_TESTBED, "mass_kg": 9.25}, axial_stiffness_N=tbp.axial_stiffness_N),
    "paper's (P10) tether": similarity.testbed_for(orbit, **similarity.PAPER_TESTBED,
                                                   axial_stiffness_N=similarity.p10_axial_stiffness_N(orbit, mass_kg=9.5, rest_length_m=0.45)),
}
mismatch = pd.DataFrame({name: v.mismatch() for name, v in variants.items()}).T
mismatch["EA_g (N)"] = [v.axial_stiffness_N for v in variants.values()]
print(f"(P16) residual m_g Omega_g^2/(m Omega^2) - 1 = {similarity.p16_residual(orbit, mass_kg=9.5, orbit_rate_rad_s=0.05):+.3e}")
print(f"(P10) stiffness factor K_bar_g/K_bar = (Omega/Omega_g)^2 = {similarity.p10_stiffness_factor(orbit, orbit_rate_rad_s=0.05):.3e}")
mismatch.style.format("{:+.3e}")

# %% [markdown]
# ### Check: the orbit and its similar testbed fly the same dimensionless trajectory
#
# `lj.simulate` on the testbed's equivalent `FormationParams`, mapped back with
# `trajectory_to_orbit`, against the orbit itself (ideal continuous thrust, constant mass).
# The groups agree to round-off (1e-16), and so do the trajectories from the pre-stretched
# start. From the unstretched start the tether grazes slack on every radial oscillation;
# the flow is not differentiable there (`ltsf_jax.boundary`), and the round-off difference
# of the groups is amplified to about 1e-3 `L0` within one orbit, independently of the
# solver tolerance: a property of the non-smooth dynamics, not a similarity error.

# %%
ORBITS_CHECK = 1.0
rel = lambda tr: np.asarray(tr.positions_m[:, 1] - tr.positions_m[:, 0])
print(f"rho: orbit {orbit.rho!r}, testbed {lab.rho!r}; kappa: orbit {orbit.kappa!r}, testbed {lab.kappa!r}")
for prestretch in (True, False):
    traj_orbit = lj.simulate(orbit, 1, 0.0, -1.0, orbits=ORBITS_CHECK, prestretch=prestretch)
    traj_lab = lj.simulate(lab, 1, 0.0, -1.0, orbits=ORBITS_CHECK, prestretch=prestretch)
    back = tbp.trajectory_to_orbit(traj_lab)
    err = np.max(np.abs(rel(back) - rel(traj_orbit))) / orbit.rest_length_m
    start = "pre-stretched" if prestretch else "unstretched"
    print(f"{start:>13} start: max |S1 - S0| difference, orbit vs testbed mapped back, over {ORBITS_CHECK:g} orbit: {err:.1e} L0")

# %% [markdown]
# ## 2. The virtual experiment
#
# `Testbed` adds what the rig has and the ideal model lacks: 25 Hz overhead stereo camera
# (0.5 mm noise, 40 ms latency), backward finite-difference velocities, the on-board
# computation of the equivalent force with the nominal mass, one PWPF modulator per
# nozzle axis at 250 Hz driving 0.15 N valves with a 10 ms minimum pulse, and the true
# mass falling as the gas is used. The motion class is decided on the *measured* record;
# `omega_g/Omega_g` comes from central finite differences of the measured angle.

# %%
rig = testbed.Testbed(tbp)
print(rig)
records = {}
for name, w in BUDGET_CASES.items():
    t = time.perf_counter()
    records[name] = testbed.run_experiment(rig, 1, 0.0, w, duration_s=DURATION_S, key=0)
    r = records[name]
    print(f"{name} (omega0/Omega = {w:g}): class '{r.motion_class}', in view: {r.in_view}, "
          f"peak command / thrust = {r.peak_command_ratio:.2f}, {r.t_s.size} frames, {time.perf_counter() - t:.1f} s")

# %%
rec = records["pendulum-like"]
w0 = BUDGET_CASES["pendulum-like"]
ref = lj.simulate(orbit, 1, 0.0, w0, orbits=float(rec.nu_g[-1]) / (2 * math.pi))   # the orbit, same nu horizon
nu_ref = np.asarray(ref.true_anomaly)

fig, axes = plt.subplots(2, 3, figsize=(16, 7.5), constrained_layout=True)
ax = axes[0, 0]
meas, true = np.asarray(rec.positions_m), np.asarray(rec.true_positions_m)
for k, c in ((1, "C0"), (2, "C3")):
    ax.plot(meas[:, k, 0] - meas[:, 0, 0], meas[:, k, 1] - meas[:, 0, 1], ".", ms=1, color=c, alpha=0.4)
    ax.plot(true[:, k, 0] - true[:, 0, 0], true[:, k, 1] - true[:, 0, 1], lw=0.8, color=c, label=f"S{k} (true)")
ax.plot([0], [0], "ko", ms=4)
ax.set_aspect("equal", adjustable="datalim")
ax.set_xlabel("table a = x (m)")
ax.set_ylabel("table b = z (m)")
ax.set_title("relative to S0: camera (dots) and truth")
ax.legend(fontsize="small")

ax = axes[0, 1]
ax.plot(np.asarray(rec.nu_g), np.asarray(rec.tether_distances_m[:, 0]) / tbp.rest_length_m, lw=0.7, label="testbed $d_{g01}/L_{g0}$ (measured)")
ax.plot(nu_ref, np.asarray(ref.tether_distances_m[:, 0]) / orbit.rest_length_m, lw=0.7, ls="--", label="orbit $d_{01}/L_0$")
ax.set_xlabel(r"$\nu = \Omega t$ (rad)")
ax.set_ylabel("distance / rest length")
ax.legend(fontsize="small")

ax = axes[0, 2]
ax.plot(np.asarray(rec.nu_g), np.asarray(rec.spin_ratio), lw=0.7, label="testbed (finite differences of the camera angle)")
ax.plot(nu_ref, np.asarray(ref.spin_ratio), lw=0.7, ls="--", label="orbit")
ax.set_xlabel(r"$\nu = \Omega t$ (rad)")
ax.set_ylabel(r"$\omega/\Omega$")
ax.legend(fontsize="small")

t_s = np.asarray(rec.t_s)
window = int(round(rig.camera_rate_hz))                       # 1 s moving average (25 frames)
smooth = lambda x: np.convolve(x, np.ones(window) / window, mode="same")
for ax, body in zip(axes[1, :2], (0, 1)):
    for axis, name, colour in ((0, "a", "C0"), (1, "b", "C1")):
        command = np.asarray(rec.command_N[:, body, axis]) * 1e3
        ax.plot(t_s, command, lw=0.3, color=colour, alpha=0.25)
        ax.plot(t_s, smooth(command), lw=1.2, color=colour, label=f"command {name} (1 s mean)")
        ax.plot(t_s, smooth(np.asarray(rec.thrust_N[:, body, axis]) * 1e3), lw=0.9, ls="--", color="k" if axis else "0.5",
                label=f"thrust {name} (1 s mean)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("force (mN)")
    ax.set_title(f"S{body}: equivalent force commanded (faint: per frame) vs delivered", fontsize="medium")
    ax.legend(fontsize="small", ncol=2)

ax = axes[1, 2]
sel = (t_s >= 20.0) & (t_s <= 30.0)
ax.step(t_s[sel], np.asarray(rec.valve_open[sel, 1, 1]), where="post", lw=0.8, label="S1, axis b")
ax.step(t_s[sel], np.asarray(rec.valve_open[sel, 1, 0]), where="post", lw=0.8, label="S1, axis a")
ax.set_xlabel("t (s)")
ax.set_ylabel("valve-open fraction of each frame")
ax.set_title("PWPF pulses (zoom 20-30 s)")
ax.legend(fontsize="small")
fig.suptitle(f"virtual experiment, situation 1, theta0 = 0, omega0/Omega = {w0:g}, {DURATION_S:.0f} s: class '{rec.motion_class}'")
show("testbed_experiment")

# %% [markdown]
# ### The modulator's static characteristics
#
# Closed forms (`pwpf.static_characteristics`) against a run of the discrete modulator at
# the rig's control rate (`pwpf.measure_characteristics`), for constant commands
# `r = F/F_on`. The duty cycle (the mean force) agrees; the pulse frequency of the discrete
# modulator falls below the continuous closed form near its peak, where pulses last only a
# few 4 ms control periods and every switch is quantised to that grid.

# %%
r = np.linspace(0.0, 1.1, 45 if SMOKE else 221)
closed = pwpf.static_characteristics(rig.pwpf, r)
measured = pwpf.measure_characteristics(rig.pwpf, r, dt_s=rig.control_period_s, duration_s=20.0)
fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), constrained_layout=True)
axes[0].plot(r, np.asarray(closed.duty_cycle), label="closed form")
axes[0].plot(r, np.asarray(measured.duty_cycle), ".", ms=3, label=f"discrete, dt = {rig.control_period_s * 1e3:g} ms")
axes[0].plot(r, np.clip(r, 0, 1), "k:", lw=0.6, label="ideal")
axes[0].set_xlabel("command r = F/F_on")
axes[0].set_ylabel("duty cycle")
axes[0].legend(fontsize="small")
axes[1].plot(r, np.asarray(closed.frequency_hz), label="closed form")
axes[1].plot(r, np.asarray(measured.frequency_hz), ".", ms=3, label="discrete")
axes[1].set_xlabel("command r = F/F_on")
axes[1].set_ylabel("pulse frequency (Hz)")
axes[1].legend(fontsize="small")
print(f"dead zone r < {float(rig.pwpf.dead_zone):.4f}, saturation r > {float(rig.pwpf.saturation):.4f}, "
      f"shortest pulse {float(rig.pwpf.min_on_time_s) * 1e3:.1f} ms")
show("testbed_comparison")

# %% [markdown]
# ### Does the table see the orbit's motion class?
#
# Class of the orbital run over the same true-anomaly horizon (docs/model.md §7 rules on the
# `simulate` record, `testbed.classify_trajectory`) against the class the virtual
# experiment reads from its camera record. (Full run: the classes agree on all 13 spin
# rates of `[-4.5, 4.5]`, with the formation in view of the camera throughout.)

# %%
rows = []
for w in COMPARE_OMEGA:
    try:
        r_exp = testbed.run_experiment(rig, 1, 0.0, float(w), duration_s=DURATION_S, key=1)
        exp_class, in_view = r_exp.motion_class, r_exp.in_view
    except ValueError as err:   # e.g. the valves cannot deliver the peak equivalent force
        exp_class, in_view = f"refused: {err}"[:60], False
    tr = lj.simulate(orbit, 1, 0.0, float(w), orbits=DURATION_S / tbp.orbital_period_s)
    orb_class, _ = testbed.classify_trajectory(tr)
    rows.append({"omega0/Omega": float(w), "orbit (same nu horizon)": orb_class, "virtual experiment": exp_class, "in view": in_view})
pd.DataFrame(rows).set_index("omega0/Omega")

# %% [markdown]
# ## 3. Deviation budget
#
# Each imperfection alone, measured against the ideal loop (continuous thrust from the
# exact state, constant mass): `max_position` is the largest deviation of S1 about S0 in
# units of `L_g0`, `final_angle_rad` the angle error at the end. `integration` is the
# reference loop itself against the adaptive solve (RK4 at 250 Hz), `noise` is measured
# on top of `sampling`, `all` is the full experiment.

# %%
budgets = {}
for name, w in BUDGET_CASES.items():
    budgets[name] = pd.DataFrame(testbed.deviation_budget(rig, 1, 0.0, w, duration_s=DURATION_S, key=0)).T
budget = pd.concat(budgets, axis=1)
fig, ax = plt.subplots(figsize=(8, 3.6), constrained_layout=True)
budget.xs("max_position", axis=1, level=1).plot.bar(ax=ax, logy=True, rot=0)
ax.set_ylabel(r"max position deviation / $L_{g0}$")
ax.set_title(f"deviation budget, situation 1, theta0 = 0, {DURATION_S:.0f} s")
show("testbed_budget")
budget.style.format("{:.2e}")

# %% [markdown]
# **Reading the budget.** For the pendulum-like run the valves dominate: the PWPF
# modulator delivers the equivalent force only on average, with a dead zone and a static
# error of about 1 % of the 0.15 N thrust (see its static characteristics above). The
# gas-driven mass drift (`K_bar` moves by -2.5 % .. +2.7 % over a run) comes second;
# camera sampling, latency and finite-difference velocities cost far less, and camera
# noise is about the size of the integration reference itself. The total stays near a
# tenth of the tether length over one emulated orbit, and the rig reproduces the class.
#
# The full-size run adds a spinning case (`omega0/Omega = -3`, 150 s) and there the order
# changes: sampling alone (25 Hz, 40 ms latency, backward-difference velocities in the
# Coriolis and centrifugal terms) leaves the spin 1.9 rad behind the ideal after 150 s, a
# position deviation of 1.6 `L_g0`, against 0.35 rad for the valves and 0.05 rad for the
# mass drift. The motion is still spinning (the class agrees), but a spin-phase comparison
# with the orbit would need a latency-compensated velocity estimate.

# %%
print(f"notebook total: {time.perf_counter() - T0:.0f} s (SMOKE = {SMOKE})")
