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
# # 01 — Reproduce the paper's figures and tables
#
# Every numerical figure and table of the study of a linear tethered satellite formation
# (LTSF: mother S0, sub-satellites S1 and S2 on elastic, tension-only tethers, circular
# orbit), made with `ltsf_jax`. The model and its conventions: `docs/model.md` (in the repository root).
#
# 1. Domain maps (pendulum-like / spinning / irregular) over `(theta0, omega0/Omega)` for
#    the three situations (docs/model.md §7).
# 2. `|lambda|_max` of the Poincaré map against `omega0/Omega` at `theta0 = 0`,
#    situations 1 and 2 (docs/model.md §6).
# 3. A pendulum-like, an irregular and a spinning example: trajectory in the plane,
#    Poincaré points, `d01`/`d02` and `omega/Omega` against the true anomaly `nu`.
# 4. Tables 2–4: critical `|omega0/Omega|` at `theta0 = 0` for both signs of `omega0`,
#    with the published situation-1 values beside ours.
#
# **Sizes.** The committed `.ipynb` is the full-size run (its first output line says so).
# `SMOKE` (environment variable `LTSF_SMOKE`, default `1`) shrinks grids and horizons so the
# notebook runs in about two minutes on 2 CPU cores (the tests do that); smoke results are
# *not* the paper's: with a 2-orbit horizon far fewer runs have time to become irregular,
# and the critical values move.
#
# **Full size** (`LTSF_SMOKE=0 python notebooks/run.py 01_reproduce_paper`), the paper's
# settings as stated in docs/model.md §7: horizon **10 orbital periods**, collapse threshold
# **0.95 L0**, unstretched start (docs/model.md §4), domain maps on **37 x 97** points,
# `theta0` in `[-1.5, 1.5]` rad (step 1/12) and `omega0/Omega` in `[-6, 6]` (step 0.125),
# adaptive Tsit5 at rtol 1e-8 (the default; the faster splitting is not used for figures),
# `|lambda|_max` on **48** points of `omega0/Omega` in `[-6, -0.125]`, examples over
# 10 orbits, critical values bracketed to **1e-3**. The full run takes about 10 minutes on
# 2 cores (measured 2026-12-17: maps 3.5 min, `|lambda|_max` 45 s, tables 4.6 min).
# It also writes its figures into `docs/figures/` for `docs/figures.md`.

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
from ltsf_jax import plotting
from ltsf_jax.analyses.taut import shown

SMOKE = os.environ.get("LTSF_SMOKE", "1") == "1"

if SMOKE:
    ORBITS = 2.0                                   # horizon of maps, examples and tables
    THETA0 = np.linspace(-1.4, 1.4, 5)             # domain-map grid
    OMEGA = np.linspace(-6.0, 6.0, 13)
    LAMBDA_OMEGA = np.linspace(-6.0, -0.5, 6)      # |lambda|_max curve
    CV = dict(tol=0.02, points=9, step=0.1, scan_step=0.02)  # critical_values: bracket width, runs per round, scans
    CO = dict(tol=0.02, points=9, step=0.1, scan_step=0.02)  # critical_omega
    TABLE_SITUATIONS = (1,)                        # gradient-vs-bisection table
else:
    ORBITS = 10.0
    THETA0 = np.linspace(-1.5, 1.5, 37)            # the paper's resolution or finer: 37 x 97
    OMEGA = np.linspace(-6.0, 6.0, 97)
    LAMBDA_OMEGA = np.linspace(-6.0, -0.125, 48)
    CV = dict(tol=1e-3)                            # the library defaults: 0.05 scan, 0.005 fringe scan, 31 runs per round
    CO = dict(tol=1e-3)
    TABLE_SITUATIONS = (1, 2, 3)

params = lj.FormationParams()      # paper defaults (docs/model.md §1): m = 20 t, L0 = 10 km, EA = 2 MN, Omega = 1.09e-3 rad/s
print(f"{'smoke' if SMOKE else 'full'} size (SMOKE = {SMOKE}): horizon {ORBITS:g} orbits, maps {THETA0.size} x {OMEGA.size}, "
      f"{LAMBDA_OMEGA.size} points of |lambda|_max")
print(params)
print("groups:", params.groups)
T0 = time.perf_counter()


def show(name):
    """Draw the current figure; at full size also save it as docs/figures/NAME.png (docs/figures.md)."""
    if not SMOKE:
        os.makedirs("../docs/figures", exist_ok=True)
        plt.gcf().savefig(f"../docs/figures/{name}.png", dpi=100)
    plt.show()

# %% [markdown]
# ## 1. Domain maps (situations 1–3)
#
# One batched, vmapped solve per situation (`lj.sweep`); each grid point is classified
# by the rules of docs/model.md §7 from diagnostics accumulated on every accepted step. Dashed
# lines are the rigid-dumbbell separatrices: `|omega0| = sqrt(3) Omega` in the orbital
# plane (situation 1) and `2 Omega` out of the plane (situation 2). Situations 2 and 3
# hold the mother on the orbit (docs/model.md §3); situation 1 leaves all three bodies free.

# %%
maps = {}
fig, axes = plt.subplots(1, 3, figsize=(16, 4.6), constrained_layout=True)
for ax, situation in zip(axes, (1, 2, 3)):
    t = time.perf_counter()
    maps[situation] = lj.sweep(params, situation, THETA0, OMEGA, orbits=ORBITS, progress=False)
    plotting.domain_map(maps[situation], ax=ax)
    print(f"situation {situation}: {THETA0.size * OMEGA.size} runs in {time.perf_counter() - t:.1f} s")
for ax, limit in ((axes[0], math.sqrt(3.0)), (axes[1], 2.0)):
    for s in (-1, 1):
        ax.axvline(s * limit, color="k", ls="--", lw=0.8)
show("domain_maps")

# %%
# Share of each class per situation (the maps in numbers).
rows = {}
for situation, ds in maps.items():
    motion = np.asarray(ds["motion"]).ravel()
    rows[f"situation {situation}"] = {m.label: float(np.mean(motion == int(m))) for m in lj.Motion}
pd.DataFrame(rows).T.style.format("{:.0%}")

# %% [markdown]
# ## 2. `|lambda|_max` against `omega0/Omega` (`theta0 = 0`, situations 1 and 2)
#
# At each `omega0` a Gauss–Newton iteration on the exact Poincaré-map Jacobian finds the
# periodic orbit near the pre-stretched start (`lj.lambda_max_curve`, reduced 4-state
# model, mother held); `|lambda|_max` is the largest multiplier modulus (P23). Hollow
# markers: Newton did not converge or the orbit goes slack.

# %%
t = time.perf_counter()
curves = [lj.lambda_max_curve(params, situation, LAMBDA_OMEGA) for situation in (1, 2)]
print(f"{2 * LAMBDA_OMEGA.size} periodic orbits in {time.perf_counter() - t:.1f} s")
fig, axes = plt.subplots(1, 2, figsize=(13, 4), constrained_layout=True)
for ax in axes:
    plotting.lambda_max_curve(curves, ax=ax, labels=["situation 1", "situation 2"])
axes[0].set_ylim(0.99, 1.01)
axes[0].set_title(r"$|\lambda|_{\max}$, $\theta_0 = 0$: the paper's linear axis (points off scale are not shown)")
axes[1].set_yscale("log")
axes[1].set_title("the same on a log axis, every point")
show("lambda_max")
pd.DataFrame({
    "omega0/Omega": np.asarray(LAMBDA_OMEGA),
    **{f"|lambda|_max s{c.situation}": np.asarray(c.lambda_max) for c in curves},
    **{f"converged & taut s{c.situation}": np.asarray(c.converged & c.taut) for c in curves},
})

# %% [markdown]
# The system is conservative (a Jacobi integral exists in the rotating frame), so every
# multiplier of a taut periodic orbit lies on the unit circle or comes in a reciprocal
# pair with one at 1: on the taut family `|lambda|_max = 1` to within `1e-6`, i.e.
# *undecided at first order* by P23 — neutrally stable, not asymptotically stable. Where
# the family leaves the taut region the Newton iteration meets the slack kink and no taut
# orbit is found: in the full run, situation 2 for `omega0/Omega` in `[-2.125, -1.75]`
# (between the rigid values `sqrt(3)` of the 60° turning point and `sqrt(5)`, see
# `ltsf_jax.boundary`; one NaN there is not drawn) and situation 1 at `-1.625` (inside its
# irregular band). Such points are drawn hollow; their `|lambda|_max` is not a verdict.

# %% [markdown]
# ## 3. Pendulum-like, irregular and spinning examples (situation 1, `theta0 = 0`)
#
# `lj.simulate` (full 18-state model, free mother, unstretched start) for three spin
# rates below, between and above the critical values; Poincaré points of the section
# `x = 0, z > 0` (both crossing directions) from `lj.poincare_points` on the same model.
# The class is the one the sweep gives for the same initial condition and horizon.

# %%
EXAMPLES = {"pendulum-like": -1.0, "irregular": -1.65, "spinning": -2.5}
w_examples = np.array(list(EXAMPLES.values()))
check = lj.sweep(params, 1, np.zeros(3), w_examples, orbits=ORBITS, paired=True, progress=False)
classes = [lj.Motion(int(c)).label for c in np.asarray(check["motion"])]
section = lj.poincare_points(params, 1, np.zeros(3), w_examples, orbits=ORBITS, direction=0,
                             model="full", max_points=256)

for k, (name, w) in enumerate(EXAMPLES.items()):
    traj = lj.simulate(params, 1, 0.0, w, orbits=ORBITS)
    fig = plt.figure(figsize=(15, 4.2), constrained_layout=True)
    gs = fig.add_gridspec(2, 3, width_ratios=[1, 1, 1.6])
    plotting.trajectory_plane(traj, fig.add_subplot(gs[:, 0]))
    ax_p = fig.add_subplot(gs[:, 1])
    n = int(section.count[k])
    pts, dirs = np.asarray(section.points[k, :n]), np.asarray(section.directions[k, :n])
    for d, marker in ((-1, "o"), (1, "^")):
        sel = dirs == d
        ax_p.plot(pts[sel, 1] / 1e3, pts[sel, 2], marker, ms=4, mfc="none", label=f"direction {d:+d}")
    ax_p.set_xlabel("z (km)")
    ax_p.set_ylabel("z' (m/s)")
    ax_p.set_title(f"Poincaré points ({n}), x = 0, z > 0")
    ax_p.legend(fontsize="small")
    ax1 = fig.add_subplot(gs[0, 2])
    plotting.distances_and_spin(traj, [ax1, fig.add_subplot(gs[1, 2], sharex=ax1)])
    fig.suptitle(f"{name} example: omega0/Omega = {w:g}, {ORBITS:g} orbits -> classified '{classes[k]}'")
    show(f"example_{name.split('-')[0]}")

# %% [markdown]
# ## 4. Tables 2–4: critical `|omega0/Omega|` at `theta0 = 0`
#
# *Pendulum limit*: the first `|omega0/Omega|` at which the motion stops being
# pendulum-like; *spinning onset*: from which on it is spinning. Two starts:
#
# - **paper start** (unstretched tethers, docs/model.md §4): `lj.critical_values`, batched grid
#   bisection of the class change;
# - **pre-stretched start**: `lj.critical_omega`, both by class bisection and by the
#   gradient method (safeguarded Newton on a smooth taut-boundary indicator, exact
#   derivatives by `jax.jvp` through the solve; its value is the *taut boundary*, accepted
#   where class runs at the root ± 0.02 straddle the class change). A `*` marks a gradient
#   search that fell back to the class boundary because the taut boundary is not where the
#   classes change.
#
# Where the classes alternate cell by cell (a chaotic fringe), the boundary is *fragmented*
# and the table shows the onset interval `[first of the new class, last of the old]`
# instead of a number.
#
# Published (situation 1, `omega0 < 0`): pendulum-like below **1.33**, spinning above **1.83**.

# %%
PUBLISHED = {(1, -1): (1.33, 1.83)}

rows = []
for situation in (1, 2, 3):
    for sign in (-1, 1):
        t = time.perf_counter()
        cv = lj.critical_values(params, situation, sign=sign, orbits=ORBITS, **CV)
        published = PUBLISHED.get((situation, sign), (np.nan, np.nan))
        row = {("situation", ""): situation, ("sign", ""): "-" if sign < 0 else "+",
               ("paper start", "pendulum"): shown(cv.pendulum)[0] if not cv.pendulum.fragmented else shown(cv.pendulum)[1],
               ("paper start", "spinning"): shown(cv.spinning)[0] if not cv.spinning.fragmented else shown(cv.spinning)[1],
               ("published", "pendulum"): published[0], ("published", "spinning"): published[1]}
        if situation in TABLE_SITUATIONS:
            for method in ("bisection", "gradient"):
                r = lj.critical_omega(params, situation, sign=sign, orbits=ORBITS, method=method, **CO)
                for s in (r.pendulum, r.spinning):
                    value, where = shown(s)
                    row[(f"pre-stretched, {method}", s.boundary)] = (where if s.fragmented else value) + ("*" if method == "gradient" and s.method != "gradient" else "")
                    if method == "gradient" and s.note:
                        print(f"situation {situation}, sign {sign:+d}, {s.boundary}: {s.note}")
        row[("time (s)", "")] = round(time.perf_counter() - t, 1)
        rows.append(row)
table = pd.DataFrame(rows)
table.columns = pd.MultiIndex.from_tuples(table.columns)
table = table.set_index([("situation", ""), ("sign", "")])
table.index.names = ["situation", "sign"]
table.style.format(precision=4, na_rep="-").format(precision=1, subset=[("time (s)", "")])

# %% [markdown]
# ### Discussion
#
# Read at full size (10 orbits, brackets of 1e-3; the same numbers as
# `ltsf table --situation N`). A number is a clean class change (or, in the gradient column,
# the taut boundary); an interval `[a, b]` is a fragmented boundary, from the first value of
# the new class to the last value of the old one, with the new class's share between them
# (docs/model.md §7.2). `*`: the gradient search fell back to the class boundary.
#
# - **Situation 1, `omega0 < 0` against the paper.** From the paper's start the pendulum
#   limit is a clean change at 1.3456 and the spinning onset at 1.8256, against the
#   published 1.33 and 1.83: the onset agrees to 0.004, the limit is 0.016 higher. The
#   classes are finite-time, threshold-based labels (10 orbits, collapse below 0.95 `L0`)
#   and the paper gives neither its integrator nor its tolerance, so differences of this
#   size at the edge of an irregular zone are expected; both values lie on the same sides
#   of the rigid separatrix `sqrt(3) = 1.732`, with the irregular band between them.
# - **Sign of `omega0`.** Coriolis coupling makes situation 1 asymmetric: turning against
#   the orbit (`omega0 > 0`) the pendulum limit barely moves (an interval of width 0.002),
#   but the spinning onset is a fragmented fringe from about 2.84 to 3.79, half of it
#   spinning: there the classes alternate cell by cell and no single onset exists at this
#   horizon. Situations 2 and 3 are symmetric in the sign, as they should be.
# - **Situation 2** reproduces the rigid out-of-plane values from the pre-stretched start:
#   a tether goes slack at the 60° turning point of a swing beyond `sqrt(3) = 1.732` (class
#   change 1.7298, taut boundary 1.7278) and at the top of a spin below `sqrt(5) = 2.236`
#   (2.2354 and 2.2360). The unstretched start excites the tether's radial mode (amplitude
#   = static stretch, docs/model.md §4), which widens the irregular band on both sides and
#   fragments both boundaries (near 1.668 and 2.28–2.30).
# - **Situation 3** has no pendulum-like motion at `theta0 = 0` (in-plane gravity
#   compresses the tether), and a spin keeps it taut from the balance of (P27),
#   `omega0^2 L0 = G + T`, which is `|omega0| = Omega` for a taut tether at rest length:
#   the class change is at 1.0002 (paper start) and 1.0001 (pre-stretched).
# - **Gradient vs bisection.** The gradient value is the *taut* boundary (first slack),
#   which lies a little on the regular side of the class change, because brief slack that
#   does not collapse a tether still counts as regular; it is accepted where class runs
#   0.02 either side of it straddle the class change. It falls back (`*`) where the taut
#   boundary is not next to the class change (situation 1, `omega0 > 0`, spinning: the
#   indicator's root is at 4.45, deep in the spinning domain) or where no class change
#   exists (situation 3, pendulum). It is not faster than the batched class bisection on a
#   CPU (`benchmarks/README.md`, "Critical values"); it gives a smooth root with exact
#   derivatives (notebook 03, sensitivities).

# %%
print(f"notebook total: {time.perf_counter() - T0:.0f} s (SMOKE = {SMOKE})")
