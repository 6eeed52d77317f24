"""Time to a map (docs/model.md §7.3): adaptive maps and early exit against full maps.

All in one process, same machine: wall seconds of one `ltsf_jax.sweep` call after a
warm-up call that compiles the same programs (the first call of a process adds about 10 s
of compile); the paper's domain
(``theta0 in [-1.5, 1.5]``, ``omega0/Omega in [-6, 6]``), 10 orbits, the default mother
of each situation. Settings: *tsit5* (float64, rtol 1e-8, the sweep's default) and
*fastest* (the splitting ``blanes_moan4`` at 1024 steps per orbit, float32: the fastest
setting whose classes agree >= 97 % with the tight reference, `benchmarks/README.md`).

- ``--part agreement``: situations 1-3 at ``--sizes`` cells per axis, full against adaptive
  (``refine=True``) in the fastest setting: cells whose class agrees, share of cells
  computed, wall times.
- ``--part early-exit``: situations 1-3, full maps with and without ``early_exit`` (the
  fastest setting at 128 x 128, Tsit5 at 64 x 64): wall time, steps, lanes that ended
  early; classes equal.
- ``--part timing``: situation 1, 512 x 512: full against adaptive for both settings (the
  fastest with early exit), the ratio; a 2048 x 2048 adaptive map in the fastest setting
  (the full one estimated as 16 times the 512 one); and the adaptive 513 x 513 fastest
  map's classes against a tight reference (Tsit5 at rtol 1e-10) on the 65 x 65 cells
  they share.

    python benchmarks/adaptive_map.py [--part agreement|early-exit|timing|all] [--smoke]
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402

FASTEST = dict(solver="blanes_moan4", steps_per_orbit=1024, dtype="float32")
TSIT5 = dict(solver="tsit5")


def grid(n):
    return np.linspace(-1.5, 1.5, n), np.linspace(-6.0, 6.0, n)


def timed_sweep(p, situation, n, orbits, settings, **kw):
    """The sweep of an n x n map and its wall seconds, after a warm-up call that compiles
    the same programs (the same grid over 0.01 orbit, with the real run's step budget)."""
    budget = lj.resolve_loop(p, situation, None, dict(orbits=orbits, **settings)).options.max_steps
    lj.sweep(p, situation, *grid(n), orbits=0.01, max_steps=budget, progress=False, **settings, **kw)
    t = time.perf_counter()
    ds = lj.sweep(p, situation, *grid(n), orbits=orbits, progress=False, **settings, **kw)
    return ds, time.perf_counter() - t


def agreement(p, sizes, orbits):
    print("| situation | cells | full s | adaptive s | speed-up | computed | classes agree |")
    print("|---|---|---|---|---|---|---|")
    for situation in (1, 2, 3):
        for n in sizes:
            full, t_full = timed_sweep(p, situation, n, orbits, FASTEST)
            adaptive, t_ad = timed_sweep(p, situation, n, orbits, FASTEST, refine=True)
            agree = float(np.mean(full.motion.values == adaptive.motion.values))
            computed = float(np.mean(adaptive.computed.values == 1))
            print(f"| {situation} | {n} x {n} | {t_full:.1f} | {t_ad:.1f} | {t_full / t_ad:.2f}x | "
                  f"{100 * computed:.1f} % | {100 * agree:.2f} % |", flush=True)


def early_exit(p, n, orbits):
    print("| situation | settings | cells | without s | with s | saving | steps saved | lanes ended early | classes equal |")
    print("|---|---|---|---|---|---|---|---|---|")
    for situation in (1, 2, 3):
        for name, settings, n in (("tsit5", TSIT5, n // 4), ("fastest", FASTEST, n)):
            plain, t0 = timed_sweep(p, situation, n, orbits, settings)
            early, t1 = timed_sweep(p, situation, n, orbits, settings, early_exit=True)
            steps = 1.0 - float(early.num_steps.sum()) / float(plain.num_steps.sum())
            ended = float(np.mean(early.status.values == int(lj.SolveStatus.DECIDED)))
            same = bool(np.array_equal(plain.motion.values, early.motion.values))
            print(f"| {situation} | {name} | {n} x {n} | {t0:.1f} | {t1:.1f} | {t0 / t1:.2f}x | {100 * steps:.1f} % | "
                  f"{100 * ended:.1f} % | {same} |", flush=True)


def timing(p, orbits, n=512, big=2048, n_tsit5=128):
    print(f"| map (situation 1, {orbits:g} orbits) | full s | adaptive s | ratio | computed | classes agree |")
    print("|---|---|---|---|---|---|")
    full_s = {}
    for name, settings, m in (
        ("tsit5, float64", TSIT5, n_tsit5),
        ("fastest + early exit", FASTEST | dict(early_exit=True), n),
    ):
        full, t_full = timed_sweep(p, 1, m, orbits, settings)
        adaptive, t_ad = timed_sweep(p, 1, m, orbits, settings, refine=True)
        full_s[name] = t_full
        computed = float(np.mean(adaptive.computed.values == 1))
        agree = float(np.mean(full.motion.values == adaptive.motion.values))
        print(f"| {name}, {m} x {m} | {t_full:.1f} | {t_ad:.1f} | {t_full / t_ad:.2f}x | {100 * computed:.1f} % "
              f"| {100 * agree:.2f} % |", flush=True)
    adaptive, t_big = timed_sweep(p, 1, big, orbits, FASTEST | dict(early_exit=True), refine=True)
    computed = float(np.mean(adaptive.computed.values == 1))
    est = full_s["fastest + early exit"] * (big / n) ** 2
    print(f"| fastest + early exit, {big} x {big} | ~{est:.0f} ({(big // n) ** 2} x the {n} x {n}) | {t_big:.1f} | "
          f"~{est / t_big:.1f}x | {100 * computed:.1f} % | – |", flush=True)
    # the tight reference on the 33 x 33 cells shared with a 513 x 513 map
    nested = 16 * 32 + 1
    ad, t_nested = timed_sweep(p, 1, nested, orbits, FASTEST | dict(early_exit=True), refine=True)
    t = time.perf_counter()
    ref = lj.sweep(p, 1, *grid(33), orbits=orbits, rtol=1e-10, atol=1e-11, progress=False)
    t_ref = time.perf_counter() - t
    mine = ad.motion.values[::16, ::16]
    print(f"\nfastest adaptive + early exit, {nested} x {nested} ({t_nested:.1f} s) against Tsit5 at rtol 1e-10 on the "
          f"33 x 33 cells they share ({t_ref:.0f} s): classes agree on "
          f"{100 * float(np.mean(mine == ref.motion.values)):.2f} %")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="all", choices=("agreement", "early-exit", "timing", "all"))
    ap.add_argument("--sizes", default="128,512")
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--smoke", action="store_true", help="one orbit, 33 x 33 maps (seconds)")
    args = ap.parse_args(argv)
    p = lj.FormationParams()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"# time to a map — {time.strftime('%Y-%m-%d %H:%M')}\n")
    if args.smoke:
        args.orbits, sizes = 1.0, [33]
    if args.part in ("agreement", "all"):
        print(f"## adaptive against full, fastest setting, {args.orbits:g} orbits\n")
        agreement(p, sizes, args.orbits)
        print()
    if args.part in ("early-exit", "all"):
        n = 32 if args.smoke else 128
        print(f"## early exit, {args.orbits:g} orbits\n")
        early_exit(p, n, args.orbits)
        print()
    if args.part in ("timing", "all") and not args.smoke:
        print("## wall time\n")
        timing(p, args.orbits)


if __name__ == "__main__":
    main()
