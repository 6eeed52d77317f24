"""Spin-up by thrust designed by gradient, against the bang-off baseline (docs/model.md §12.1).

Situation 1, the paper's formation (mother free), three pendulum-like starts at their static
stretch; tangential thrust of at most ``F_max`` on both sub-satellites should bring the
formation into a spin at ``omega/Omega = -3`` in minimum time, the tethers taut. Rows:

- the program designed by `ltsf_jax.analyses.spin_up.design_spin_up` (optax Adam through the
  differentiable solve, robust over the three starts), and one designed for the nominal start
  ``(0, 0)`` alone;
- the bang-off baseline (`pumping_schedule`: full thrust while the swing moves the target's
  way, none while it swings back, found for the nominal start ``(0, 0)``);
- each as an on/off thruster's pulses through a PWPF modulator (``tau_m = 20 s``, sampled
  every second, ``F_on = F_max``);
- constant full thrust for the designed program's time (below the gravity gradient's
  largest torque, ``(3/2) m Omega^2 L0 = 356 N``, it only tilts the pendulum).

Every figure comes from `ltsf_jax.simulate` at its defaults (`spin_up_figures`). Also prints
the designed loss's reverse-mode gradient against central finite differences, and with
``--plot PATH`` draws the nominal start's runs (`ltsf_jax.plotting.spin_up`).

    python benchmarks/spin_up_design.py [--iterations 400] [--plot docs/figures/spin_up.png] [--smoke]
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
from ltsf_jax.analyses.spin_up import (  # noqa: E402
    SpinUpGoal,
    design_spin_up,
    initial_design,
    loss_terms,
    pumping_schedule,
    spin_up_figures,
    unit_forces_N,
)
from ltsf_jax.physics.thrust import ThrustSchedule  # noqa: E402
from ltsf_jax.solvers.record import resolve_diffrax  # noqa: E402


def gradient_check(p, goal, design):
    """Largest difference between the reverse-mode gradient and central differences (h = 1e-5),
    over the largest central difference, with the solves at rtol 1e-10: at the design's rtol
    1e-7 the differences near an optimum, where the gradient is small, are mostly the solve's
    noise (they change by half with the step)."""
    settings = dict(model="full", solver="tsit5", rtol=1e-10, atol=1e-11, prestretch=True, orbits=4.0)
    record = resolve_diffrax(p, 1, None, settings, defaults={}, time_varying=True)
    units = unit_forces_N(p)
    loss = jax.jit(lambda x: loss_terms(x, record, goal, units)["loss"])
    grad = np.asarray(jax.jit(jax.grad(lambda x: loss_terms(x, record, goal, units)["loss"]))(jnp.asarray(design)))
    x, h = jnp.asarray(design), 1e-5
    fd = np.array([(loss(x.at[i].add(h)) - loss(x.at[i].add(-h))) / (2 * h) for i in range(x.size)])
    return float(np.max(np.abs(grad - fd)) / np.max(np.abs(fd)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=400, help="optimiser steps (default 400)")
    ap.add_argument("--plot", default=None, help="write the figure of the nominal start's runs here")
    ap.add_argument("--smoke", action="store_true", help="three steps of a small design (a check that it runs)")
    args = ap.parse_args()
    p = lj.FormationParams()
    goal = SpinUpGoal()
    if args.smoke:
        goal = SpinUpGoal(target_spin=-2.5, max_force_N=500.0, knots=3, starts=((0.0, 0.0),), coast_orbits=0.05)
        args.iterations = 3
    W = p.orbit_rate_rad_s
    t0 = time.perf_counter()
    design = design_spin_up(p, goal, iterations=args.iterations, initial_orbits=0.4 if args.smoke else 1.0)
    seconds = time.perf_counter() - t0
    print(f"design: {args.iterations} Adam steps in {seconds:.0f} s; loss {design.history['loss'][0]:.3f} -> "
          f"{design.history['loss'].min():.3f}")
    for where, x in (("the start", initial_design(goal, 0.4 if args.smoke else 1.0)), ("the design", design.design)):
        print(f"gradient against central differences (h = 1e-5, rtol 1e-10) at {where}: "
              f"{gradient_check(p, goal, x):.1e} largest relative difference")
    modulator = lj.pwpf.PWPF(time_constant_s=20.0)
    rows = {"designed (continuous)": design.schedule}
    rows["designed, PWPF pulses"] = design.schedule.pulsed(modulator, goal.max_force_N, 1.0)
    if not args.smoke:
        alone = SpinUpGoal(starts=goal.starts[:1])
        rows["designed for (0, 0) alone"] = design_spin_up(p, alone, iterations=args.iterations).schedule
        t0 = time.perf_counter()
        rows["bang-off baseline"] = pumping_schedule(p, goal)
        print(f"baseline: fixed point in {time.perf_counter() - t0:.0f} s")
        rows["bang-off, PWPF pulses"] = rows["bang-off baseline"].pulsed(modulator, goal.max_force_N, 1.0)
    full = goal.max_force_N * np.sign(goal.target_spin)
    rows["constant full thrust"] = ThrustSchedule((0.0, design.schedule.duration_s), [(0.0, full)] * 2)
    print(f"\ntarget omega/Omega = {goal.target_spin:g}, F_max = {goal.max_force_N:g} N, starts {goal.starts}, "
          f"judged over {goal.coast_orbits:g} orbit after the program\n")
    print("| program | time (orbits) | peak force (N) | impulse per body (kN s) | peak tension (N) | least strain "
          "| final w per start | mean spin error | worst | ripple of w |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    runs = {}
    for name, sched in rows.items():
        f = spin_up_figures(p, sched, goal)
        spins = ", ".join(f"{w:+.3f}" for w in f["final_spins"])
        print(f"| {name} | {f['time_orbits']:.3f} | {f['peak_force_N']:.1f} | {f['impulse_N_s'] / 1e3:.0f} | "
              f"{f['peak_tension_N']:,.0f} | {f['least_strain']:.2e} | {spins} | {100 * f['spin_error']:.1f} % | "
              f"{100 * f['worst_spin_error']:.1f} % | {f['spin_ripple']:.3f} |", flush=True)
        if name in ("designed (continuous)", "bang-off baseline", "constant full thrust"):
            orbits = sched.duration_s * W / (2 * np.pi) + goal.coast_orbits
            runs[name] = lj.simulate(p, 1, *goal.starts[0], orbits=orbits, thrust=sched, prestretch=True)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        axes = lj.plotting.spin_up(runs, target=goal.target_spin)
        axes[0].set_title(f"Spin-up by thrust, start {goal.starts[0]}: |F| <= {goal.max_force_N:g} N")
        plt.gcf().savefig(args.plot, dpi=110)
        print(f"\nwrote {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
