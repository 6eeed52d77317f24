"""The bodies of the ``ltsf`` commands ``domain``, ``simulate`` and ``table``: each takes the
parsed arguments (`ltsf_jax.interface.cli.build_parser`), computes, prints and writes.

JAX and the library load here, inside the commands, after the arguments are parsed and
every output path is checked (`ltsf_jax.interface.cli`).
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from . import outputs, precheck
from .flags import options_of, params_of

if TYPE_CHECKING:
    from matplotlib.figure import Figure


WHERE_WIDTH = 52  # the widest class change: "[1.3555, 1.3572] fragmented, 81% not pendulum-like"


class Saved:
    """What a command has made safe so far, for the line printed on Ctrl-C."""

    store: str | None = None

    @classmethod
    def describe(cls) -> str:
        if cls.store is None or not outputs.is_zarr_store(Path(cls.store)):
            return (
                "nothing was written (with --store FILE.zarr, finished chunks are kept and a rerun resumes)"
            )
        # imported at interrupt time only: reading the store's flags needs zarr
        from ..storage.store import store_progress, store_runs

        (done, total), (runs, all_runs) = store_progress(cls.store), store_runs(cls.store)
        return (
            f"{done} of {total} chunks ({runs} of {all_runs} runs, {runs / max(all_runs, 1):.0%}) are in "
            "the store "
            f"{cls.store}; rerun the same command to resume"
        )


def domain(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import matplotlib

    from ..analyses.sweep import sweep
    from ..solvers.diagnostics import SolveStatus
    from .plotting import domain_map

    matplotlib.use("Agg")
    t = time.perf_counter()
    options = options_of(
        args,
        solver=args.solver,
        steps_per_orbit=args.steps_per_orbit,
        dtype=args.dtype,
        early_exit=args.early_exit,
        beads=args.beads,
    )
    kw: dict[str, Any] = dict(collapse_threshold=args.threshold, progress=not args.quiet)
    if args.adaptive:
        kw["refine"] = precheck.refinement(args)
    if args.store is not None:  # resumable: computes only the chunks not yet in the store
        # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
        from ..storage.executors import sweep_to_store

        Saved.store = args.store
        ds, report = sweep_to_store(
            params_of(args),
            args.situation,
            args.theta0,
            args.omega,
            args.store,
            options,
            executor=args.executor,
            address=args.address,
            chunk_size=args.chunk_size,
            **kw,
        )
        print(f"store {args.store}: {report.summary()}")
        ds = ds.drop_vars("done").load()
    else:
        if args.chunk_size is not None:
            kw["chunk_size"] = args.chunk_size
        ds = sweep(params_of(args), args.situation, args.theta0, args.omega, options, **kw)
    elapsed = time.perf_counter() - t
    counts = {
        label: int((ds["motion"] == code).sum())
        for code, label in zip(ds["motion"].attrs["flag_values"], ds["motion"].attrs["flag_meanings"].split())
    }
    computed = int((ds["computed"] == 1).sum())
    adaptive = f" (an adaptive map: {computed} computed, the rest filled)" if args.adaptive else ""
    ended = int((ds["status"] == int(SolveStatus.DECIDED)).sum())
    early = f"; {ended} ended early, their class decided" if args.early_exit else ""
    print(
        f"situation {args.situation}: {ds['motion'].size} runs{adaptive} of {args.orbits:g} orbits in "
        f"{elapsed:.1f} s; " + ", ".join(f"{k}: {v}" for k, v in counts.items()) + early
    )
    if args.orbits < 1.0:
        print(
            f"note: over {args.orbits:g} orbit a swing and a spin are not told apart yet: the classes are "
            "provisional "
            "(docs/model.md §7; the paper's horizon is 10 orbits)"
        )
    problems = []
    if args.out:

        def write_zarr(path):
            with warnings.catch_warnings():  # zarr 3 notes that consolidated metadata is an extension
                warnings.simplefilter("ignore", UserWarning)
                ds.to_zarr(path, mode="w")

        where, problem = outputs.write_or_rescue(write_zarr, Path(args.out), "--out")
        print(f"wrote {where}")
        problems += [problem] if problem else []
    if args.plot:
        fig = cast("Figure", domain_map(ds).figure)  # a figure of its own, not a subfigure
        where, problem = outputs.write_or_rescue(
            lambda path: fig.savefig(path, dpi=130), Path(args.plot), "--plot"
        )
        print(f"wrote {where}")
        problems += [problem] if problem else []
    if args.html:
        from .page import to_html  # imported when asked: the page needs bokeh

        page = to_html(ds, examples_per_class=args.examples)

        def write_page(path: Path) -> None:
            path.write_text(page, encoding="utf-8")

        where, problem = outputs.write_or_rescue(write_page, Path(args.html), "--html")
        print(f"wrote {where}")
        problems += [problem] if problem else []
    if problems:
        raise OSError("; ".join(problems) + " (the result was saved in the folder named above instead)")


def simulate(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import matplotlib

    from ..analyses.classify import Motion, classify
    from ..physics.tension_law import TensionLaw
    from ..solvers.integrate import simulate
    from ..solvers.loop import diagnose
    from .plotting import trajectory_summary

    matplotlib.use("Agg")
    params = params_of(args)
    options = options_of(args, prestretch=args.prestretch, model=args.model, beads=args.beads)
    traj = simulate(params, args.situation, args.theta0, args.omega, options)
    d = np.asarray(traj.tether_distances_m)
    J = np.asarray(traj.jacobi_m2_s2(params))
    print(
        f"situation {args.situation}, theta0 = {args.theta0:g} rad, omega0/Omega = {args.omega:g}, "
        f"{args.orbits:g} orbits ({args.model} model)"
    )
    print(f"  success: {bool(traj.success)} ({int(traj.num_steps)} steps)")
    print(
        f"  min d01 = {d[:, 0].min():.1f} m, min d02 = {d[:, 1].min():.1f} m, max = {d.max():.1f} m (L0 = "
        f"{params.length_unit_m:g} m)"
    )
    worked = [name for name in ("reel", "thrust") if getattr(options, name) is not None]
    if params.eccentricity != 0.0:
        print("  Jacobi integral: none on an eccentric orbit (docs/model.md §9)")
    elif traj.orbit_position_m is not None:
        r = np.linalg.norm(np.asarray(traj.orbit_position_m), axis=1)
        print(
            f"  Jacobi integral: none under J2 or drag (docs/model.md §13.4); O's radius changed by "
            f"{r[-1] - r[0]:+.1f} m"
        )
    elif worked:
        print(
            f"  Jacobi integral: changed by {(J[-1] - J[0]) / abs(J[0]):+.3e} of J(0), the "
            f"{' and '.join(worked)}'s work (docs/model.md §11, §12)"
        )
    else:
        print(
            f"  Jacobi integral drift (max over samples, relative): {np.abs(J - J[0]).max() / abs(J[0]):.2e}"
        )
    if options.thrust is not None:
        print("  motion class: not judged (the batched loop that classifies runs has no thrust)")
    elif isinstance(options.reel, TensionLaw):
        print("  motion class: not judged (the batched loop that classifies runs has no tension law)")
    elif args.model == "full":
        diag = diagnose(params, args.situation, args.theta0, args.omega, options.replace(model=None))
        print(f"  motion class (docs/model.md §7): {Motion(int(classify(diag))).label}")
    if args.plot:
        fig = trajectory_summary(
            traj, title=f"situation {args.situation}: theta0 = {args.theta0:g}, omega0/Omega = {args.omega:g}"
        )
        where, problem = outputs.write_or_rescue(
            lambda path: fig.savefig(path, dpi=130), Path(args.plot), "--plot"
        )
        print(f"wrote {where}")
        if problem:
            raise OSError(problem + " (the figure was saved in the folder named above instead)")
    if args.animate:
        from .animation import animate  # imported when asked, like the figures above

        movie = animate(
            traj,
            fps=args.fps,
            title=f"situation {args.situation}: theta0 = {args.theta0:g}, omega0/Omega = {args.omega:g}",
        )

        def write_movie(path: Path) -> None:
            movie.save(path)

        where, problem = outputs.write_or_rescue(write_movie, Path(args.animate), "--animate")
        print(f"wrote {where}")
        if problem:
            raise OSError(problem + " (the animation was saved in the folder named above instead)")


def table(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..analyses.search import SearchOptions
    from ..analyses.taut import critical_table, shown
    from ..solvers.record import resolve_loop

    params = params_of(args)
    options = options_of(
        args, solver=args.solver, steps_per_orbit=args.steps_per_orbit, dtype=args.dtype, beads=args.beads
    )
    resolved = resolve_loop(params, args.situation, options).options
    solver = (
        f"{resolved.solver}, {resolved.steps_per_orbit} steps per orbit"
        if resolved.solver == "blanes_moan4"
        else f"{resolved.solver}, rtol {resolved.rtol:g}"
    ) + ("" if args.dtype == "float64" else f", {args.dtype}")
    solver += f", {args.beads} beads per tether" if args.beads else ""
    print(
        f"Critical |omega0/Omega| at theta0 = {args.theta0:g}, situation {args.situation}, {args.orbits:g} "
        "orbits "
        f"(mother {args.mother or 'default'}, {solver}, collapse below {args.threshold:g} L0, bracket width "
        f"{args.tol:g})"
    )
    print(
        "  class boundary: where the motion class changes on the line; taut boundary: the root of the "
        "smooth indicator"
    )
    print(
        "  (first slack of a taut tether, exact jvp). Where the classes alternate (fragmented), no single "
        "number is claimed:"
    )
    print(
        "  the onset interval runs from the first value of the new class to the last value of the old class."
    )
    head = (
        f"{'sign':>4} | {'start':<13} | {'method':<15} | {'boundary':<14} | {'quantity':<14} | "
        f"{'value':>7} | {'class change in':<{WHERE_WIDTH}} | {'s':>4}"
    )
    print(head)
    print("-" * len(head), flush=True)
    notes = []
    columns = 3 if args.method != "bisection" else 2

    def print_row(row):
        sign, start, method, r, seconds = row
        for s in (r.pendulum, r.spinning):
            name = "pendulum limit" if s.boundary == "pendulum" else "spinning onset"
            used = method + ("*" if method == "gradient" and s.method != "gradient" else "")
            value, where = shown(s)
            quantity = s.quantity if value != "-" or s.fragmented else "-"
            print(
                f"{'-' if sign < 0 else '+':>4} | {start:<13} | {used:<15} | {name:<14} | {quantity:<14} | "
                f"{value:>7} | {where:<{WHERE_WIDTH}} | {seconds:4.0f}"
            )
            if s.note and method == "gradient":
                notes.append(f"  * {'-' if sign < 0 else '+'} {name}: {s.note}")
        done = len(rows_seen) + 1
        rows_seen.append(row)
        if done < 2 * columns and not args.quiet:
            print(f"  ... {done} of {2 * columns} searches done", file=sys.stderr, flush=True)

    rows_seen: list = []
    if not args.quiet:
        print(
            f"  ({2 * columns} searches; each row appears when its search ends)", file=sys.stderr, flush=True
        )
    search = SearchOptions(theta0=args.theta0, tol=args.tol, collapse_threshold=args.threshold)
    critical_table(
        params, args.situation, options, search, gradient=args.method != "bisection", on_row=print_row
    )
    if notes:
        print("gradient* fell back to the class boundary:")
        print("\n".join(notes))
    if args.situation == 1:
        print(
            "published (docs/model.md §7, omega0 < 0, unstretched start): pendulum-like below 1.33, "
            "spinning above 1.83"
        )
