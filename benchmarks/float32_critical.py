"""Issue 28 accuracy check: the first irregular and first spinning ``|omega0/Omega|`` in float32 and float64.

On the line ``theta0 = 0``, ``omega0 < 0``, ``|omega0/Omega| = 0.05, 0.10, ..., --max``,
situations 1-3 (each with its default mother, docs/model.md §3), 10 orbits: the first grid
value whose class is irregular and the first whose class is spinning, for each solver in
float64 and float32, and whether the two dtypes agree. Also the share of the line's
classes that agree.

    python benchmarks/float32_critical.py [--orbits 10] [--max 6] [--solvers tsit5,blanes_moan4]
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402


def first(values, motion, code):
    hit = np.nonzero(motion == int(code))[0]
    return float(values[hit[0]]) if hit.size else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--max", type=float, default=6.0, help="largest |omega0/Omega| of the line")
    ap.add_argument("--step", type=float, default=0.05)
    ap.add_argument("--solvers", default="tsit5,blanes_moan4")
    args = ap.parse_args(argv)
    p = lj.FormationParams()
    x = np.round(np.arange(1, int(round(args.max / args.step)) + 1) * args.step, 10)
    print(f"# float32 vs float64 critical values — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"theta0 = 0, omega0/Omega = -{x[0]:g} ... -{x[-1]:g} in steps of {args.step:g}, {args.orbits:g} orbits, "
          "each dtype at the loop's defaults for it (Tsit5: rtol 1e-8 / 1e-6), splitting at 1024 steps per orbit\n")
    print("| situation | solver | first irregular f64 | f32 | first spinning f64 | f32 | identical | classes agree | s f64 / f32 |")
    print("|---|---|---|---|---|---|---|---|---|")
    all_same = True
    for sit in (1, 2, 3):
        for solver in args.solvers.split(","):
            got, secs = {}, {}
            for dtype in ("float64", "float32"):
                t = time.perf_counter()
                ds = lj.sweep(p, sit, [0.0], -x, orbits=args.orbits, solver=solver, dtype=dtype, progress=False)
                secs[dtype] = time.perf_counter() - t
                m = ds.motion.values[0]
                got[dtype] = (first(x, m, lj.Motion.IRREGULAR), first(x, m, lj.Motion.SPINNING), m)
            a, b = got["float64"], got["float32"]
            same = np.array_equal(a[:2], b[:2], equal_nan=True)
            all_same &= same
            print(f"| {sit} | {solver} | {a[0]:g} | {b[0]:g} | {a[1]:g} | {b[1]:g} | {'yes' if same else 'NO'} | "
                  f"{100 * np.mean(a[2] == b[2]):.1f} % | {secs['float64']:.0f} / {secs['float32']:.0f} |")
    print(f"\nall first values identical: {'yes' if all_same else 'no'}")


if __name__ == "__main__":
    main()
