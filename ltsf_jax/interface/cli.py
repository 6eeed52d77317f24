"""The ``ltsf`` command line: ``domain``, ``simulate`` and ``table`` (``ltsf CMD --help``).

What a user sees: arguments and every output path are checked right after parsing,
before JAX is loaded or anything is computed; a user's mistake is one line on stderr
(exit status 2), a traceback only for a bug; Ctrl-C stops at once with one line saying
what was saved (exit status 130); a result that cannot be written where asked is saved
in a temporary folder, and the line says where. float64 is switched on (docs/model.md §2).
The run flags (``--orbits``, ``--mother``, ``--rtol``, ...) build one
`ltsf_jax.RunOptions` that every computation of a command uses (`ltsf_jax.interface.flags`);
the commands themselves are in `ltsf_jax.interface.commands`.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sys
import threading

from ..core import validation
from .commands import Saved, domain, simulate, table
from .environment_flags import add_environment_flags
from .flags import (
    add_class_flags,
    add_reel_flags,
    add_run_flags,
    add_tether_flags,
    angle_grid,
    checked,
    join_negative_ranges,
    number_range,
    spin_grid,
)
from .precheck import SettingsMismatch, check_request


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (no usage block): ``ltsf domain: error: ...``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ltsf",
        description="Linear tethered satellite formations: simulate, map motion domains, find critical spin "
        "rates.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "domain",
        help="map motion classes over a (theta0, omega0/Omega) grid",
        description="Map motion classes (docs/model.md §7) over a grid of initial conditions.",
    )
    add_run_flags(p)
    add_tether_flags(p)
    add_environment_flags(p)
    add_reel_flags(p)
    p.add_argument(
        "--theta0",
        type=angle_grid,
        default=number_range("-1.5:1.5:25"),
        help="theta0 grid START:STOP:N in rad, inside (-pi/2, pi/2) (default -1.5:1.5:25)",
    )
    p.add_argument(
        "--omega",
        type=spin_grid,
        default=spin_grid("-6:6:49"),
        help="omega0/Omega grid START:STOP:N (default -6:6:49)",
    )
    add_class_flags(p)
    p.add_argument(
        "--chunk-size",
        type=checked(validation.check_int, "chunk_size"),
        default=None,
        help="runs per compiled batch (default: sized so that a map shows its progress; with --store about "
        "a tenth of the map, "
        "or the store's own)",
    )
    p.add_argument(
        "--out", help="write the dataset to this zarr store (an existing zarr store there is replaced)"
    )
    p.add_argument(
        "--store",
        help="resumable chunked zarr store: each finished chunk is written at once; rerunning the same "
        "command computes only the missing chunks (a store with other settings is refused)",
    )
    p.add_argument(
        "--executor",
        choices=("serial", "ray"),
        default="serial",
        help="where chunks run: this process (default) or a Ray cluster (needs --store)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster address ('auto': the running cluster; default: start a local one)",
    )
    p.add_argument(
        "--early-exit",
        action="store_true",
        help="end each run once its class is decided (a collapse, or a swing over pi/2 and a reversed spin): "
        "same classes, partial diagnostics (docs/model.md §7.3)",
    )
    p.add_argument(
        "--adaptive",
        action="store_true",
        help="adaptive map: a coarse grid refined where neighbouring classes differ, uniform blocks filled "
        "(docs/model.md §7.3; the variable computed says which cells ran)",
    )
    p.add_argument(
        "--coarse",
        type=checked(validation.check_int, "coarse"),
        default=None,
        metavar="N",
        help="coarse stride of --adaptive in cells, a power of two (default: about 33 coarse nodes per axis)",
    )
    p.add_argument("--plot", help="write the domain map to this figure file (.png, .pdf, .svg, ...)")
    p.add_argument(
        "--html",
        help="write the map as one self-contained interactive page (hover, zoom, trajectories of ringed "
        "cells; needs the extra 'explore')",
    )
    p.add_argument(
        "--examples",
        type=checked(validation.check_int, "examples"),
        default=1,
        metavar="N",
        help="cells of each class whose trajectories --html carries (default 1)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=domain)

    p = sub.add_parser(
        "simulate",
        help="simulate one initial condition",
        description="Simulate one initial condition; print a summary, optionally plot it.",
    )
    add_run_flags(p, batched=False)
    p.add_argument(
        "--theta0",
        type=checked(validation.check_finite, "theta0"),
        default=0.0,
        help="initial angle in rad, any orientation (maps cover (-pi/2, pi/2)); default 0",
    )
    p.add_argument(
        "--omega",
        type=checked(validation.check_spin, "omega_ratio"),
        default=-1.0,
        help="initial spin rate omega0/Omega (default -1)",
    )
    p.add_argument(
        "--model",
        choices=("full", "reduced"),
        default="full",
        help="18-state full or 4-state reduced model (mother held)",
    )
    p.add_argument("--prestretch", action="store_true", help="start at the static equilibrium length")
    add_tether_flags(p)
    add_environment_flags(p)
    add_reel_flags(p, thrust=True)
    p.add_argument(
        "--plot", help="write trajectory, distances and spin rate to this figure file (.png, .pdf, .svg, ...)"
    )
    p.add_argument(
        "--animate",
        metavar="FILE",
        help="write an animation of the run: .gif, or .mp4 (needs the extra 'explore'); 1 s per orbit",
    )
    p.add_argument(
        "--fps",
        type=checked(validation.check_int, "fps"),
        default=20,
        help="frames per second of --animate (default 20)",
    )
    p.set_defaults(func=simulate)

    p = sub.add_parser(
        "table",
        help="critical spin rates at theta0 = 0 (paper's tables 2-4)",
        description="Critical |omega0/Omega| for both signs of omega0: the class boundary from the paper's "
        "start and "
        "from the pre-stretched one, and the taut boundary by the gradient search; fragmented "
        "boundaries as intervals. Every column runs with the same flags.",
    )
    add_run_flags(p)
    add_tether_flags(p)
    add_environment_flags(p)
    add_reel_flags(p)
    add_class_flags(p)
    p.add_argument(
        "--theta0",
        type=checked(validation.check_angle, "theta0"),
        default=0.0,
        help="initial angle in rad, inside (-pi/2, pi/2) (default 0)",
    )
    p.add_argument(
        "--tol",
        type=checked(validation.check_positive, "tol"),
        default=0.001,
        help="final bracket width of the class bisections (default 0.001)",
    )
    p.add_argument(
        "--method",
        choices=("both", "bisection"),
        default="both",
        help="'bisection' skips the gradient search",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=table)
    return parser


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
                    saved = Saved.describe()
                except Exception:  # noqa: BLE001 - the store may be mid-write; say what is sure
                    saved = "finished chunks of the store are kept; rerun the same command to resume"
                print(f"\nltsf {command}: interrupted; {saved}", file=sys.stderr, flush=True)
                os._exit(130)

    threading.Thread(target=watch, daemon=True, name="ltsf-interrupt").start()


def main(argv=None, *, interrupts: bool = False) -> int:
    """Run ``ltsf`` with ``argv`` (default: the process's); returns the exit status.

    ``interrupts``: make Ctrl-C end the process at once (`_stop_at_once_on_interrupt`);
    the ``ltsf`` program does, a caller that embeds `main` keeps its own handling.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(join_negative_ranges(argv))
    try:
        check_request(args)  # everything that can be refused before JAX loads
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
        print(f"ltsf {args.command}: error: {SettingsMismatch(err.path, err.differences)}", file=sys.stderr)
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
