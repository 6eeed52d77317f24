"""The XLA:CPU ceiling of the sweep's kind of loop: chains of small elementwise kernels.

XLA's CPU backend compiles the batched loop into one kernel per lane array (it emits no
multi-output fusions), each doing a few flops per element and reading its inputs from
cache; one trip of the splitting's loop is ~170 such kernels of ~9 operations each (the
script prints the sweep's own counts at the end). This synthetic loop has that shape and nothing else: each trip
computes ``--kernels`` new lane arrays, each from four earlier ones (1, 2, K/2 and K
arrays back, K = ``--window`` carried arrays, so that the working set is that of the
sweep's loop) by a chain of multiply-adds of ``F`` flops per element, kept in its own
buffer (divided by a traced 1.0, as the sweep's buffers). Two copies run in two threads,
one per core, as the sweep's slices do. Printed per lanes per array and F: GFLOP/s by
the script's own count (checked against XLA's cost analysis of one trip), the share of
the float64 matmul peak measured in the same run, and the bytes the kernels read and
write per second. Then, for the sweep's loops (Tsit5 and the splitting), the kernels,
lane-array reads and writes and operations per trip of their optimized HLO, and the
splitting's cache traffic in a timed `run_points` call.

Usage::

    python benchmarks/xla_cpu_ceiling.py              # ~2 minutes
    python benchmarks/xla_cpu_ceiling.py --smoke      # seconds
"""

from __future__ import annotations

import argparse
import itertools
import os
import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from ltsf_jax.solvers.backend import CPU_COMPILER_OPTIONS  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def chain_flops(flops: int) -> int:
    """Multiply-adds after the 7-flop combination of the four inputs and the division."""
    return max(0, (flops - 8) // 2)


def combine(a, b, c, d, extra: int, w: float = 0.3):
    """One array's arithmetic per element: ``extra`` multiply-adds spread over four
    independent chains (so that the kernel is not latency-bound), then 7 flops combining
    them. ``|result| <= 0.99 max|input|`` for ``w <= 0.3``: bounded, no denormals."""
    xs = [a, b, c, d]
    for k in range(extra):
        xs[k % 4] = xs[k % 4] * (0.9993 - 1e-3 * w) + 3e-3 * w
    a, b, c, d = xs
    return ((a * w + b) * w + c) * w + (1.0 - w) * d


def make_trip(kernels: int, window: int, flops: int, outputs: int = 1):
    """``trip(xs, one)``: ``kernels`` buffered lane arrays computed over a window of
    ``window`` of them; returns the last window. ``flops``: per element of an array (at
    least 8: the combination of its four inputs and the buffer's division).
    ``outputs = 1``: ``xs`` is a tuple of lane arrays, one kernel each (the sweep's
    layout); ``outputs > 1``: ``xs`` is one ``(window, lanes)`` array and ``outputs``
    arrays at a time are stacked into one buffer (one kernel with a concatenate root)."""
    extra = chain_flops(flops)
    back = sorted({1, 2, window // 2, window})

    def trip(xs, one):
        rows = list(xs)
        for _ in range(kernels // outputs):
            new = [combine(*(rows[-k] for k in back), extra, 0.3 - 0.01 * g) for g in range(outputs)]  # no two alike
            if outputs == 1:
                rows.append(new[0] / one)
            else:
                stacked = jnp.stack(new) / one
                rows += [stacked[g] for g in range(outputs)]
        return tuple(rows[-window:]) if outputs == 1 else jnp.stack(rows[-window:])

    return trip


def loop_body_kernels(text: str) -> list[tuple[int, int]]:
    """``(lane-array reads, ops)`` of each kernel in the largest while-loop body of an
    optimized HLO text; a lane array is an operand of the kernel's own output shape."""
    comps, cur = {}, None
    for line in text.splitlines():
        m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
        if m and not line.startswith(" "):
            cur = m.group(1)
            comps[cur] = []
        elif cur is not None:
            comps[cur].append(line)
    bodies = [re.search(r"body=%?([\w.\-]+)", ln).group(1) for lines in comps.values() for ln in lines if " while(" in ln]
    body = comps[max(bodies, key=lambda b: sum(" fusion(" in ln for ln in comps[b]))]
    shapes = dict(m.groups() for m in (re.match(r"\s*(?:ROOT )?%(\S+) = (\S+) ", ln) for ln in body) if m)
    out = []
    for ln in body:
        m = re.search(r"= (\S+) fusion\((.*?)\), kind=.*calls=%?([\w.\-]+)", ln)
        if m:
            shape, operands, callee = m.groups()
            lane = re.match(r"\w+\[(\d+)", shape)
            reads = sum(1 for o in re.findall(r"%([\w.\-]+)", operands)
                        if lane and re.match(r"\w+\[" + lane.group(1) + r"\]", shapes.get(o, "")))
            ops = sum(1 for x in comps[callee] if re.search(r"= \S+ (?!parameter|constant|broadcast|bitcast|get-tuple-element)\w", x))
            out.append((reads, ops))
    return out


def compiled_text(fun, *args) -> str:
    return jax.jit(fun, compiler_options=CPU_COMPILER_OPTIONS).lower(*args).compile().as_text()


def sweep_loops(solvers=("tsit5", "blanes_moan4"), n: int = 8192, orbits: float = 0.5):
    """The sweep's own loop per solver: kernels, lane-array accesses and ops per trip of
    its optimized HLO (`run_points`' program for one slice), and for the fixed-step
    splitting (every lane steps every trip) the cache traffic per second of a timed
    `run_points` call of ``n`` runs (2 slices of 1024 lanes in 2 threads)."""
    import _baselines as B
    import equinox as eqx

    import ltsf_jax as lj
    from ltsf_jax.solvers.batch import run_chunk, run_points
    from ltsf_jax.solvers.options import RunOptions
    from ltsf_jax.solvers.record import resolve_loop

    p = lj.FormationParams()
    model = lj.make_model(p.rho, p.kappa, 1)
    th, om = B.sample_points(n)
    rows = []
    for solver in solvers:
        record = resolve_loop(p, 1, RunOptions(orbits=orbits, solver=solver))
        settings = record.loop
        runs = n // 2  # one slice
        args = (model, jnp.asarray(th[:runs]), jnp.asarray(om[:runs]), jnp.full(runs, p.rho), jnp.full(runs, p.kappa),
                jnp.asarray(2 * np.pi * orbits), False, settings)
        dyn, static = eqx.partition(args, eqx.is_array)
        kernels = loop_body_kernels(compiled_text(lambda d: run_chunk.__wrapped__(*eqx.combine(d, static)), dyn))
        accesses = sum(r for r, _ in kernels) + len(kernels)
        ops = sum(o for _, o in kernels)
        gbs = None
        if solver != "tsit5":
            run = lambda: run_points(record, th, om, progress=False)
            run()
            walls = []
            for _ in range(3):
                t = time.perf_counter()
                out = run()
                walls.append(time.perf_counter() - t)
            gbs = accesses * 8 * float(np.sum(out["num_steps"])) / np.median(walls) / 1e9
        rows.append((solver, len(kernels), accesses, ops, gbs))
    return rows


def main(argv=None):
    import _baselines as B

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lanes", default="128,256,1024,4096", help="lane array lengths")
    ap.add_argument("--flops", default="8,32,128", help="flops per element and kernel")
    ap.add_argument("--kernels", type=int, default=64, help="lane arrays computed per trip")
    ap.add_argument("--outputs", default="1,4", help="lane arrays per kernel (1: the sweep's layout; k > 1: k stacked)")
    ap.add_argument("--window", type=int, default=32, help="carried lane arrays (working set)")
    ap.add_argument("--work", type=float, default=2e9, help="flops per thread and timed call")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.lanes, args.flops, args.outputs, args.work = "256", "8", "1,4", 2e7
    lanes_list = [int(x) for x in args.lanes.split(",")]
    flops_list = [int(x) for x in args.flops.split(",")]
    outputs_list = [int(x) for x in args.outputs.split(",")]
    if any(args.kernels % k for k in outputs_list):
        raise SystemExit(f"--kernels {args.kernels} must be a multiple of every --outputs value {outputs_list}")
    print(f"# XLA:CPU ceiling of a loop of small elementwise kernels — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"machine: {B.machine_line()}")
    print(f"load average at start: {os.getloadavg()}")
    peak = B.matmul_peak_gflops(1024 if args.smoke else 2048, repeats=3 if args.smoke else 10)
    print(f"FLOP limit: float64 numpy matmul on all cores, best of 10, measured now: {peak:.1f} GFLOP/s")
    print(f"{args.kernels} lane arrays per trip, 4 inputs each, window of {args.window} lane arrays, {args.threads} threads "
          f"(one loop each), XLA options {CPU_COMPILER_OPTIONS}\n")
    print("| lanes | flops / element / array | arrays per kernel | kernels per trip (HLO) | XLA flops per trip / own count "
          "| ns per array (median) | GFLOP/s (best / median of 3) | share of matmul peak | GB/s read + written |")
    print("|---|---|---|---|---|---|---|---|---|")
    for lanes, flops, outputs in itertools.product(lanes_list, flops_list, outputs_list):
        per_kernel = 8 + 2 * chain_flops(flops)  # own count, per element of an array
        trips = max(2, int(args.work / (args.kernels * lanes * per_kernel)))
        trip = make_trip(args.kernels, args.window, flops, outputs)
        run = lambda c, o, trip=trip, trips=trips: jax.lax.fori_loop(0, trips, lambda _, xs: trip(xs, o), c)
        carry = tuple(jnp.asarray(np.random.default_rng(k).uniform(0.5, 1.0, lanes)) for k in range(args.window))
        carry = carry if outputs == 1 else jnp.stack(carry)
        one = jnp.asarray(1.0)
        kernels = len(loop_body_kernels(compiled_text(run, carry, one)))
        xla = B.cost_flops(trip, carry, one)
        own = args.kernels * lanes * per_kernel
        f = jax.jit(run, compiler_options=CPU_COMPILER_OPTIONS)
        carries = [jax.tree.map(jnp.array, carry) for _ in range(args.threads)]
        jax.block_until_ready([f(c, one) for c in carries])  # compile, warm

        def timed():
            t = time.perf_counter()
            with ThreadPoolExecutor(args.threads) as pool:
                jax.block_until_ready(list(pool.map(lambda c: f(c, one), carries)))
            return time.perf_counter() - t

        walls = np.array([timed() for _ in range(3)])
        total = own * trips * args.threads
        gflops = total / walls / 1e9
        ns_kernel = np.median(walls) / (trips * args.kernels) * 1e9
        gbs = 5 * 8 * lanes * args.kernels * trips * args.threads / np.median(walls) / 1e9  # 4 reads + 1 write
        print(f"| {lanes} | {flops} | {outputs} | {kernels} | {xla / own:.2f} | {ns_kernel:.0f} | {gflops.max():.1f} / "
              f"{np.median(gflops):.1f} | {100 * np.median(gflops) / peak:.1f} % | {gbs:.0f} |")
    n, orbits = (64, 0.02) if args.smoke else (8192, 0.5)
    print("\nThe sweep's loops (situation 1, default settings), from their optimized HLO:\n")
    print("| solver | kernels per trip | lane-array reads + writes per trip | ops per lane per trip | ops per kernel "
          f"| cache traffic of a timed run_points (N = {n}, {orbits:g} orbit, 2 threads) |")
    print("|---|---|---|---|---|---|")
    for solver, k, acc, ops, gbs in sweep_loops(n=n, orbits=orbits):
        traffic = "— (lanes idle and retry)" if gbs is None else f"{gbs:.0f} GB/s"
        print(f"| {solver} | {k} | {acc} | {ops} | {ops / k:.1f} | {traffic} |")
    print(f"\nload average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
