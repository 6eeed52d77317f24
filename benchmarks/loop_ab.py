"""Paired A/B of two versions of the sweep's loop in one process: does a lever win?

Timings of separate processes on this shared box move by 10-30 % from run to run, more
than most loop levers change. This script takes the ``ltsf_jax`` package of two versions
(``--base``: a git revision, default ``HEAD``; ``--head``: a revision, default the
working tree), installs each under another package name in a temporary folder (the
package imports itself only relatively; the script checks), imports both into one
process and times ``sweep.run_points`` on the same starts in turn, A B then B A, round
after round. Each round's speedup is the ratio of two neighbouring runs, so the box's
slow spells mostly cancel; the table gives its median and range over the rounds, the
time per lane-step of each version, and whether both give the same diagnostics bit for
bit. Starts: the domain-map points of ``sweep_throughput.py`` (situation 1, paper
parameters, unstretched), default tolerances; ``--solver blanes_moan4`` (both versions
must know it) times the fixed-step splitting instead.

Usage::

    python benchmarks/loop_ab.py --base HEAD~1                          # 2 cores, N = 8192, 1 orbit, 8 rounds
    python benchmarks/loop_ab.py --base HEAD~1 --one-core --n 4096 --orbits 0.5 --rounds 12
    python benchmarks/loop_ab.py --smoke                                # seconds: HEAD against the working tree
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import io
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DEFAULT_SETTINGS = "rtol 1e-8 (the sweep's defaults)"
_ABSOLUTE = re.compile(r"^\s*(from|import)\s+ltsf_jax\b", re.M)


def export(rev: str | None, dest: str) -> str:
    """Write revision ``rev``'s ``ltsf_jax`` (``None``: the working tree's) to the folder ``dest``."""
    if rev is None:
        shutil.copytree(os.path.join(ROOT, "ltsf_jax"), dest, ignore=shutil.ignore_patterns("__pycache__"))
    else:
        tar = subprocess.run(["git", "-C", ROOT, "archive", rev, "ltsf_jax"], capture_output=True, check=True).stdout
        extracted = dest + "_archive"  # git archive keeps the ltsf_jax/ prefix
        with tarfile.open(fileobj=io.BytesIO(tar)) as t:
            t.extractall(extracted, filter="data")
        os.rename(os.path.join(extracted, "ltsf_jax"), dest)
        os.rmdir(extracted)
    for folder, _, files in os.walk(dest):
        for name in sorted(f for f in files if f.endswith(".py")):
            with open(os.path.join(folder, name)) as f:
                if _ABSOLUTE.search(f.read()):
                    where = os.path.relpath(os.path.join(folder, name), dest)
                    raise SystemExit(f"{rev or 'working tree'}: ltsf_jax/{where} imports ltsf_jax absolutely; the copies would share it")
    return os.path.basename(dest)


def import_first(package: str, *modules: str):
    """The first of ``package.module`` that exists (the layouts of different revisions)."""
    for module in modules:
        try:
            return importlib.import_module(f"{package}.{module}")
        except ModuleNotFoundError:
            continue
    raise SystemExit(f"{package}: none of {modules} found")


def runner(package: str, th, om, solver: dict):
    """``orbits -> diagnostics`` of ``run_points`` in ``package``: with the run's record
    (`solvers.record.resolve_loop`) where it takes one, else with the settings as keywords."""
    batch = import_first(package, "solvers.batch", "sweep")  # where run_points lives
    params = import_first(package, "physics.params", "params").FormationParams()
    if "record" in inspect.signature(batch.run_points).parameters:
        resolve, options = import_first(package, "solvers.record").resolve_loop, import_first(package, "solvers.options").RunOptions
        return lambda orbits: batch.run_points(resolve(params, 1, options(orbits=orbits, **solver)), th, om, progress=False)
    return lambda orbits: batch.run_points(params, 1, th, om, orbits=orbits, progress=False, **solver)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="git revision of version A (default HEAD)")
    ap.add_argument("--head", default=None, help="git revision of version B (default: the working tree)")
    ap.add_argument("--n", type=int, default=8192, help="starts per call (default 8192, one CPU chunk)")
    ap.add_argument("--orbits", type=float, default=1.0)
    ap.add_argument("--rounds", type=int, default=8, help="rounds of A B (odd rounds B A); default 8")
    ap.add_argument("--one-core", action="store_true", help="pin the process to one core (the loop alone, no thread layout)")
    ap.add_argument("--smoke", action="store_true", help="N = 64, 0.02 orbit, 2 rounds")
    ap.add_argument("--solver", default=None, help="solver of both versions' run_points (default: theirs)")
    ap.add_argument("--steps-per-orbit", type=int, default=1024, help="with --solver blanes_moan4")
    args = ap.parse_args(argv)
    if args.smoke:
        args.n, args.orbits, args.rounds = 64, 0.02, 2
    if args.one_core:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # before JAX starts its threads

    with tempfile.TemporaryDirectory() as tmp:
        names = [export(args.base, os.path.join(tmp, "ltsf_ab_a")), export(args.head, os.path.join(tmp, "ltsf_ab_b"))]
        sys.path.insert(0, tmp)
        sys.path.insert(0, HERE)
        import _baselines as B  # noqa: E402  (enables float64)
        import numpy as np  # noqa: E402

        th, om = B.sample_points(args.n)
        solver = dict(solver=args.solver, steps_per_orbit=args.steps_per_orbit) if args.solver else {}
        runs = [runner(m, th, om, solver) for m in names]
        run = lambda k, orbits: runs[k](orbits)
        for k in (0, 1):
            run(k, min(args.orbits, 0.02))  # compile
        walls, outs = [[], []], [None, None]
        for r in range(args.rounds):
            for k in ((0, 1) if r % 2 == 0 else (1, 0)):
                t = time.perf_counter()
                outs[k] = run(k, args.orbits)
                walls[k].append(time.perf_counter() - t)

    walls = np.array(walls)
    steps = [int(np.sum(o["num_steps"])) for o in outs]
    same = all(np.array_equal(outs[0][f], outs[1][f]) for f in outs[0].keys() & outs[1].keys())  # fields both have
    labels = [f"A: {args.base}", f"B: {args.head or 'working tree'}"]
    print(f"N = {args.n}, {args.orbits:g} orbit(s), {args.rounds} rounds, {'one core' if args.one_core else 'all cores'}, "
          f"{args.solver or DEFAULT_SETTINGS}\n")
    print("| version | ms / traj-orbit (median) | ns per lane-step (min / median) | accepted steps |")
    print("|---|---|---|---|")
    for k in (0, 1):
        ns = walls[k] / steps[k] * 1e9
        print(f"| {labels[k]} | {1e3 * np.median(walls[k]) / (args.n * args.orbits):.3f} | {ns.min():.0f} / {np.median(ns):.0f} "
              f"| {steps[k]} |")
    speedup = walls[0] / walls[1]
    print(f"\nspeedup of B over A, paired per round: median {np.median(speedup):.3f}, range [{speedup.min():.3f}, "
          f"{speedup.max():.3f}]")
    if same:
        print("results: bit for bit the same")
    else:
        diff = {f: float(np.max(np.abs(outs[0][f].astype(float) - outs[1][f].astype(float)))) for f in outs[0]}
        print("results differ: max |B - A| " + ", ".join(f"{f} {d:.2e}" for f, d in diff.items() if d))


if __name__ == "__main__":
    main()
