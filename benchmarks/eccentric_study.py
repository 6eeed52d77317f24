"""Does an eccentric orbit leave "irregular motions only"? Situation 1 mapped against e.

The paper does not evaluate elliptical orbits, claiming that the changing gravity
"results in irregular motions only". For each eccentricity (default 0, 0.01, 0.02, 0.05,
0.065: at 0.068 the paper's orbit has its perigee 100 km up, the lowest `FormationParams`
takes) and each start (perigee, apogee) this script

- maps situation 1 on an ``N x N`` grid of ``theta0 in [-1.5, 1.5]``,
  ``omega0/Omega in [-6, 6]`` (10 orbits, Tsit5 at rtol 1e-8) and counts the
  pendulum-like, spinning and irregular cells (docs/model.md §7);
- finds the critical values at ``theta0 = 0``, ``omega0 < 0`` (pendulum limit and
  spinning onset, `ltsf_jax.critical_values`, bisection to 1e-3);
- solves the stroboscopic fixed point from the equilibrium (the forced libration that
  replaces it, `ltsf_jax.stroboscopic_orbit`), with its ``|lambda|_max`` and smallest
  tether strain: a regular, taut periodic motion, or not.

``python benchmarks/eccentric_study.py [--n 48] [--orbits 10] [--plot maps.png]`` (``--smoke``: 4 x 4
cells, 0.3 orbits, e = 0 and 0.05)
prints a markdown table (and, with ``--plot``, draws every map).
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402

STARTS = {"perigee": 0.0, "apogee": math.pi}


def study(e: float, nu0: float, th, om, orbits: float) -> dict:
    p = lj.FormationParams(eccentricity=e)
    opts = lj.RunOptions(orbits=orbits, true_anomaly0_rad=nu0)
    t = time.perf_counter()
    ds = lj.sweep(p, 1, th, om, opts, progress=False)
    motion = np.asarray(ds["motion"])
    crit = lj.critical_values(p, 1, opts, theta0=0.0, sign=-1)
    orb = lj.stroboscopic_orbit(p, 1, 0.0, 0.0, true_anomaly0_rad=nu0)
    share = {m: float(np.mean(motion == int(m))) for m in lj.Motion}
    return dict(ds=ds, share=share, crit=crit, orbit=orb, seconds=time.perf_counter() - t)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=48, help="grid points per axis (default 48)")
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--eccentricities", default="0,0.01,0.02,0.05,0.065")  # 0.068 puts the perigee 100 km up
    ap.add_argument("--plot", help="draw the maps into this figure file")
    ap.add_argument("--smoke", action="store_true", help="the smallest run: 4 x 4 cells, 0.3 orbits, e = 0 and 0.05")
    args = ap.parse_args(argv)
    if args.smoke:
        args.n, args.orbits, args.eccentricities = 4, 0.3, "0,0.05"
    es = [float(v) for v in args.eccentricities.split(",")]
    th, om = np.linspace(-1.5, 1.5, args.n), np.linspace(-6.0, 6.0, args.n)
    rows = {}
    for e in es:
        for start, nu0 in STARTS.items():
            if e == 0.0 and start == "apogee":
                continue  # a circular orbit has no apogee: the same map
            rows[e, start] = r = study(e, nu0, th, om, args.orbits)
            print(f"e = {e:g}, {start}: {r['seconds']:.0f} s", file=sys.stderr, flush=True)
    print(f"{datetime.date.today()}: `python benchmarks/eccentric_study.py --n {args.n} --orbits {args.orbits:g}`, "
          f"situation 1, {args.n} x {args.n} cells, theta0 in [-1.5, 1.5], omega0/Omega in [-6, 6]\n")
    print("| e | start | pendulum-like | spinning | irregular | failed | pendulum limit | spinning onset | "
          "forced libration: converged, taut, min strain, abs(lambda)_max |")
    print("|---|---|---|---|---|---|---|---|---|")
    M = lj.Motion
    for (e, start), r in rows.items():
        s, c, o = r["share"], r["crit"], r["orbit"]
        lib = (f"{'yes' if bool(o.converged) else 'no'}, {'yes' if bool(o.taut) else 'no'}, "
               f"{float(o.min_strain):.2e}, {float(o.lambda_max):.6f}")
        print(f"| {e:g} | {start if e else '-'} | {100 * s[M.PENDULUM]:.1f} % | {100 * s[M.SPINNING]:.1f} % | "
              f"{100 * s[M.IRREGULAR]:.1f} % | {100 * s[M.FAILED]:.1f} % | {c.pendulum.describe().split(': ', 1)[1]} | "
              f"{c.spinning.describe().split(': ', 1)[1]} | {lib} |")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(2, len(es), figsize=(3.6 * len(es), 7.4), squeeze=False, constrained_layout=True)
        for j, e in enumerate(es):
            for i, start in enumerate(STARTS):
                ax = axes[i, j]
                r = rows.get((e, start)) or rows[(e, "perigee")]
                lj.plotting.domain_map(r["ds"], ax=ax, title=f"e = {e:g}, {start if e else 'circular'}")
                if i == 0 or j > 0:  # one legend, under the bottom-left map
                    ax.get_legend().remove()
        fig.savefig(args.plot, dpi=110)
        print(f"\nwrote {args.plot}", file=sys.stderr)


if __name__ == "__main__":
    main()
