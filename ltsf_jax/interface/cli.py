"""The ``ltsf`` command line: ``domain``, ``simulate`` and ``table`` (``ltsf CMD --help``).

Switches float64 on (docs/model.md §2) and prints input errors as one line, without a
traceback. The run flags (``--orbits``, ``--mother``, ``--rtol``, ...) build one
`ltsf_jax.RunOptions` that every computation of a command uses.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

SOLVER_CHOICES = ("tsit5", "dopri5", "dopri8", "blanes_moan4")  # `ltsf_jax.solvers.options.SOLVERS`, without importing jax for --help


def _range(text: str):
    """``START:STOP:N`` -> ``numpy.linspace(START, STOP, N)`` (``pi`` allowed in START/STOP)."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected START:STOP:N, got {text!r}")
    try:
        start, stop = (float(eval(p, {"__builtins__": {}}, {"pi": math.pi})) for p in parts[:2])
        n = int(parts[2])
    except Exception:
        raise argparse.ArgumentTypeError(f"expected numbers in START:STOP:N, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"N must be >= 1 in START:STOP:N, got {text!r}")
    return np.linspace(start, stop, n)


def _params(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..physics.params import FormationParams

    return FormationParams(
        mass_kg=args.mass_kg, rest_length_m=args.rest_length_m, axial_stiffness_N=args.axial_stiffness_N,
        orbit_rate_rad_s=args.orbit_rate_rad_s,
    )


def _options(args, **extra):
    """The `RunOptions` of the command's run flags."""
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..solvers.options import RunOptions

    return RunOptions(orbits=args.orbits, mother=args.mother, rtol=args.rtol, atol=args.atol, **extra)


def _common(p: argparse.ArgumentParser):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..physics.params import FormationParams

    d = FormationParams()
    p.add_argument("--situation", type=int, default=1, help="situation 1, 2 or 3 (docs/model.md §3); default 1")
    p.add_argument("--orbits", type=float, default=10.0, help="horizon in orbital periods (default 10)")
    p.add_argument("--mother", choices=("free", "held"), default=None, help="mother satellite mode (default: per situation)")
    p.add_argument("--rtol", type=float, default=None, help="relative tolerance (default 1e-8)")
    p.add_argument("--atol", type=float, default=None, help="absolute tolerance in units of L0 (default 1e-9)")
    g = p.add_argument_group("formation parameters (SI, paper defaults)")
    g.add_argument("--mass-kg", type=float, default=d.mass_kg)
    g.add_argument("--rest-length-m", type=float, default=d.rest_length_m)
    g.add_argument("--axial-stiffness-N", type=float, default=d.axial_stiffness_N)
    g.add_argument("--orbit-rate-rad-s", type=float, default=d.orbit_rate_rad_s)


def _domain(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import matplotlib

    from ..analyses.sweep import sweep
    from .plotting import domain_map

    matplotlib.use("Agg")
    t = time.perf_counter()
    options = _options(args, solver=args.solver, steps_per_orbit=args.steps_per_orbit)
    kw = dict(collapse_threshold=args.threshold, progress=not args.quiet)
    if args.chunk_size is not None:
        kw["chunk_size"] = args.chunk_size
    if args.store is None and (args.executor != "serial" or args.address is not None):
        raise ValueError("--executor ray and --address need --store (the workers write into it)")
    if args.store is not None:  # resumable: computes only the chunks not yet in the store
        # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
        from ..storage.executors import sweep_to_store

        ds, report = sweep_to_store(_params(args), args.situation, args.theta0, args.omega, args.store, options,
                                    executor=args.executor, address=args.address, **kw)
        print(f"store {args.store}: {report.summary()}")
        ds = ds.drop_vars("done").load()
    else:
        ds = sweep(_params(args), args.situation, args.theta0, args.omega, options, **kw)
    elapsed = time.perf_counter() - t
    counts = {label: int((ds["motion"] == code).sum()) for code, label in zip(ds["motion"].attrs["flag_values"], ds["motion"].attrs["flag_meanings"].split())}
    print(f"situation {args.situation}: {ds['motion'].size} runs of {args.orbits:g} orbits in {elapsed:.1f} s; " + ", ".join(f"{k}: {v}" for k, v in counts.items()))
    if args.out:
        with warnings.catch_warnings():  # zarr 3 notes that consolidated metadata is an extension
            warnings.simplefilter("ignore", UserWarning)
            ds.to_zarr(args.out, mode="w")
        print(f"wrote {args.out}")
    if args.plot:
        ax = domain_map(ds)
        ax.figure.savefig(args.plot, dpi=130)
        print(f"wrote {args.plot}")


def _simulate(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import matplotlib

    from ..analyses.classify import Motion, classify
    from ..solvers.integrate import simulate
    from ..solvers.loop import diagnose
    from .plotting import trajectory_summary

    matplotlib.use("Agg")
    params = _params(args)
    options = _options(args, prestretch=args.prestretch)
    traj = simulate(params, args.situation, args.theta0, args.omega, options, model=args.model)
    d = np.asarray(traj.tether_distances_m)
    J = np.asarray(traj.jacobi_m2_s2(params))
    print(f"situation {args.situation}, theta0 = {args.theta0:g} rad, omega0/Omega = {args.omega:g}, {args.orbits:g} orbits ({args.model} model)")
    print(f"  success: {bool(traj.success)} ({int(traj.num_steps)} steps)")
    print(f"  min d01 = {d[:, 0].min():.1f} m, min d02 = {d[:, 1].min():.1f} m, max = {d.max():.1f} m (L0 = {params.rest_length_m:g} m)")
    print(f"  Jacobi integral drift (max over samples, relative): {np.abs(J - J[0]).max() / abs(J[0]):.2e}")
    if args.model == "full":
        diag = diagnose(params, args.situation, args.theta0, args.omega, options)
        print(f"  motion class (docs/model.md §7): {Motion(int(classify(diag))).label}")
    if args.plot:
        fig = trajectory_summary(traj, title=f"situation {args.situation}: theta0 = {args.theta0:g}, omega0/Omega = {args.omega:g}")
        fig.savefig(args.plot, dpi=130)
        print(f"wrote {args.plot}")


def _table(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..analyses.critical import critical_omega, critical_values

    params = _params(args)
    options = _options(args)
    print(f"Critical |omega0/Omega| at theta0 = {args.theta0:g}, situation {args.situation}, {args.orbits:g} orbits")
    print("  paper start (unstretched): class bisection to width {0:g}; pre-stretched start: gradient (Newton on the".format(args.tol))
    print("  taut-boundary indicator, exact jvp) and class bisection side by side ('*' = gradient fell back to bisection)")
    head = f"{'sign':>4} | {'paper: pendulum':>15} {'spinning':>9} | {'gradient: pend.':>15} {'spin.':>8} | {'bisection: pend.':>16} {'spin.':>8} | {'time s':>6}"
    print(head)
    print("-" * len(head))
    for sign in (-1, 1):
        t = time.perf_counter()
        cv = critical_values(params, args.situation, options, theta0=args.theta0, sign=sign, tol=args.tol)
        kw = dict(theta0=args.theta0, sign=sign, tol=args.tol)
        grad = critical_omega(params, args.situation, options, method="gradient", **kw) if args.method != "bisection" else None
        bis = critical_omega(params, args.situation, options, method="bisection", **kw)
        mark = lambda s: f"{s.value:7.4f}{'*' if s.method != 'gradient' else ' '}"
        g_p, g_s = (mark(grad.pendulum), mark(grad.spinning)) if grad else ("-", "-")
        print(f"{'-' if sign < 0 else '+':>4} | {cv.pendulum_limit:15.4f} {cv.spinning_onset:9.4f} | {g_p:>15} {g_s:>8} | "
              f"{bis.pendulum_limit:16.4f} {bis.spinning_onset:8.4f} | {time.perf_counter() - t:6.0f}")
        for s in (grad.pendulum, grad.spinning) if grad else ():
            if s.note:
                print(f"     {s.boundary}: {s.note}")
    if args.situation == 1:
        print("published (docs/model.md §7, omega0 < 0): pendulum-like below 1.33, spinning above 1.83")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ltsf", description="Linear tethered satellite formations: simulate, map motion domains, find critical spin rates.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("domain", help="map motion classes over a (theta0, omega0/Omega) grid", description="Map motion classes (docs/model.md §7) over a grid of initial conditions.")
    _common(p)
    p.add_argument("--theta0", type=_range, default=_range("-1.5:1.5:25"), help="theta0 grid START:STOP:N in rad, inside (-pi/2, pi/2) (default -1.5:1.5:25)")
    p.add_argument("--omega", type=_range, default=_range("-6:6:49"), help="omega0/Omega grid START:STOP:N (default -6:6:49)")
    p.add_argument("--threshold", type=float, default=0.95, help="tether collapse threshold as a fraction of L0 (default 0.95)")
    p.add_argument("--solver", choices=SOLVER_CHOICES, default="tsit5",
                   help="tsit5 (default, adaptive: --rtol/--atol), dopri5, dopri8, or blanes_moan4: fixed-step symplectic "
                        "splitting with exact Coriolis rotation, --steps-per-orbit steps per orbit (faster maps, looser runs)")
    p.add_argument("--steps-per-orbit", type=int, default=1024, help="steps per orbit of --solver blanes_moan4 (default 1024)")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per compiled batch, one progress tick (default: 8192 on a CPU, 65536 on an accelerator; with --store 2048, the store's tile)")
    p.add_argument("--out", help="write the dataset to this zarr store")
    p.add_argument("--store", help="resumable chunked zarr store: each finished chunk is written at once; rerunning the same command computes only the missing chunks (a store with other settings is refused)")
    p.add_argument("--executor", choices=("serial", "ray"), default="serial", help="where chunks run: this process (default) or a Ray cluster (needs --store)")
    p.add_argument("--address", default=None, help="Ray cluster address ('auto': the running cluster; default: start a local one)")
    p.add_argument("--plot", help="write the domain map to this PNG")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_domain)

    p = sub.add_parser("simulate", help="simulate one initial condition", description="Simulate one initial condition; print a summary, optionally plot it.")
    _common(p)
    p.add_argument("--theta0", type=float, default=0.0, help="initial angle in rad (default 0)")
    p.add_argument("--omega", type=float, default=-1.0, help="initial spin rate omega0/Omega (default -1)")
    p.add_argument("--model", choices=("full", "reduced"), default="full", help="18-state full or 4-state reduced model")
    p.add_argument("--prestretch", action="store_true", help="start at the static equilibrium length")
    p.add_argument("--plot", help="write trajectory, distances and spin rate to this PNG")
    p.set_defaults(func=_simulate)

    p = sub.add_parser("table", help="critical spin rates at theta0 = 0 (paper's tables 2-4)", description="Critical |omega0/Omega| for both signs of omega0 by batched grid refinement.")
    _common(p)
    p.add_argument("--theta0", type=float, default=0.0, help="initial angle in rad (default 0)")
    p.add_argument("--tol", type=float, default=0.005, help="final bracket width of the bisections (default 0.005)")
    p.add_argument("--method", choices=("both", "bisection"), default="both", help="'bisection' skips the gradient search")
    p.set_defaults(func=_table)
    return parser


def _join_negative_ranges(argv: list[str]) -> list[str]:
    """``--theta0 -1.5:1.5:25`` -> ``--theta0=-1.5:1.5:25`` (argparse takes ``-1.5:...`` for an option)."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] in ("--theta0", "--omega") and token.startswith("-") and ":" in token:
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv=None) -> int:
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import jax

    jax.config.update("jax_enable_x64", True)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_join_negative_ranges(argv))
    try:
        args.func(args)
    except ValueError as err:
        print(f"ltsf {args.command}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
