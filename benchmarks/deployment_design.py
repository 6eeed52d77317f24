"""Deployment by reel designed by gradient, against Kissel's law and bang-bang (docs/model.md §11.3).

Situation 1, the paper's formation (mother free), three starts near the local vertical at their
static stretch at 5 % of L0; the reels (one program for both tethers, at most ``L'_max = 5 m/s``)
should pay the formation out to ``L0`` in minimum time, into rest on the local vertical
(``w = 0``), the tethers taut. Rows:

- the program designed by `ltsf_jax.analyses.deployment.design_deployment` (optax Adam through
  the differentiable solve, robust over the three starts);
- its starting point, the S-curve over 2 orbits at the program's knots;
- Kissel's exponential law ``L' = c L`` at ``c = L'_max / L0`` (the fastest within the bound) and
  the bang-bang profile at ``L'_max`` (`baselines`), both stopping at ``L0``.

Every figure comes from `ltsf_jax.simulate` at its defaults (`deployment_figures`), judged over
a quarter orbit after the payout. Also prints the designed loss's reverse-mode gradient against
central finite differences, and with ``--plot PATH`` draws the nominal start's runs
(`ltsf_jax.plotting.deployment`).

    python benchmarks/deployment_design.py [--iterations 300] [--plot docs/figures/deployment.png] [--smoke]
"""

from __future__ import annotations

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.analyses.deployment import (  # noqa: E402
    DeploymentGoal,
    baselines,
    deployment_figures,
    design_deployment,
    design_record,
    initial_design,
    loss_terms,
    schedule_of,
)


def gradient_check(p, goal, design):
    """Largest difference between the reverse-mode gradient and central differences (h = 1e-5),
    over the largest central difference, with the design's own solves (rtol 1e-7)."""
    record = design_record(p, goal)
    unit = p.length_unit_m * p.orbit_rate_rad_s
    loss = jax.jit(lambda x: loss_terms(x, record, goal, unit)["loss"])
    x, h = jnp.asarray(design), 1e-5
    grad = np.asarray(jax.jit(jax.grad(lambda x: loss_terms(x, record, goal, unit)["loss"]))(x))
    fd = np.array([(loss(x.at[i].add(h)) - loss(x.at[i].add(-h))) / (2 * h) for i in range(x.size)])
    return float(np.max(np.abs(grad - fd)) / np.max(np.abs(fd)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=300, help="optimiser steps (default 300)")
    ap.add_argument("--plot", default=None, help="write the figure of the nominal start's runs here")
    ap.add_argument("--smoke", action="store_true", help="three steps of a small design (a check that it runs)")
    args = ap.parse_args()
    p = lj.FormationParams()
    goal, initial_orbits = DeploymentGoal(), 2.0
    if args.smoke:
        goal = DeploymentGoal(start_fraction=0.5, knots=4, starts=((0.0, 0.0),), coast_orbits=0.05, max_rate_m_s=8.0)
        args.iterations, initial_orbits = 3, 0.5
    W = p.orbit_rate_rad_s
    t0 = time.perf_counter()
    design = design_deployment(p, goal, iterations=args.iterations, initial_orbits=initial_orbits)
    seconds = time.perf_counter() - t0
    h = design.history
    print(f"design: {h['loss'].size} Adam steps in {seconds:.0f} s; loss {h['loss'][0]:.3f} -> {h['loss'].min():.3f} "
          f"(at step {int(np.argmin(h['loss']))})")
    for where, x in (("the start", initial_design(goal, initial_orbits)), ("the design", design.design)):
        print(f"gradient against central differences (h = 1e-5) at {where}: "
              f"{gradient_check(p, goal, x):.1e} largest relative difference", flush=True)
    rows = {"designed": design.schedule, f"S-curve over {initial_orbits:g} orbits (the start)":
            schedule_of(initial_design(goal, initial_orbits), goal, p)}
    rows.update(baselines(p, goal))
    print(f"\n{time.strftime('%Y-%m-%d')}: from {goal.start_fraction:g} L0 to {goal.final_fraction:g} L0, "
          f"L'_max = {goal.max_rate_m_s:g} m/s, target w = {goal.target_spin:g}, starts {goal.starts}, "
          f"judged over {goal.coast_orbits:g} orbit after the payout\n")
    print("| program | time (orbits) | peak rate (m/s) | peak tension (N) | least strain | slack samples "
          "| mean w per start | mean spin error | worst |")
    print("|---|---|---|---|---|---|---|---|---|")
    runs = {}
    for name, sched in rows.items():
        f = deployment_figures(p, sched, goal)
        spins = ", ".join(f"{w:+.3f}" for w in f["final_spins"])
        print(f"| {name} | {f['time_orbits']:.3f} | {f['peak_rate_m_s']:.2f} | {f['peak_tension_N']:,.0f} | "
              f"{f['least_strain']:.2e} | {100 * f['slack_share']:.1f} % | {spins} | {f['spin_error']:.3f} | "
              f"{f['worst_spin_error']:.3f} |", flush=True)
        if not name.startswith("S-curve"):
            orbits = sched.duration_s * W / (2 * np.pi) + goal.coast_orbits
            runs[name] = lj.simulate(p, 1, *goal.starts[0], orbits=orbits, reel=sched, prestretch=True,
                                     n_save=int(2000 * orbits) + 1)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        axes = lj.plotting.deployment(runs, target=goal.target_spin)
        axes[0].set_title(f"Deployment by reel from {goal.start_fraction:g} L0, start {goal.starts[0]}, "
                          f"|L'| <= {goal.max_rate_m_s:g} m/s")
        plt.gcf().savefig(args.plot, dpi=110)
        print(f"\nwrote {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
