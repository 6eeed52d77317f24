"""Cost of a critical spin rate to a given width: gradient (Newton on the taut boundary) vs
class bisection, in the same run.

For one boundary (default: situation 1's pendulum limit at ``theta0 = 0``, ``omega0 < 0``,
10 orbits, pre-stretched start), each method runs to the width asked (default 1e-6 in
``|omega0/Omega|``): the class bisection to brackets of that width, Newton to a step (or
``|g|/|g'|``) below it. Prints, per method, the median wall time over ``--repeat`` runs after
a warm-up (compiles excluded), the class trajectories and indicator solves it used, the
value, what quantity it is, and the width reached; then the speed-up of each gradient
variant over the bisection. The last row solves the indicator at the run's own tolerances
instead of the default tenth of them: what the looser solve would save.

    python benchmarks/critical_cost.py                          # the issue-24 benchmark
    python benchmarks/critical_cost.py --situation 2 --orbits 2 --boundary spinning
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import ltsf_jax as lj  # noqa: E402

RUNS = {
    "class bisection": dict(method="bisection"),
    "gradient, local check": dict(method="gradient", check="local"),
    "gradient, bisection check": dict(method="gradient", check="bisection"),
    "gradient, local check, indicator at the run's rtol": dict(method="gradient", check="local", indicator=lj.IndicatorSettings(rtol=1e-8, atol=1e-9)),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--situation", type=int, default=1)
    ap.add_argument("--boundary", choices=("pendulum", "spinning"), default="pendulum")
    ap.add_argument("--sign", type=int, choices=(-1, 1), default=-1)
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--width", type=float, default=1e-6, help="width to reach in |omega0/Omega| (default 1e-6)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    params = lj.FormationParams()
    common = dict(sign=args.sign, orbits=args.orbits, boundaries=args.boundary, tol=args.width, xtol=args.width, gtol=1e-12)
    rows = []
    for label, kw in RUNS.items():
        lj.critical_omega(params, args.situation, **common, **kw)  # warm-up: compiles
        times, result = [], None
        for _ in range(args.repeat):
            t = time.perf_counter()
            result = lj.critical_omega(params, args.situation, **common, **kw)
            times.append(time.perf_counter() - t)
        rows.append((label, times, getattr(result, args.boundary)))
    print(f"situation {args.situation}, {args.boundary} boundary, theta0 = 0, omega0 {'<' if args.sign < 0 else '>'} 0, "
          f"{args.orbits:g} orbits, pre-stretched start, width asked {args.width:g} (median of {args.repeat} after a warm-up)")
    print("| method | median wall s | class runs | indicator solves | value | quantity | width reached | method used |")
    print("|---|---|---|---|---|---|---|---|")
    for label, times, s in rows:
        if s.method == "gradient":  # the last Newton step: how far the root can be from the value
            x, g, dg = s.history[-1]
            reached = abs(g / dg) if dg else float("nan")
        else:
            reached = s.width if not s.fragmented else 2 * s.residual
        value = f"{s.value:.7f}" if not s.fragmented else f"[{s.interval[0]:.7f}, {s.interval[1]:.7f}] (fragmented)"
        print(f"| {label} | {statistics.median(times):.2f} | {s.runs} | {s.solves} | {value} | {s.quantity} | {reached:.1e} | "
              f"{s.method}{' (' + s.note + ')' if s.note else ''} |")
    base = statistics.median(rows[0][1])
    for label, times, _ in rows[1:]:
        print(f"speed-up of '{label}' over the class bisection: {base / statistics.median(times):.2f}x")
    print("per-run wall times [s]: " + "; ".join(f"{label}: " + ", ".join(f"{t:.2f}" for t in times) for label, times, _ in rows))


if __name__ == "__main__":
    main()
