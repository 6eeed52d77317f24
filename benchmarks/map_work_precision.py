"""Work-precision on a domain map: per-run error against time, adaptive Tsit5 vs the splitting.

`work_precision.py` times one taut start; a domain map's starts are unstretched, so their
tethers go slack and taut again and again (kinks of the tension law, docs/model.md §1), which caps
every method's order and amplifies errors. This runs the situation-1 map
(``--n`` x ``--n`` grid, theta0 in [-1.5, 1.5], omega0/Omega in [-6, 6], ``--orbits``)
through `ltsf_jax.sweep` with Tsit5 at several tolerances (atol = rtol/10) and with
``solver="blanes_moan4"`` at several steps per orbit, against Tsit5 at rtol 1e-11, and
prints per setting: wall ms per trajectory-orbit (second of two runs: the first
compiles), steps per orbit, the final-angle error's median / 75th / 90th percentile over
the cells, the median Jacobi-integral drift, and the share of cells whose class agrees
with the reference.

Usage::

    python benchmarks/map_work_precision.py                 # 64 x 64, 1 orbit: ~2 minutes
    python benchmarks/map_work_precision.py --n 8 --orbits 0.05 --rtols 1e-6 --steps 512   # seconds
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def main(argv=None):
    import _baselines as B

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--orbits", type=float, default=1.0)
    ap.add_argument("--rtols", default="1e-6,1e-7,1e-8")
    ap.add_argument("--steps", default="512,1024,2048")
    ap.add_argument("--ref-rtol", type=float, default=1e-11)
    args = ap.parse_args(argv)
    p = lj.FormationParams()
    th, om = np.linspace(-1.5, 1.5, args.n), np.linspace(-6.0, 6.0, args.n)
    runs = args.n * args.n
    print(f"# map work-precision — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"machine: {B.machine_line()}")
    print(f"load average at start: {os.getloadavg()}")
    print(f"situation 1, {args.n} x {args.n} unstretched starts, {args.orbits:g} orbits; reference: tsit5 rtol {args.ref_rtol:g}\n")

    def sweep(**kw):
        return lj.sweep(p, 1, th, om, orbits=args.orbits, progress=False, **kw)

    ref = sweep(rtol=args.ref_rtol, atol=args.ref_rtol / 10)
    settings = [(f"tsit5 rtol {float(r):.0e}", dict(rtol=float(r), atol=float(r) / 10)) for r in args.rtols.split(",") if r]
    settings += [(f"blanes_moan4 {k} / orbit", dict(solver="blanes_moan4", steps_per_orbit=int(k))) for k in args.steps.split(",") if k]
    print("| setting | wall ms / traj-orbit | steps / orbit | final-angle err median / p75 / p90 [rad] | Jacobi drift median | classes = reference |")
    print("|---|---|---|---|---|---|")
    for label, kw in settings:
        sweep(**kw)  # compile
        t = time.perf_counter()
        ds = sweep(**kw)
        wall = time.perf_counter() - t
        err = np.abs(np.asarray(ds["total_rotation"] - ref["total_rotation"])).ravel()
        q = np.quantile(err, [0.5, 0.75, 0.9])
        agree = np.mean(np.asarray(ds["motion"]) == np.asarray(ref["motion"]))
        print(f"| {label} | {1e3 * wall / (runs * args.orbits):.3f} | {float(ds['num_steps'].mean()) / args.orbits:.0f} | "
              f"{q[0]:.1e} / {q[1]:.1e} / {q[2]:.1e} | {float(ds['jacobi_drift'].median()):.1e} | {100 * agree:.2f} % |")
    print(f"\nload average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
