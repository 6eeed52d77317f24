"""Issue 7 accuracy target: classes of the default sweep against a tight-tolerance reference.

Runs the situation-1 domain map on an ``N x N`` grid (default 64 x 64, 10 orbits) twice —
with the sweep's defaults (rtol 1e-8, atol 1e-9) and with a tight reference (rtol 1e-11,
atol 1e-12 by default) — and prints the share of cells whose class agrees, where the
disagreeing cells lie (their ``theta0``, ``omega0/Omega`` and both classes), and the wall
time of each run. ``python benchmarks/class_agreement.py [--n 64] [--orbits 10]``;
``--solver blanes_moan4 [--steps-per-orbit 1024]`` runs the compared map with the
fixed-step splitting instead of the default Tsit5 (the reference stays adaptive);
``--dtype float32`` runs it in single precision (tolerances: the loop's float32
defaults unless ``--rtol``/``--atol`` are given). ``--reference-cache FILE.zarr`` keeps the
reference map in a zarr store and reuses it when its settings match (it is the slow
half: about 4 minutes at 64 x 64 on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import ltsf_jax as lj  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64)
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--situation", type=int, default=1)
    ap.add_argument("--ref-rtol", type=float, default=1e-11)
    ap.add_argument("--ref-atol", type=float, default=1e-12)
    ap.add_argument("--solver", default="tsit5", help="solver of the compared map (the reference is always tsit5)")
    ap.add_argument("--steps-per-orbit", type=int, default=1024, help="steps per orbit of --solver blanes_moan4")
    ap.add_argument("--dtype", default="float64", choices=("float64", "float32"), help="arithmetic of the compared map")
    ap.add_argument("--rtol", type=float, default=None, help="rtol of the compared map (default: the loop's for its dtype)")
    ap.add_argument("--atol", type=float, default=None, help="atol of the compared map (default: the loop's for its dtype)")
    ap.add_argument("--reference-cache", default=None, help="zarr store that keeps the reference map between runs")
    args = ap.parse_args(argv)
    p = lj.FormationParams()
    th = np.linspace(-1.5, 1.5, args.n)
    om = np.linspace(-6.0, 6.0, args.n)
    runs = {}
    compared = dict(solver=args.solver, dtype=args.dtype) | (dict(steps_per_orbit=args.steps_per_orbit) if args.solver == "blanes_moan4" else {})
    compared |= {k: v for k, v in (("rtol", args.rtol), ("atol", args.atol)) if v is not None}
    for name, tol in (("default", compared), ("reference", dict(rtol=args.ref_rtol, atol=args.ref_atol))):
        t = time.perf_counter()
        cached = name == "reference" and args.reference_cache and os.path.exists(args.reference_cache)
        if cached:
            runs[name] = xr.open_zarr(args.reference_cache, consolidated=False).load()
            a = runs[name].attrs
            if (a["situation"], a["orbits"], a["rtol"], a["atol"], runs[name].sizes["theta0"], runs[name].sizes["omega_ratio"]) != (
                    args.situation, args.orbits, args.ref_rtol, args.ref_atol, args.n, args.n):
                raise SystemExit(f"{args.reference_cache} holds a reference of other settings; remove it or name another file")
        else:
            runs[name] = lj.sweep(p, args.situation, th, om, orbits=args.orbits, progress=False, **tol)
            if name == "reference" and args.reference_cache:
                runs[name].to_zarr(args.reference_cache, mode="w", consolidated=False)
        a = runs[name].attrs
        print(f"{name:>9}: {a['solver']}, {a['dtype']}, " + (f"{a['steps_per_orbit']} steps per orbit" if a["solver"] == "blanes_moan4"
              else f"rtol {a['rtol']:g}, atol {a['atol']:g}") + f": {time.perf_counter() - t:.0f} s wall, "
              f"{int(runs[name]['num_steps'].sum())} steps" + (f" (read from {args.reference_cache})" if cached else ""))
    a, b = (np.asarray(runs[k]["motion"]) for k in ("default", "reference"))
    agree = a == b
    print(f"situation {args.situation}, {args.n} x {args.n}, {args.orbits:g} orbits: classes agree on "
          f"{agree.mean() * 100:.2f} % of cells ({(~agree).sum()} disagree); target >= 97 %")
    labels = {int(m): m.label for m in lj.Motion}
    for i, j in zip(*np.nonzero(~agree)):
        print(f"  theta0 = {th[i]:+.3f}, omega0/Omega = {om[j]:+.3f}: default {labels[a[i, j]]}, reference {labels[b[i, j]]}")


if __name__ == "__main__":
    main()
