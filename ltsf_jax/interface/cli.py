"""The ``ltsf`` command line: ``domain``, ``simulate`` and ``table`` (``ltsf CMD --help``).

What a user sees: arguments and every output path are checked right after parsing,
before JAX is loaded or anything is computed; a user's mistake is one line on stderr
(exit status 2), a traceback only for a bug; Ctrl-C stops at once with one line saying
what was saved (exit status 130); a result that cannot be written where asked is saved
in a temporary folder, and the line says where. float64 is switched on (docs/model.md §2).
The run flags (``--orbits``, ``--mother``, ``--rtol``, ...) build one
`ltsf_jax.RunOptions` that every computation of a command uses.
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np

from ..core import validation
from ..physics import paper
from . import outputs

SOLVER_CHOICES = ("tsit5", "dopri5", "dopri8", "blanes_moan4")  # `ltsf_jax.solvers.options.SOLVERS`, without importing jax for --help
SETTING_FLAGS = {  # a stored sweep's settings (`ltsf_jax.analyses.schema.attributes`) -> the flag that sets them
    "situation": "--situation", "orbits": "--orbits", "mother": "--mother", "rtol": "--rtol", "atol": "--atol",
    "solver": "--solver", "steps_per_orbit": "--steps-per-orbit", "collapse_threshold": "--threshold",
    "chunk_size": "--chunk-size", "theta0": "--theta0", "omega_ratio": "--omega", "param_mass_kg": "--mass-kg",
    "param_rest_length_m": "--rest-length-m", "param_axial_stiffness_N": "--axial-stiffness-N",
    "param_orbit_rate_rad_s": "--orbit-rate-rad-s", "param_eccentricity": "--eccentricity",
    "true_anomaly0_rad": "--true-anomaly0", "dtype": "--dtype", "max_steps": "the step budget (set by --orbits and --rtol)",
    "theta0 grid": "--theta0", "omega_ratio grid": "--omega",
}


def _checked(check, name: str, *args):
    """An argparse ``type``: parse a number and judge it as the library will, so that a
    bad value is refused at once, before JAX loads (`ltsf_jax.core.validation`)."""
    def parse(text: str):
        try:
            number = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        try:
            return check(name, number, *args)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


def _per_entry(name: str, count: int, what: str):
    """An argparse ``type`` for a parameter given once or once per body/tether: ``20000`` or
    ``20000,1000,1000`` (`ltsf_jax.core.validation.check_per_entry`)."""
    def parse(text: str):
        parts = text.split(",")
        try:
            numbers = [float(p) for p in parts]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number or {count} comma-separated numbers, got {text!r}") from None
        try:
            return validation.check_per_entry(name, numbers[0] if len(numbers) == 1 else numbers, count, what)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


def _range(text: str) -> np.ndarray:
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


def _angle_grid(text: str) -> np.ndarray:
    """`_range` of initial angles, inside (-pi/2, pi/2)."""
    try:
        return validation.check_grid("theta0", _range(text), open_bound=0.5 * math.pi)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _add_run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--situation", type=int, choices=(1, 2, 3), default=1, help="situation 1, 2 or 3 (docs/model.md §3); default 1")
    p.add_argument("--orbits", type=_checked(validation.check_positive, "orbits"), default=10.0, help="horizon in orbital periods (default 10)")
    p.add_argument("--mother", choices=("free", "held"), default=None, help="mother satellite mode (default: situation 1 free, 2 and 3 held)")
    p.add_argument("--rtol", type=_checked(validation.check_positive, "rtol"), default=None, help="relative tolerance of the adaptive solvers (default 1e-8; 1e-6 with --dtype float32)")
    p.add_argument("--atol", type=_checked(validation.check_positive, "atol"), default=None, help="absolute tolerance, units of L0 and Omega L0 (default 1e-9; 1e-7 with --dtype float32)")
    g = p.add_argument_group("formation parameters (SI; defaults: the paper's values)")
    positive = lambda name: _checked(validation.check_positive, name)
    g.add_argument("--mass-kg", type=_per_entry("mass_kg", 3, "body S0, S1, S2"), default=paper.MASS_KG, metavar="KG",
                   help=f"mass m of each satellite, or m0,m1,m2 one per body (e.g. 20000,1000,1000), kg (default {paper.MASS_KG:g})")
    g.add_argument("--rest-length-m", type=_per_entry("rest_length_m", 2, "tether S0-S1, S0-S2"), default=paper.REST_LENGTH_M, metavar="M",
                   help=f"unstrained tether length L0, or L1,L2 one per tether (e.g. 10000,8000), m (default {paper.REST_LENGTH_M:g})")
    g.add_argument("--axial-stiffness-N", type=_per_entry("axial_stiffness_N", 2, "tether S0-S1, S0-S2"), default=paper.AXIAL_STIFFNESS_N,
                   metavar="N", help=f"tether axial stiffness EA, or EA1,EA2 one per tether, N (default {paper.AXIAL_STIFFNESS_N:g})")
    g.add_argument("--orbit-rate-rad-s", type=positive("orbit_rate_rad_s"), default=paper.ORBIT_RATE_RAD_S, metavar="RAD_S",
                   help=f"orbital rate Omega, rad/s (default {paper.ORBIT_RATE_RAD_S:g}; one orbit {2 * math.pi / paper.ORBIT_RATE_RAD_S:.0f} s); "
                        "on an eccentric orbit, its mean motion")
    g.add_argument("--eccentricity", type=_checked(lambda name, v: validation.check_eccentricity(v), "eccentricity"), default=0.0,
                   metavar="E", help=f"eccentricity of the orbit, in [0, {validation.MAX_ECCENTRICITY:g}) (default 0: circular; docs/model.md §9)")
    g.add_argument("--true-anomaly0", type=_checked(validation.check_finite, "true_anomaly0_rad"), default=0.0, metavar="RAD",
                   help="true anomaly of the orbit where the run starts, rad (default 0: perigee)")


def _add_class_flags(p: argparse.ArgumentParser) -> None:
    """Flags of the commands that classify batches of runs (``domain``, ``table``)."""
    p.add_argument("--threshold", type=_checked(validation.check_fraction, "collapse_threshold"), default=0.95,
                   help="tether collapse threshold as a fraction of L0 (default 0.95)")
    p.add_argument("--solver", choices=SOLVER_CHOICES, default="tsit5",
                   help="tsit5 (default, adaptive: --rtol/--atol), dopri5, dopri8, or blanes_moan4: fixed-step symplectic "
                        "splitting with exact Coriolis rotation, --steps-per-orbit steps per orbit (faster maps, looser runs)")
    p.add_argument("--steps-per-orbit", type=_checked(validation.check_int, "steps_per_orbit"), default=1024,
                   help="steps per orbit of --solver blanes_moan4 (default 1024)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                   help="arithmetic of the batched runs' state (default float64; float32: about 2x faster maps at class "
                        "agreement measured in benchmarks/README.md, adaptive tolerances from 1e-6)")


def _params(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..physics.params import FormationParams

    return FormationParams(mass_kg=args.mass_kg, rest_length_m=args.rest_length_m, axial_stiffness_N=args.axial_stiffness_N,
                           orbit_rate_rad_s=args.orbit_rate_rad_s, eccentricity=args.eccentricity)


def _options(args, **extra):
    """The `RunOptions` of the command's run flags."""
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..solvers.options import RunOptions

    return RunOptions(orbits=args.orbits, mother=args.mother, rtol=args.rtol, atol=args.atol,
                      true_anomaly0_rad=args.true_anomaly0, **extra)


class _Saved:
    """What a command has made safe so far, for the line printed on Ctrl-C."""

    store: str | None = None

    @classmethod
    def describe(cls) -> str:
        if cls.store is None or not outputs.is_zarr_store(Path(cls.store)):
            return "nothing was written (with --store FILE.zarr, finished chunks are kept and a rerun resumes)"
        # imported at interrupt time only: reading the store's flags needs zarr
        from ..storage.store import store_progress

        done, total = store_progress(cls.store)
        return f"{done} of {total} chunks are in the store {cls.store}; rerun the same command to resume"


def _domain(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import matplotlib

    from ..analyses.sweep import sweep
    from .plotting import domain_map

    matplotlib.use("Agg")
    t = time.perf_counter()
    options = _options(args, solver=args.solver, steps_per_orbit=args.steps_per_orbit, dtype=args.dtype)
    kw = dict(collapse_threshold=args.threshold, progress=not args.quiet)
    if args.store is not None:  # resumable: computes only the chunks not yet in the store
        # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
        from ..storage.executors import sweep_to_store

        _Saved.store = args.store
        ds, report = sweep_to_store(_params(args), args.situation, args.theta0, args.omega, args.store, options,
                                    executor=args.executor, address=args.address, chunk_size=args.chunk_size, **kw)
        print(f"store {args.store}: {report.summary()}")
        ds = ds.drop_vars("done").load()
    else:
        if args.chunk_size is not None:
            kw["chunk_size"] = args.chunk_size
        ds = sweep(_params(args), args.situation, args.theta0, args.omega, options, **kw)
    elapsed = time.perf_counter() - t
    counts = {label: int((ds["motion"] == code).sum()) for code, label in zip(ds["motion"].attrs["flag_values"], ds["motion"].attrs["flag_meanings"].split())}
    print(f"situation {args.situation}: {ds['motion'].size} runs of {args.orbits:g} orbits in {elapsed:.1f} s; " + ", ".join(f"{k}: {v}" for k, v in counts.items()))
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
        ax = domain_map(ds)
        where, problem = outputs.write_or_rescue(lambda path: ax.figure.savefig(path, dpi=130), Path(args.plot), "--plot")
        print(f"wrote {where}")
        problems += [problem] if problem else []
    if problems:
        raise OSError("; ".join(problems) + " (the result was saved in the folder named above instead)")


def _simulate(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import matplotlib

    from ..analyses.classify import Motion, classify
    from ..solvers.integrate import simulate
    from ..solvers.loop import diagnose
    from .plotting import trajectory_summary

    matplotlib.use("Agg")
    params = _params(args)
    options = _options(args, prestretch=args.prestretch, model=args.model)
    traj = simulate(params, args.situation, args.theta0, args.omega, options)
    d = np.asarray(traj.tether_distances_m)
    J = np.asarray(traj.jacobi_m2_s2(params))
    print(f"situation {args.situation}, theta0 = {args.theta0:g} rad, omega0/Omega = {args.omega:g}, {args.orbits:g} orbits ({args.model} model)")
    print(f"  success: {bool(traj.success)} ({int(traj.num_steps)} steps)")
    print(f"  min d01 = {d[:, 0].min():.1f} m, min d02 = {d[:, 1].min():.1f} m, max = {d.max():.1f} m (L0 = {params.length_unit_m:g} m)")
    if params.eccentricity == 0.0:
        print(f"  Jacobi integral drift (max over samples, relative): {np.abs(J - J[0]).max() / abs(J[0]):.2e}")
    else:
        print("  Jacobi integral: none on an eccentric orbit (docs/model.md §9)")
    if args.model == "full":
        diag = diagnose(params, args.situation, args.theta0, args.omega, options.replace(model=None))
        print(f"  motion class (docs/model.md §7): {Motion(int(classify(diag))).label}")
    if args.plot:
        fig = trajectory_summary(traj, title=f"situation {args.situation}: theta0 = {args.theta0:g}, omega0/Omega = {args.omega:g}")
        where, problem = outputs.write_or_rescue(lambda path: fig.savefig(path, dpi=130), Path(args.plot), "--plot")
        print(f"wrote {where}")
        if problem:
            raise OSError(problem + " (the figure was saved in the folder named above instead)")


def _table(args):
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..analyses.taut import critical_table, shown
    from ..solvers.loop import loop_options

    options = _options(args, solver=args.solver, steps_per_orbit=args.steps_per_orbit, dtype=args.dtype)
    solver = (f"{args.solver}, {args.steps_per_orbit} steps per orbit" if args.solver == "blanes_moan4"
              else f"{args.solver}, rtol {loop_options(options, {}).rtol:g}") + ("" if args.dtype == "float64" else f", {args.dtype}")
    print(f"Critical |omega0/Omega| at theta0 = {args.theta0:g}, situation {args.situation}, {args.orbits:g} orbits "
          f"(mother {args.mother or 'default'}, {solver}, collapse below {args.threshold:g} L0, bracket width {args.tol:g})")
    print("  class boundary: where the motion class changes on the line; taut boundary: the root of the smooth indicator")
    print("  (first slack of a taut tether, exact jvp). Where the classes alternate (fragmented), no single number is claimed:")
    print("  the onset interval runs from the first value of the new class to the last value of the old class.")
    head = f"{'sign':>4} | {'start':<13} | {'method':<15} | {'boundary':<14} | {'quantity':<14} | {'value':>7} | {'class change in':<40} | {'s':>4}"
    print(head)
    print("-" * len(head))
    notes = []
    rows = critical_table(_params(args), args.situation, options, theta0=args.theta0, tol=args.tol,
                          collapse_threshold=args.threshold, gradient=args.method != "bisection")
    for sign, start, method, r, seconds in rows:
        for s in (r.pendulum, r.spinning):
            name = "pendulum limit" if s.boundary == "pendulum" else "spinning onset"
            used = method + ("*" if method == "gradient" and s.method != "gradient" else "")
            value, where = shown(s)
            quantity = s.quantity if value != "-" or s.fragmented else "-"
            print(f"{'-' if sign < 0 else '+':>4} | {start:<13} | {used:<15} | {name:<14} | {quantity:<14} | {value:>7} | {where:<40} | {seconds:4.0f}")
            if s.note and method == "gradient":
                notes.append(f"  * {'-' if sign < 0 else '+'} {name}: {s.note}")
    if notes:
        print("gradient* fell back to the class boundary:")
        print("\n".join(notes))
    if args.situation == 1:
        print("published (docs/model.md §7, omega0 < 0, unstretched start): pendulum-like below 1.33, spinning above 1.83")


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (no usage block): ``ltsf domain: error: ...``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ltsf", description="Linear tethered satellite formations: simulate, map motion domains, find critical spin rates.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("domain", help="map motion classes over a (theta0, omega0/Omega) grid", description="Map motion classes (docs/model.md §7) over a grid of initial conditions.")
    _add_run_flags(p)
    p.add_argument("--theta0", type=_angle_grid, default=_range("-1.5:1.5:25"), help="theta0 grid START:STOP:N in rad, inside (-pi/2, pi/2) (default -1.5:1.5:25)")
    p.add_argument("--omega", type=_range, default=_range("-6:6:49"), help="omega0/Omega grid START:STOP:N (default -6:6:49)")
    _add_class_flags(p)
    p.add_argument("--chunk-size", type=_checked(validation.check_int, "chunk_size"), default=None,
                   help="runs per compiled batch (default: sized so that a map shows its progress; with --store 2048, or the store's own)")
    p.add_argument("--out", help="write the dataset to this zarr store (an existing zarr store there is replaced)")
    p.add_argument("--store", help="resumable chunked zarr store: each finished chunk is written at once; rerunning the same command computes only the missing chunks (a store with other settings is refused)")
    p.add_argument("--executor", choices=("serial", "ray"), default="serial", help="where chunks run: this process (default) or a Ray cluster (needs --store)")
    p.add_argument("--address", default=None, help="Ray cluster address ('auto': the running cluster; default: start a local one)")
    p.add_argument("--plot", help="write the domain map to this figure file (.png, .pdf, .svg, ...)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_domain)

    p = sub.add_parser("simulate", help="simulate one initial condition", description="Simulate one initial condition; print a summary, optionally plot it.")
    _add_run_flags(p)
    p.add_argument("--theta0", type=_checked(validation.check_finite, "theta0"), default=0.0,
                   help="initial angle in rad, any orientation (maps cover (-pi/2, pi/2)); default 0")
    p.add_argument("--omega", type=_checked(validation.check_finite, "omega_ratio"), default=-1.0, help="initial spin rate omega0/Omega (default -1)")
    p.add_argument("--model", choices=("full", "reduced"), default="full", help="18-state full or 4-state reduced model (mother held)")
    p.add_argument("--prestretch", action="store_true", help="start at the static equilibrium length")
    p.add_argument("--plot", help="write trajectory, distances and spin rate to this figure file (.png, .pdf, .svg, ...)")
    p.set_defaults(func=_simulate)

    p = sub.add_parser("table", help="critical spin rates at theta0 = 0 (paper's tables 2-4)",
                       description="Critical |omega0/Omega| for both signs of omega0: the class boundary from the paper's start and "
                                   "from the pre-stretched one, and the taut boundary by the gradient search; fragmented "
                                   "boundaries as intervals. Every column runs with the same flags.")
    _add_run_flags(p)
    _add_class_flags(p)
    p.add_argument("--theta0", type=_checked(validation.check_angle, "theta0"), default=0.0, help="initial angle in rad, inside (-pi/2, pi/2) (default 0)")
    p.add_argument("--tol", type=_checked(validation.check_positive, "tol"), default=0.001, help="final bracket width of the class bisections (default 0.001)")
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


def _check_outputs(args) -> None:
    """Every path the command will write, checked before anything is computed."""
    if getattr(args, "out", None):
        outputs.check_zarr_output(args.out)
    if getattr(args, "store", None):
        outputs.check_store_output(args.store)
    elif getattr(args, "executor", "serial") != "serial" or getattr(args, "address", None) is not None:
        raise ValueError("--executor ray and --address need --store (the workers write into it)")
    if getattr(args, "plot", None):
        outputs.check_plot_output(args.plot)


def _stop_at_once_on_interrupt(command: str) -> None:
    """Ctrl-C ends the process within moments, even while XLA compiles or runs.

    Python runs its own SIGINT handler only between bytecodes of the main thread, which
    may sit in one XLA call for many seconds. The signal's byte on a wakeup pipe reaches
    a watcher thread at once; it prints one line and leaves with status 130.
    """
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd)
    signal.signal(signal.SIGINT, lambda signum, frame: None)  # the watcher does the work

    def watch():
        while True:
            select.select([read_fd], [], [])
            if signal.SIGINT in os.read(read_fd, 64):
                try:
                    saved = _Saved.describe()
                except Exception:  # noqa: BLE001 - the store may be mid-write; say what is sure
                    saved = "finished chunks of the store are kept; rerun the same command to resume"
                print(f"\nltsf {command}: interrupted; {saved}", file=sys.stderr, flush=True)
                os._exit(130)

    threading.Thread(target=watch, daemon=True, name="ltsf-interrupt").start()


def _store_mismatch_line(err) -> str:
    """A store's refusal in the flags to change (`ltsf_jax.storage.store.StoreMismatch`)."""
    named = {name for name, _, _ in err.differences}
    budget_follows = named & {"orbits", "rtol", "solver", "steps_per_orbit"}  # then the step budget's difference says nothing new
    parts = [f"{SETTING_FLAGS.get(name, name)} {stored} (this run: {wanted})" for name, stored, wanted in err.differences
             if not (name == "max_steps" and budget_follows)]
    return (f"the store {err.path} was written with other settings: {'; '.join(parts)}; "
            "rerun with the store's values, or give another --store path")


def main(argv=None, *, interrupts: bool = False) -> int:
    """Run ``ltsf`` with ``argv`` (default: the process's); returns the exit status.

    ``interrupts``: make Ctrl-C end the process at once (`_stop_at_once_on_interrupt`);
    the ``ltsf`` program does, a caller that embeds `main` keeps its own handling.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_join_negative_ranges(argv))
    try:
        _check_outputs(args)
    except ValueError as err:
        print(f"ltsf {args.command}: error: {err}", file=sys.stderr)
        return 2
    if interrupts:
        _stop_at_once_on_interrupt(args.command)
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    import jax

    jax.config.update("jax_enable_x64", True)
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..storage.store import StoreMismatch

    try:
        args.func(args)
    except StoreMismatch as err:
        print(f"ltsf {args.command}: error: {_store_mismatch_line(err)}", file=sys.stderr)
        return 2
    except ValueError as err:  # a user's mistake the library found: one line
        print(f"ltsf {args.command}: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a path or the disk failed while writing
        print(f"ltsf {args.command}: error: {err}", file=sys.stderr)
        return 1
    return 0


def console() -> int:
    """The ``ltsf`` program (``pyproject.toml``'s script): `main` with prompt interrupts."""
    return main(interrupts=True)
