"""Deployment by reel from 5 % of L0 to L0 (docs/model.md §11): the classical laws, measured.

Situation 1, the paper's formation (mother free), each start on the local vertical with a
small libration; the reel runs the exponential law ``L' = c L`` (Kissel's rate law) or the
bang-bang profile at the rate bound, then holds; every run is `ltsf_jax.simulate` at its
defaults, to the schedule's end plus half an orbit. Prints, per law: deployment time
(orbits), peak reel rate (m/s), peak tension (N), least strain, the share of samples with a
slack tether, and the final libration energy ``alpha'^2 + 3 sin^2 alpha`` and spin.

    python benchmarks/deployment_baselines.py [--smoke]
"""

from __future__ import annotations

import argparse
import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.physics.reel import ReelSchedule  # noqa: E402

STARTS = ((0.0, 0.0), (0.1, 0.05), (-0.1, -0.05))


def measure(p, schedule, settle_orbits, starts, n_save):
    W = p.orbit_rate_rad_s
    orbits = schedule.duration_s * W / (2 * math.pi) + settle_orbits
    rows = []
    for theta0, omega0 in starts:
        tr = lj.simulate(p, 1, theta0, omega0, orbits=orbits, reel=schedule, n_save=n_save)
        strain = np.asarray(tr.segment_strains)
        alpha, spin = float(np.asarray(tr.angle_rad)[-1]), float(np.asarray(tr.spin_ratio)[-1])
        rows.append((bool(tr.success), int(tr.num_steps), float(np.max(np.asarray(tr.segment_tensions_N))),
                     float(strain.min()), float(np.mean(np.any(strain < 0, axis=1))),
                     spin**2 + 3 * math.sin(alpha) ** 2, spin))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="one start, a short schedule (a check that it runs)")
    args = ap.parse_args()
    p = lj.FormationParams()
    L0, W = p.rest_length_m, p.orbit_rate_rad_s
    start = 0.05 * L0
    laws = {
        "exponential c = 0.5 Omega": ReelSchedule.exponential(start, L0, 0.5 * W),
        "exponential c = 0.25 Omega": ReelSchedule.exponential(start, L0, 0.25 * W),
        "bang-bang at 0.5 L0 Omega": ReelSchedule.bang_bang(start, L0, 0.5 * L0 * W),
    }
    starts, settle, n_save = STARTS, 0.5, 4001
    if args.smoke:
        laws = {"bang-bang at 5 L0 Omega": ReelSchedule.bang_bang(0.9 * L0, L0, 5 * L0 * W)}
        starts, settle, n_save = STARTS[:1], 0.02, 101
    print(f"# {time.strftime('%Y-%m-%d')}, python benchmarks/deployment_baselines.py; starts (theta0, omega0/Omega) = {starts}")
    print("| law | time (orbits) | peak rate (m/s) | peak tension (N) | least strain | slack samples | final libration | final spin | steps | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, sch in laws.items():
        t = time.perf_counter()
        rows = measure(p, sch, settle, starts, n_save)
        s = time.perf_counter() - t
        ok, steps, T, eps, slack, lib, spin = zip(*rows)
        assert all(ok), name
        print(f"| {name} | {sch.duration_s * W / (2 * math.pi):.3f} | {sch.peak_rate_m_s:.2f} | {max(T):.4g} | "
              f"{min(eps):.3g} | {np.mean(slack):.0%} | {np.mean(lib):.3g} | {max(spin, key=abs):+.3f} | "
              f"{int(np.median(steps))} | {s:.0f} |")


if __name__ == "__main__":
    main()
