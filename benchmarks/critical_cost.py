"""Cost of the critical-spin-rate searches: gradient (Newton on the taut boundary) vs bisection.

Prints, per method, wall time, number of trajectories integrated (bisection) or indicator
solves (gradient, each a primal + forward-mode tangent), and the values found, for one
boundary line at ``theta0 = 0``. Usage: ``python benchmarks/critical_cost.py [--situation 2]
[--orbits 2] [--tol 1e-3] [--repeat 3]``. Compile time is excluded by a warm-up run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import ltsf_jax as lj  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--situation", type=int, default=2)
    ap.add_argument("--orbits", type=float, default=2.0)
    ap.add_argument("--tol", type=float, default=1e-3)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    params = lj.FormationParams()
    kw = dict(sign=-1, orbits=args.orbits, tol=args.tol)
    rows = []
    for method in ("bisection", "gradient"):
        lj.critical_omega(params, args.situation, method=method, **kw)  # warm-up: compile
        times = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            r = lj.critical_omega(params, args.situation, method=method, **kw)
            times.append(time.perf_counter() - t)
        work = {b: (len(s.history) if s.method == "gradient" else s.iterations) for b, s in (("pendulum", r.pendulum), ("spinning", r.spinning))}
        rows.append((method, statistics.median(times), r, work))
    print(f"situation {args.situation}, theta0 = 0, omega0 < 0, {args.orbits:g} orbits, bisection width {args.tol:g}")
    print("| method | median wall s | pendulum limit | spinning onset | work (pendulum / spinning) |")
    print("|---|---|---|---|---|")
    for method, t, r, work in rows:
        fmt = lambda s: f"{s.value:.5f}" + ("" if s.method == method else f" ({s.method})")
        print(f"| {method} | {t:.1f} | {fmt(r.pendulum)} | {fmt(r.spinning)} | {work['pendulum']} / {work['spinning']} |")
    print(f"ratio gradient/bisection wall time: {rows[1][1] / rows[0][1]:.2f}")
    print("work: bisection = trajectories integrated; gradient = indicator solves (primal + tangent), "
          "plus the coarse class bracket, a 2-point class check and the class bisection it is checked against")


if __name__ == "__main__":
    main()
