"""Throughput of the project's sweep on whatever device JAX runs on: the GPU script's table.

Situation 1, paper parameters, unstretched domain-map starts (``_baselines.sample_points``:
``theta0`` in (-1.5, 1.5), ``omega0/Omega`` in [-6, 6], the starts of
``sweep_throughput.py``), ``--orbits`` orbits, Tsit5 at
rtol 1e-8 / atol 1e-9 and the fixed-step splitting (``blanes_moan4``, 1024 steps per
orbit), each in float64 and in float32 (``dtype="float32"``: Tsit5 at the loop's float32
tolerances, rtol 1e-6 / atol 1e-7), through `ltsf_jax.solvers.batch.run_points` (the
batched core of `ltsf_jax.sweep`). Per N, solver and dtype: wall time of one call after a first (compiling) call of the same N, ms per
trajectory-orbit, accepted steps, failed runs, and the device's peak memory where JAX
reports it (``Device.memory_stats``, accelerators). The ratio column compares with
`CPU_MS_PER_TRAJ_ORBIT`: the 2-core CPU's float64 figure for the same solver, measured
with this script (``--sizes 4096``) and recorded here with its date. Rows are printed as
they finish, so a run cut short by a time limit keeps what it measured.

``python benchmarks/device_throughput.py --sizes 4096,65536,262144,1048576 [--dtypes float64,float32] [--json out.json]``
(``--smoke``: N = 64, 0.05 orbit).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.solvers.batch import run_points  # noqa: E402
from ltsf_jax.solvers.record import resolve_loop  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _baselines as B  # noqa: E402

CPU_MS_PER_TRAJ_ORBIT = {"tsit5": 0.814, "blanes_moan4": 0.0848}
"""ms per trajectory-orbit of this script on the 2-core AMD EPYC CPU of the project's
machines, N = 4096, 1 orbit, float64: medians of 3 runs (Tsit5 0.799-0.834, splitting
0.0846-0.0875), 2026-12-17."""
SOLVERS = {"tsit5": {}, "blanes_moan4": {"solver": "blanes_moan4", "steps_per_orbit": 1024}}


def peak_bytes(device) -> float | None:
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    return None if not stats else stats.get("peak_bytes_in_use")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="4096,65536")
    ap.add_argument("--orbits", type=float, default=1.0)
    ap.add_argument("--solvers", default="tsit5,blanes_moan4")
    ap.add_argument("--dtypes", default="float64,float32")
    ap.add_argument("--json", help="also write the raw results here")
    ap.add_argument("--smoke", action="store_true", help="N = 64, 0.05 orbit (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.sizes, args.orbits = "64", 0.05
    sizes = [int(s) for s in args.sizes.split(",")]
    device = jax.devices()[0]
    p = lj.FormationParams()
    rows = []
    print(f"{datetime.date.today()}, {device.platform}: {device.device_kind}, jax {jax.__version__}, situation 1, "
          f"{args.orbits:g} orbits; ratio: the 2-core CPU's float64 time for the solver over this row's\n")
    print("| N | solver | dtype | wall s | ms / traj-orbit | accepted steps | failed | device peak GiB | vs 2-core CPU float64 |")
    print("|---|---|---|---|---|---|---|---|---|", flush=True)
    for name in args.solvers.split(","):
        for dtype in args.dtypes.split(","):
            record = resolve_loop(p, 1, lj.RunOptions(**SOLVERS[name], orbits=args.orbits, dtype=dtype))
            for n in sizes:
                th, om = B.sample_points(n)
                run_points(record, th, om, progress=False)  # compile (the program depends on the chunk's shape), warm up
                t = time.perf_counter()
                out = run_points(record, th, om, progress=False)
                wall = time.perf_counter() - t
                ms = 1e3 * wall / (n * args.orbits)
                ref = CPU_MS_PER_TRAJ_ORBIT.get(name)
                r = dict(n=n, solver=name, dtype=dtype, wall_s=wall, ms_per_traj_orbit=ms, steps=int(out["num_steps"].sum()),
                         failed=int(np.sum(out["status"] != 0)), peak_bytes=peak_bytes(device), vs_cpu=None if ref is None else ref / ms)
                rows.append(r)
                peak = "-" if r["peak_bytes"] is None else f"{r['peak_bytes'] / 2**30:.2f}"
                ratio = "-" if r["vs_cpu"] is None else f"{r['vs_cpu']:.1f}x"
                print(f"| {n} | {name} | {dtype} | {wall:.2f} | {ms:.4f} | {r['steps']} | {r['failed']} | {peak} | {ratio} |", flush=True)
                if args.json:  # rewritten after every row: a run cut short keeps its rows
                    with open(args.json, "w") as f:
                        json.dump(dict(device=str(device), jax=jax.__version__, orbits=args.orbits, rows=rows), f, indent=1)


if __name__ == "__main__":
    main()
