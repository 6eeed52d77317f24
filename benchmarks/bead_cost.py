"""What tethers with mass cost (docs/model.md §10), against the beads per tether.

- One 10-orbit `simulate` run of situation 1 (paper defaults, mother free, a spin from the
  pre-stretched start), tethers of ``--ratio`` of a satellite each, on the diffrax path
  (Tsit5, rtol 1e-8):

      python benchmarks/bead_cost.py [--beads 0,2,4,8,16] [--orbits 10] [--ratio 0.01]

  One table: beads, bodies, the fastest segment mode over Omega (the stiffness that sets
  the steps), accepted steps, wall time of a second call (compiled), and the ratio to the
  massless run measured in the same process.

- ``--steps 6000,8000,...,64000``: the splitting's classes against its step, on an 8 x 16
  grid over ``--orbits`` (use 1) with 8 beads per tether of ``--ratio`` (use 0.1), against
  the largest count; ``--with-tsit5`` adds Tsit5 at rtol 1e-8 (about 5 minutes more, most of
  it its compile).

- ``--map N``: an ``N x N`` situation-1 map instead (``theta0 in [-1.5, 1.5]``,
  ``omega0/Omega in [-6, 6]``, unstretched start) through the batched loop, with each bead
  count's default solver (the splitting at ``h omega_max = 1.5``; the massless map with
  both Tsit5 and the splitting at 1024 steps per orbit). Wall time includes the compile;
  the ratio is to the massless splitting map of the same run.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import dataclasses  # noqa: E402

import equinox as eqx  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.analyses.classify import classify  # noqa: E402
from ltsf_jax.solvers.batch import run_points  # noqa: E402
from ltsf_jax.solvers.diagnostics import Diagnostics  # noqa: E402
from ltsf_jax.solvers.record import resolve_loop  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--beads", default="0,2,4,8,16", help="beads per tether, comma-separated (default 0,2,4,8,16)")
    parser.add_argument("--orbits", type=float, default=10.0, help="horizon in orbits (default 10)")
    parser.add_argument("--ratio", type=float, default=0.01, help="each tether's mass over a satellite's (default 0.01)")
    parser.add_argument("--theta0", type=float, default=0.3)
    parser.add_argument("--omega", type=float, default=-2.0)
    parser.add_argument("--map", type=int, default=0, metavar="N", help="time an N x N map instead (default: one run)")
    parser.add_argument("--steps", default="", help="the splitting's steps per orbit to compare (see above)")
    parser.add_argument("--with-tsit5", action="store_true", help="with --steps: Tsit5 as well")
    args = parser.parse_args(argv)
    if args.steps:
        return step_classes(args)
    if args.map:
        return map_cost(args)
    rows, base = [], None
    for beads in (int(b) for b in args.beads.split(",")):
        p = lj.FormationParams(tether_mass_kg=args.ratio * lj.FormationParams().mass_kg if beads else 0.0)
        kw = dict(orbits=args.orbits, prestretch=True, beads=beads, n_save=int(40 * args.orbits) + 1)
        lj.simulate(p, 1, args.theta0, args.omega, **kw).positions_m.block_until_ready()  # compiles
        t = time.perf_counter()
        tr = lj.simulate(p, 1, args.theta0, args.omega, **kw)
        tr.positions_m.block_until_ready()
        seconds = time.perf_counter() - t
        base = seconds if beads == 0 else base
        m1, EA, L = p.masses_kg[1], p.axial_stiffnesses_N[0], p.rest_lengths_m[0]
        if beads:  # a bead between two segments of EA (beads + 1)/L: the chain's top mode ~ 2 sqrt(k/m_bead)
            k, m_bead = EA * (beads + 1) / L, args.ratio * m1 / beads
            fastest = 2.0 * math.sqrt(k / m_bead) / p.orbit_rate_rad_s
        else:
            fastest = math.sqrt(EA / (m1 * L)) / p.orbit_rate_rad_s
        J = np.asarray(tr.jacobi_m2_s2(p))
        rows.append((beads, tr.positions_m.shape[1], fastest, int(tr.num_steps), seconds, bool(tr.success),
                     float(np.max(np.abs(J - J[0])) / abs(J[0]))))
    print(f"Tethers with mass: one {args.orbits:g}-orbit simulate run, situation 1, tethers of {args.ratio:g} "
          f"satellite each, ({args.theta0:g}, {args.omega:g}) pre-stretched, Tsit5 rtol 1e-8 "
          f"({time.strftime('%Y-%m-%d')}, {jax.devices()[0].platform}, `python benchmarks/bead_cost.py`)\n")
    print("| beads | bodies | fastest mode / Omega | steps | s | x massless | solved | Jacobi drift |")
    print("|---|---|---|---|---|---|---|---|")
    for beads, bodies, fastest, steps, seconds, ok, drift in rows:
        ratio = f"{seconds / base:.1f}" if base else "-"
        print(f"| {beads} | {bodies} | {fastest:.0f} | {steps} | {seconds:.1f} | {ratio} | {ok} | {drift:.1e} |")
    return 0


def step_classes(args) -> int:
    p = lj.FormationParams(tether_mass_kg=args.ratio * lj.FormationParams().mass_kg)
    th, om = np.linspace(-1.2, 1.2, 8), np.linspace(-3.0, 3.0, 16)
    runs = [("blanes_moan4", int(k)) for k in sorted(args.steps.split(","), key=int, reverse=True)]
    runs += [("tsit5", None)] if args.with_tsit5 else []
    rows, ref = [], None
    T, W = (a.ravel() for a in np.meshgrid(th, om, indexing="ij"))
    for solver, spo in runs:
        # below the step the library allows (CHAIN_STEP_MAX), the loop's settings are set by hand
        record = resolve_loop(p, 1, lj.RunOptions(orbits=args.orbits, beads=8, solver=solver))
        if spo:
            loop = dataclasses.replace(record.loop, steps_per_orbit=spo, max_steps=math.ceil(args.orbits * spo) + 2)
            record = eqx.tree_at(lambda r: r.loop, record, loop)
        run_points(record, T[:2], W[:2])  # compiles
        t = time.perf_counter()
        out = run_points(record, T, W)
        seconds = time.perf_counter() - t
        motion = np.asarray(classify(Diagnostics(**out)))
        ref = motion if ref is None else ref
        omega_max = 2.0 * math.sqrt(9 * 8 / args.ratio * p.kappa)  # 2 sqrt(k/m_bead), docs/model.md §10
        h = 2.0 * math.pi * omega_max / spo if spo else float("nan")
        lane_us = seconds / float(out["num_steps"].sum()) * 1e6
        rows.append((solver, spo, h, float(np.mean(motion == ref)), float(np.median(out["jacobi_drift"])),
                     int((out["status"] != 0).sum()), float(np.median(out["num_steps"])) / args.orbits, lane_us))
    print(f"The splitting's step on a chain: 8 x 16 situation-1 starts, {args.orbits:g} orbit(s), 8 beads per tether of "
          f"{args.ratio:g} satellite, against the first row ({time.strftime('%Y-%m-%d')}, {jax.devices()[0].platform}, "
          f"`python benchmarks/bead_cost.py --steps {args.steps} --orbits {args.orbits:g} --ratio {args.ratio:g}"
          f"{' --with-tsit5' if args.with_tsit5 else ''}`)\n")
    print("| solver | h omega_max | steps per orbit (median) | classes agree | median Jacobi drift | failed | us per lane-step |")
    print("|---|---|---|---|---|---|---|")
    for solver, spo, h, agree, drift, failed, per_orbit, lane_us in rows:
        print(f"| {solver} | {h:.2f} | {per_orbit:,.0f} | {100 * agree:.1f} % | {drift:.1e} | {failed} | {lane_us:.2f} |")
    return 0


def map_cost(args) -> int:
    th, om = np.linspace(-1.5, 1.5, args.map), np.linspace(-6.0, 6.0, args.map)
    rows, base = [], None
    for beads in (int(b) for b in args.beads.split(",")):
        p = lj.FormationParams(tether_mass_kg=args.ratio * lj.FormationParams().mass_kg if beads else 0.0)
        for solver in ("tsit5", "blanes_moan4") if beads == 0 else (None,):
            t = time.perf_counter()
            ds = lj.sweep(p, 1, th, om, orbits=args.orbits, beads=beads, solver=solver, progress=False)
            seconds = time.perf_counter() - t
            base = seconds if solver == "blanes_moan4" else base
            steps = "-" if ds.attrs["solver"] == "tsit5" else f"{ds.attrs['steps_per_orbit']:,}"
            failed = int((ds["status"] != 0).sum())
            rows.append((beads, 3 + 2 * beads, ds.attrs["solver"], steps, float(np.median(ds["num_steps"])), seconds, failed))
            print(rows[-1], file=sys.stderr, flush=True)
    print(f"Tethers with mass: a {args.map} x {args.map}, {args.orbits:g}-orbit situation-1 map, tethers of {args.ratio:g} "
          f"satellite each ({time.strftime('%Y-%m-%d')}, {jax.devices()[0].platform}, "
          f"`python benchmarks/bead_cost.py --map {args.map} --orbits {args.orbits:g} --ratio {args.ratio:g} "
          f"--beads {args.beads}`)\n")
    print("| beads | bodies | solver | steps per orbit | median steps per run | s | x massless splitting | failed |")
    print("|---|---|---|---|---|---|---|---|")
    for beads, bodies, solver, spo, steps, seconds, failed in rows:
        print(f"| {beads} | {bodies} | {solver} | {spo} | {steps:,.0f} | {seconds:.0f} | {seconds / base:.1f} | {failed} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
