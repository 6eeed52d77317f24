"""Asymmetric formations (docs/model.md §9.2): critical values against the mass and length ratios.

Situation 1, paper parameters for S1 and its tether S0-S1 (m1 = 20 t, L1 = 10 km,
EA1 = 2 MN), ``theta0 = 0``, ``omega0 < 0``, ``--orbits`` orbits, the class boundaries of
`ltsf_jax.critical_values` (pendulum limit, spinning onset; bracket width ``--tol``) at
each value of

- ``m0/m1`` (m2 = m1, L2 = L1), free mother, with the held-mother run as the limit a
  heavy mother should approach;
- ``L2/L1`` (equal masses, EA2 = EA1), free mother.

each from the paper's (unstretched) start and from the pre-stretched one (both tethers and
the mother's recoil balanced, docs/model.md §9.2). Prints two markdown tables; ``--plot
FILE`` also draws the domain maps of ``ltsf_jax.ratio_sweep`` at the extreme values
(``--n`` x ``--n`` cells, unstretched starts).

    python benchmarks/asymmetry_study.py [--orbits 10] [--tol 0.01] [--plot docs/figures/asymmetric_maps.png]
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.analyses.ratios import RATIO_LABELS  # noqa: E402
from ltsf_jax.analyses.taut import shown  # noqa: E402

MASS_RATIOS = (1.0, 2.0, 5.0, 20.0, 100.0, 1000.0)
LENGTH_RATIOS = (0.5, 0.8, 1.0, 1.25, 1.5)


STARTS = {"unstretched": False, "pre-stretched": True}


def row(label, start, result: lj.CriticalResult, seconds: float) -> str:
    (pv, pi), (sv, si) = shown(result.pendulum, 3), shown(result.spinning, 3)
    return f"| {label} | {start} | {pv} | {pi} | {sv} | {si} | {seconds:.0f} |"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--n", type=int, default=32)
    ap.add_argument("--plot", default=None)
    ap.add_argument("--smoke", action="store_true", help="2 orbits, two values of each ratio, no held row (seconds)")
    args = ap.parse_args(argv)
    masses, lengths = (MASS_RATIOS[::5], LENGTH_RATIOS[::4]) if args.smoke else (MASS_RATIOS, LENGTH_RATIOS)
    if args.smoke:
        args.orbits, args.n = 2.0, 8
    p = lj.FormationParams()
    kw = dict(orbits=args.orbits, tol=args.tol, mother="free")
    head = ("| {} | start | pendulum limit | its class change | spinning onset | its class change | s |\n"
            "|---|---|---|---|---|---|---|")
    print(f"# asymmetric formations — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"situation 1, theta0 = 0, omega0 < 0, {args.orbits:g} orbits, bracket width {args.tol:g}; "
          "fragmented boundaries as intervals (docs/model.md §7.2)\n")
    for ratio, values in (("m0_over_m1", masses), ("L2_over_L1", lengths)):
        print(head.format(RATIO_LABELS[ratio]))
        for v in values:
            for start, prestretch in STARTS.items():
                t = time.perf_counter()
                r = lj.critical_values(lj.ratio_params(p, ratio, v), 1, prestretch=prestretch, **kw)
                print(row(f"{v:g}", start, r, time.perf_counter() - t), flush=True)
        if ratio == "m0_over_m1" and not args.smoke:
            for start, prestretch in STARTS.items():
                t = time.perf_counter()
                r = lj.critical_values(p, 1, prestretch=prestretch, **(kw | dict(mother="held")))
                print(row("mother held", start, r, time.perf_counter() - t), flush=True)
        print()
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        th, om = np.linspace(-1.5, 1.5, args.n), np.linspace(-6.0, 6.0, args.n)
        fig, axes = plt.subplots(2, 2, figsize=(11, 7.5), constrained_layout=True)
        for row_axes, (ratio, values) in zip(axes, (("m0_over_m1", (masses[0], masses[-1])), ("L2_over_L1", (lengths[0], lengths[-1])))):
            ds = lj.ratio_sweep(p, 1, ratio, values, th, om, orbits=args.orbits, mother="free", progress=False)
            for ax, v in zip(row_axes, values):
                lj.plotting.domain_map(ds.sel({ratio: v}), ax=ax,
                                       title=f"situation 1, {RATIO_LABELS[ratio]} = {v:g}, {args.orbits:g} orbits")
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
