"""Sweep throughput: trajectory-orbits per second of the project's batched sweep vs baselines.

Methods (situation 1, paper parameters, unstretched domain-map starts, rtol/atol as given):

- ``project``: ``ltsf_jax.solvers.batch.run_points`` (the batched core of ``sweep``);
  ``project-xla-default``: the same compiled with XLA's default CPU options instead of
  ``ltsf_jax.solvers.backend.CPU_COMPILER_OPTIONS`` (the lever's ratio, measured in this run);
  ``project-splitting``: ``run_points`` with ``solver="blanes_moan4"``, the fixed-step
  symplectic splitting (``--split-steps`` per orbit; tolerances unused; its 6 kick
  fields per step are counted as 6 RHS);
  ``project-float32``, ``project-splitting-float32``: the same two with ``dtype="float32"``
  (the loop's float32 tolerances, rtol 1e-6 / atol 1e-7, unless ``--f32-rtol``/``--f32-atol``);
- ``diffrax``: (a) plain ``jax.vmap`` over ``diffrax.diffeqsolve`` (Tsit5, PIDController,
  ``SaveAt(t1=True)``), same chunk size;
- ``numba``: (b) ``njit(parallel=True)`` adaptive Tsit5 loop, prange over initial
  conditions on all cores, same controller and per-step diagnostics;
- ``numba-lanes``: (b') the same steps and diagnostics with 16 runs per SIMD block and the
  step written out as straight-line code (a hand-fused kernel: what vector instructions
  across lanes reach on this CPU when no intermediate goes to memory);
- ``scipy``: (c) ``solve_ivp`` (RK45) in a Python loop on a subset, extrapolated, with
  the numba right-hand side (its best case); ``scipy-py``: (c') the same with that
  right-hand side interpreted (as a Python user would write it).

Each method runs in its own worker process (fresh compile, its own peak RSS). Times are
medians over ``--repeats``; wall and process CPU time (all threads) are both given, since
the 2-core machine is shared. With ``--rounds R`` the project and numba workers run R
times in turn (project, ..., numba, project, ...) and their times are medians over the
rounds, which spreads the box's slow spells over every method. Error: final angle
``alpha(T)`` of the first 8 points (the same 8 for every N) against diffrax Dopri8 at
rtol 1e-12; classes: agreement with the numba baseline's classes on all N points.

Usage::

    python benchmarks/sweep_throughput.py                    # default: a few minutes
    python benchmarks/sweep_throughput.py --sizes 256,1024,4096,16384,65536 --diffrax-max 1024
    python benchmarks/sweep_throughput.py --smoke            # seconds
    python benchmarks/sweep_throughput.py --sizes 4096,16384,65536 --project-only   # float32 vs float64
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
N_REF = 8


# the library; the same with XLA's default CPU compile options; with the splitting solver
PROJECT_WORKERS = ("project", "project-xla-default", "project-splitting", "project-float32", "project-splitting-float32")
BASELINE_ROUNDS_WORKERS = ("numba", "numba-lanes")  # with the project's, the methods each of ``--rounds`` runs again


def _merge_round(acc: dict, new: dict) -> dict:
    """Fold another round of one method into ``acc``: times become medians over rounds
    (``round_walls``/``round_cpus`` keep each round's), memory the maximum."""
    compiles = acc.setdefault("round_compile_s", [acc["compile_s"]])
    compiles.append(new["compile_s"])
    acc["compile_s"] = statistics.median(compiles)
    for n, e in new["sizes"].items():
        a = acc["sizes"][n]
        a.setdefault("round_walls", [a["wall_s"]]).append(e["wall_s"])
        a.setdefault("round_cpus", [a["cpu_s"]]).append(e["cpu_s"])
        a["wall_s"], a["cpu_s"] = statistics.median(a["round_walls"]), statistics.median(a["round_cpus"])
        a["max_rss_mb"] = max(a["max_rss_mb"], e["max_rss_mb"])
    return acc


def _lane_efficiency(steps, chunk):
    """sum of lane steps / (lanes x max steps in its chunk), chunks of ``chunk`` lanes."""
    import numpy as np

    steps = np.asarray(steps, dtype=float)
    tot, box = 0.0, 0.0
    for k in range(0, steps.size, chunk):
        s = steps[k:k + chunk]
        tot += s.sum()
        box += s.size * s.max()
    return tot / box


def _queue_efficiency(steps, omega_ratio, chunk, lanes, slices):
    """The same ratio for `run_queue`: runs taken in the sweep's order (decreasing
    ``|omega|``, chunks of ``chunk``, each split into ``slices`` strided slices) by the
    first free of ``lanes`` lanes of their slice."""
    import heapq

    import numpy as np

    steps = np.asarray(steps, dtype=float)[np.argsort(-np.abs(omega_ratio), kind="stable")]
    tot, box = 0.0, 0.0
    for k in range(0, steps.size, chunk):
        for i in range(slices):
            s = steps[k:k + chunk][i::slices]
            ends = [0.0] * min(lanes, s.size)
            for x in s:
                heapq.heappush(ends, heapq.heappop(ends) + x)
            tot += s.sum()
            box += len(ends) * max(ends)
    return tot / box


def worker(args) -> dict:
    import numpy as np

    import _baselines as B

    sizes = [int(s) for s in args.sizes.split(",")]
    res = {"method": args.worker, "rss_start_mb": B.max_rss_mb(), "sizes": {}}

    def timed(fn):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        return out, time.perf_counter() - w, time.process_time() - c

    if args.worker in PROJECT_WORKERS:
        import ltsf_jax.solvers.backend

        if args.worker == "project-xla-default":  # the lever check (`spawn` restores it --inprocess)
            ltsf_jax.solvers.backend.CPU_COMPILER_OPTIONS = {}
        import jax

        import ltsf_jax as lj
        from ltsf_jax.solvers.loop import default_lanes
        from ltsf_jax.solvers.batch import default_chunk_size, host_threads, run_points
        from ltsf_jax.solvers.record import resolve_loop

        chunk = default_chunk_size()

        split = dict(solver="blanes_moan4", steps_per_orbit=args.split_steps) if "splitting" in args.worker else {}
        if args.worker.endswith("float32"):
            tol = dict(dtype="float32", rtol=args.f32_rtol, atol=args.f32_atol)
        else:
            tol = dict(rtol=args.rtol, atol=args.atol)

        record = resolve_loop(B.PARAMS, 1, lj.RunOptions(orbits=args.orbits, **tol, **split))

        def run(th, om):
            return run_points(record, th, om, progress=False)

        th, om = B.sample_points(min(chunk, max(int(s) for s in args.sizes.split(","))))
        _, t_first, _ = timed(lambda: run(th, om))
        _, t_second, _ = timed(lambda: run(th, om))
        res["compile_s"] = max(t_first - t_second, 0.0)
    elif args.worker == "diffrax":
        from ltsf_jax.solvers.budget import default_max_steps

        solve = B.make_diffrax_solve(max_steps=default_max_steps(args.orbits))

        def run(th, om):
            return B.diffrax_vmap(th, args.orbits, args.rtol, args.atol, args.chunk_size, solve)

        y0 = B.initial_states(*B.sample_points(args.chunk_size))
        _, t_first, _ = timed(lambda: run(y0, None))
        _, t_second, _ = timed(lambda: run(y0, None))
        res["compile_s"] = max(t_first - t_second, 0.0)
    elif args.worker in ("numba", "numba-lanes"):
        res["compile_s"] = B.numba_warmup(lanes=args.worker == "numba-lanes")  # includes loading numba's disk cache
        solve = B.numba_lanes if args.worker == "numba-lanes" else B.numba_tsit5

        def run(th, om):
            return solve(th, args.orbits, args.rtol, args.atol)
    elif args.worker in ("scipy", "scipy-py"):
        B.numba_warmup()
        res["compile_s"] = 0.0
        rhs = B.python_rhs if args.worker == "scipy-py" else None

        def run(th, om):
            return B.scipy_solve(th, args.orbits, args.rtol, args.atol, rhs=rhs)
    else:
        raise SystemExit(f"unknown worker {args.worker}")

    for n in sizes:
        th, om = B.sample_points(n)
        # baselines take full initial states (computed outside the timing; the project
        # builds them inside its compiled chunk)
        a, b = (th, om) if args.worker in PROJECT_WORKERS else (B.initial_states(th, om), None)
        if args.worker in PROJECT_WORKERS and n < chunk:
            run(a, b)  # a chunk of n runs is another compiled shape: compile it outside the timing
        walls, cpus = [], []
        for _ in range(args.repeats if n <= 1024 else 1):
            out, w, c = timed(lambda: run(a, b))
            walls.append(w)
            cpus.append(c)
        entry = {"n": n, "wall_s": statistics.median(walls), "cpu_s": statistics.median(cpus), "walls": walls,
                 "max_rss_mb": B.max_rss_mb()}
        if args.worker in PROJECT_WORKERS:
            entry["alpha_T"] = (th[:N_REF] + out["total_rotation"][:N_REF]).tolist()
            entry["steps"] = int(out["num_steps"].sum())
            c = min(chunk, n)
            k = host_threads(jax.local_devices(), c)
            entry["lane_eff"] = _queue_efficiency(out["num_steps"], om, c, default_lanes(c // k, bool(split)), k)
            entry["classes"] = np.asarray(lj.classify(lj.Diagnostics(**out))).tolist()
            entry["failed"] = int(np.sum(out["status"] != 0))
        else:
            entry["alpha_T"] = B.final_angle(out["y1"][:N_REF]).tolist()
            entry["steps"] = int(out["num_steps"].sum())
            if args.worker == "diffrax":
                entry["lane_eff"] = _lane_efficiency(out["num_tries"], min(args.chunk_size, n))
                entry["lane_eff_accepted"] = _lane_efficiency(out["num_steps"], min(args.chunk_size, n))
                entry["failed"] = int(np.sum(out["status"] != 0))
            if args.worker in ("numba", "numba-lanes"):
                entry["classes"] = B.numba_classes(out).tolist()
                entry["failed"] = int(np.sum(out["status"] != 0))
            if args.worker == "numba-lanes":
                entry["lane_eff"] = _queue_efficiency(out["num_steps"], om, n, B.LANES, B.lane_blocks(n))
        res["sizes"][str(n)] = entry
    return res


def spawn(method, sizes, args) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", method, "--sizes", ",".join(map(str, sizes)),
           "--orbits", str(args.orbits), "--rtol", str(args.rtol), "--atol", str(args.atol),
           "--chunk-size", str(args.chunk_size), "--repeats", str(args.repeats), "--split-steps", str(args.split_steps),
           "--f32-rtol", str(args.f32_rtol), "--f32-atol", str(args.f32_atol)]
    if args.inprocess:
        import ltsf_jax.solvers.backend

        sub = argparse.Namespace(**{**vars(args), "worker": method, "sizes": ",".join(map(str, sizes))})
        tuned = ltsf_jax.solvers.backend.CPU_COMPILER_OPTIONS
        try:
            return worker(sub)
        finally:  # a worker may change the options of this shared process
            ltsf_jax.solvers.backend.CPU_COMPILER_OPTIONS = tuned
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"worker {method} failed:\n{p.stderr[-4000:]}")
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="256,1024,4096")
    ap.add_argument("--orbits", type=float, default=1.0)
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--atol", type=float, default=1e-9)
    ap.add_argument("--chunk-size", type=int, default=256, help="lanes per chunk of (a); the project runs with its defaults")
    ap.add_argument("--repeats", type=int, default=2, help="repeats per size (sizes > 1024: one)")
    ap.add_argument("--split-steps", type=int, default=1024, help="steps per orbit of project-splitting")
    ap.add_argument("--f32-rtol", type=float, default=1e-6, help="rtol of project-float32")
    ap.add_argument("--f32-atol", type=float, default=1e-7, help="atol of project-float32")
    ap.add_argument("--project-only", action="store_true",
                    help="only the project's workers (float64 and float32): no baselines, no speed-up over them")
    ap.add_argument("--rounds", type=int, default=1,
                    help="run the project and numba workers this many times in turn; times are medians over rounds")
    ap.add_argument("--diffrax-max", type=int, default=1024, help="largest N run with (a); above: extrapolated")
    ap.add_argument("--scipy-subset", type=int, default=3, help="points run with (c), extrapolated to every N")
    ap.add_argument("--smoke", action="store_true", help="tiny configuration (seconds)")
    ap.add_argument("--inprocess", action="store_true",
                    help="run every method in this process (peak RSS is then shared; --smoke sets it)")
    ap.add_argument("--json", help="also write the raw results here")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.smoke:
        args.sizes, args.orbits, args.chunk_size, args.repeats = "16,32", 0.05, 16, 1
        args.diffrax_max, args.scipy_subset, args.inprocess, args.rounds = 32, 1, True, 2
    if args.worker:
        print("RESULT " + json.dumps(worker(args)))
        return

    import numpy as np

    import _baselines as B
    import jax.numpy as jnp
    import ltsf_jax as lj
    from ltsf_jax.solvers.stepper import erk_step, rms_error_ratio

    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"# sweep throughput — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"machine: {B.machine_line()}")
    print(f"load average at start: {os.getloadavg()}")
    print(f"config: situation 1, unstretched starts theta0~U(-1.5,1.5), omega/Omega~U(-6,6), orbits={args.orbits}, "
          f"rtol={args.rtol}, atol={args.atol}, chunk_size={args.chunk_size}, repeats={args.repeats}, rounds={args.rounds}\n")

    # FLOP counts (XLA cost analysis) and the machine's FLOP limit (big float64 matmul)
    model = lj.make_model(B.RHO, B.KAPPA, 1)
    y = jnp.asarray(B.initial_states([0.1], [1.0])[0])
    f_rhs = B.cost_flops(lambda y: lj.full_vector_field(0.0, y, model), y)

    def step(y, f0, dt):
        y1, e, f1 = erk_step(lj.full_vector_field, 0.0, y, f0, dt, model)
        return y1, f1, rms_error_ratio(y, y1, e, 1e-8, 1e-9)

    f_step = B.cost_flops(step, y, y, 0.01)
    from ltsf_jax.physics.dynamics import full_components
    from ltsf_jax.solvers.backend import OwnBuffer
    from ltsf_jax.solvers.layouts import splitting_parts
    from ltsf_jax.solvers.loop import SPLITTINGS
    from ltsf_jax.solvers.record import LoopSettings
    from ltsf_jax.solvers.stepper import splitting_step

    full = LoopSettings(solver="blanes_moan4", reduce_plane=False).layout(model, stacked=False)

    def split_step(y, g0, dt):  # the 18-state splitting step with its own kick fields (g0 carried in)
        parts = splitting_parts(full, model, dt, SPLITTINGS["blanes_moan4"], OwnBuffer.from_traced(dt))  # buffered as in the loop
        return splitting_step(*parts, 0.0, full_components(y), tuple(g0), dt)

    f_split = B.cost_flops(split_step, y, jnp.zeros(9), 0.01)
    peak = B.matmul_peak_gflops(1024 if args.smoke else 2048)
    print(f"XLA cost analysis: RHS {f_rhs:.0f} flops (+ transcendentals), Tsit5 step incl. error norm {f_step:.0f} flops, "
          f"splitting step (6 kick fields, 6 flights) {f_split:.0f} flops; counted work = accepted steps x 6 RHS = "
          f"{6 * f_rhs:.0f} flops/step (whole-step count in brackets: the splitting's for its row, Tsit5's for the others)")
    print(f"FLOP limit: float64 numpy matmul on all cores, measured now: {peak:.1f} GFLOP/s\n")

    # reference
    th, om = B.sample_points(N_REF)
    t = time.perf_counter()
    ref = B.reference_final(B.initial_states(th, om), args.orbits, 1e-12)
    ref13 = B.reference_final(B.initial_states(th, om), args.orbits, 1e-13)
    alpha_ref = B.final_angle(ref)
    ref_self = B.angle_error(alpha_ref, B.final_angle(ref13))
    print(f"reference: diffrax Dopri8 rtol 1e-12 on {N_REF} points ({time.perf_counter() - t:.1f} s); "
          f"vs rtol 1e-13: median {np.median(ref_self):.1e}, max {ref_self.max():.1e} rad\n")

    results = {}
    rounds_workers = PROJECT_WORKERS if args.project_only else (*PROJECT_WORKERS, *BASELINE_ROUNDS_WORKERS)
    for r in range(args.rounds):  # rounds interleave the compared methods; (a) and (c) run once
        once = [("diffrax", [n for n in sizes if n <= args.diffrax_max] or sizes[:1])] if r == 0 and not args.project_only else []
        for method, msizes in (*((m, sizes) for m in rounds_workers), *once):
            t = time.perf_counter()
            out = spawn(method, msizes, args)
            results[method] = out if r == 0 else _merge_round(results[method], out)
            print(f"[round {r + 1}: {method} done in {time.perf_counter() - t:.0f} s]", file=sys.stderr)
    baselines = () if args.project_only else ("diffrax", "numba", "numba-lanes", "scipy", "scipy-py")
    if not args.project_only:
        results["scipy"] = spawn("scipy", [args.scipy_subset], args)
        results["scipy-py"] = spawn("scipy-py", [args.scipy_subset], args)

    rows, ratios = [], []
    class_ref = "project" if args.project_only else "numba"  # whose classes the others are compared with
    cls_ref = {n: np.array(results[class_ref]["sizes"][str(n)]["classes"]) for n in sizes}

    def per_to(e, n):
        return e["wall_s"] / (n * args.orbits) * 1e3, e["cpu_s"] / (n * args.orbits) * 1e3

    eff_table = {}
    for n in sizes:
        row_times = {}
        for method in (*PROJECT_WORKERS, *baselines):
            r = results[method]
            measured = sorted(int(k) for k in r["sizes"])
            key = str(n) if str(n) in r["sizes"] else str(measured[-1])
            e = r["sizes"][key]
            extrap = int(key) != n
            ms_w, ms_c = per_to(e, int(key))
            row_times[method] = ms_w, ms_c
            err = B.angle_error(np.array(e["alpha_T"]), alpha_ref[: len(e["alpha_T"])])
            gflops = e["steps"] * 6 * f_rhs / e["wall_s"] / 1e9
            gflops_step = e["steps"] * (f_split if method == "project-splitting" else f_step) / e["wall_s"] / 1e9
            cls = ""
            if "classes" in e and not extrap and method != class_ref:
                cls = f"{100 * np.mean(np.array(e['classes']) == cls_ref[n]):.1f}%"
            elif method == class_ref:
                cls = "(reference)"
            lane = f"{e['lane_eff']:.2f}" if "lane_eff" in e else "n/a"
            if method == "diffrax" and "lane_eff_accepted" in e:
                lane += f" ({e['lane_eff_accepted']:.2f})"
            label = {"project": "project run_points", "project-xla-default": "project, XLA's default CPU options",
                     "project-splitting": f"project run_points, blanes_moan4 ({args.split_steps} steps / orbit)",
                     "project-float32": f"project run_points, float32 (rtol {args.f32_rtol:g}, atol {args.f32_atol:g})",
                     "project-splitting-float32": f"project run_points, blanes_moan4, float32",
                     "diffrax": "(a) vmap diffeqsolve", "numba": "(b) numba Tsit5",
                     "numba-lanes": "(b') numba Tsit5, SIMD across lanes", "scipy": "(c) scipy RK45",
                     "scipy-py": "(c') scipy RK45, Python RHS"}[method]
            ex = f" (extrap. from N={key})" if extrap else ""
            rows.append(
                f"| {n} | {label}{ex} | {ms_w:.2f} | {ms_c:.2f} | {1e3 / ms_w:.0f} | {r['compile_s']:.1f} | "
                f"{e['max_rss_mb']:.0f} | {lane} | {gflops:.2f} ({gflops_step:.1f}) | "
                f"{100 * gflops / peak:.2f}% ({100 * gflops_step / peak:.1f}%) | {np.median(err):.1e} / {err.max():.1e} | "
                f"{e.get('steps', 0) / (int(key) * args.orbits):.0f} | {cls} |")
        p = row_times["project"]
        cells = [f"{row_times[m][0] / p[0]:.2f}× ({row_times[m][1] / p[1]:.2f}×)" for m in baselines]
        d = row_times["project-xla-default"]
        cells.append(f"{d[0] / p[0]:.2f}× ({d[1] / p[1]:.2f}×)")
        sp = row_times["project-splitting"]
        versus_b = "" if args.project_only else f"; vs (b) {row_times['numba'][0] / sp[0]:.2f}× ({row_times['numba'][1] / sp[1]:.2f}×)"
        cells.append(f"{p[0] / sp[0]:.2f}× ({p[1] / sp[1]:.2f}×){versus_b}")
        for f64, f32 in (("project", "project-float32"), ("project-splitting", "project-splitting-float32")):
            a, b = row_times[f64], row_times[f32]
            mem = results[f64]["sizes"][str(n)]["max_rss_mb"] / results[f32]["sizes"][str(n)]["max_rss_mb"]
            cells.append(f"{a[0] / b[0]:.2f}× ({a[1] / b[1]:.2f}×), RSS {mem:.2f}×")
        ratios.append(f"| {n} | " + " | ".join(cells) + " |")
        eff_table[n] = row_times
    print("| N | method | ms / traj-orbit (wall) | CPU ms / traj-orbit | traj-orbits/s | compile s | peak RSS MiB | "
          "lane eff. | GFLOP/s RHS (step) | FLOP share RHS (step) | final-angle err med / max [rad] | steps / traj-orbit | "
          "classes = numba |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    print("\nSpeed-up of the project over each baseline (time ratio baseline / project, wall (CPU)); float32 over "
          "float64: time ratio float64 / float32 and peak-RSS ratio:\n")
    heads = ["vs (a) vmap diffeqsolve", "vs (b) numba Tsit5", "vs (b') numba, SIMD across lanes", "vs (c) scipy RK45",
             "vs (c') Python RHS"][: len(baselines)]
    heads += ["vs the project with XLA's default CPU options (`ltsf_jax.solvers.backend.CPU_COMPILER_OPTIONS`)",
              "splitting over the project" + ("" if args.project_only else " (and over (b))"),
              "float32 over float64, Tsit5", "float32 over float64, splitting"]
    print("| N | " + " | ".join(heads) + " |")
    print("|---|" + "---|" * len(heads))
    print("\n".join(ratios))
    print("\npeak RSS (VmHWM) of each worker after imports and before compiling: " + ", ".join(
        f"{m} {results[m]['rss_start_mb']:.0f} MiB" for m in (*PROJECT_WORKERS, *baselines)))
    print("failed lanes: " + ", ".join(
        f"{m} {sum(e.get('failed', 0) for e in results[m]['sizes'].values())}" for m in (*PROJECT_WORKERS, *baselines) if not m.startswith("scipy")))
    print(f"load average at end: {os.getloadavg()}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"args": vars(args), "results": results, "flops_rhs": f_rhs, "flops_step": f_step,
                       "peak_gflops": peak}, fh)


if __name__ == "__main__":
    main()
