"""The ``ltsf`` command line's flags: number and range parsers, the flag groups every
command shares, and what they build (`ltsf_jax.FormationParams`, `ltsf_jax.RunOptions`).

Plain Python until a command runs: each flag is parsed and judged as the library will
judge it (`ltsf_jax.core.validation`), so a bad value is refused before JAX loads.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from ..core import validation
from ..physics import paper

SOLVER_CHOICES = (
    "tsit5",
    "dopri5",
    "dopri8",
    "blanes_moan4",
)  # `ltsf_jax.solvers.options.SOLVERS`, without importing jax for --help


def checked(check, name: str, *args):
    """An argparse ``type``: parse a number (`ltsf_jax.core.validation.parse_number`: a
    decimal literal or a multiple of pi, never an expression) and judge it as the library
    will, so that a bad value is refused at once, before JAX loads."""

    def parse(text: str):
        try:
            return check(name, validation.parse_number(name, text), *args)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


def per_entry(name: str, count: int, what: str, check=None):
    """An argparse ``type`` for a parameter given once or once per body/tether: ``20000`` or
    ``20000,1000,1000`` (`ltsf_jax.core.validation.check_per_entry`, each entry by ``check``)."""

    def parse(text: str):
        parts = text.split(",")
        try:
            numbers = [validation.parse_number(name, p) for p in parts]
            return validation.check_per_entry(
                name, numbers[0] if len(numbers) == 1 else numbers, count, what, check
            )
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


MAX_GRID_POINTS = 1_000_000
"""The most values of one range ``START:STOP:N`` (a million: 8 MB; the grid's product is
judged against the memory, `ltsf_jax.core.resources.check_fits_in_memory`)."""


def number_range(text: str) -> np.ndarray:
    """``START:STOP:N`` -> ``numpy.linspace(START, STOP, N)``: START and STOP finite numbers or
    multiples of pi (`ltsf_jax.core.validation.parse_number`, never evaluated), N an
    integer in ``[1, MAX_GRID_POINTS]``."""
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected START:STOP:N, got {text!r}")
    try:
        start, stop = (
            validation.check_finite(what, validation.parse_number(what, p))
            for what, p in zip(("START", "STOP"), parts[:2])
        )
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{err} in START:STOP:N") from None
    if not parts[2].strip().isdigit() or not 1 <= int(parts[2]) <= MAX_GRID_POINTS:
        raise argparse.ArgumentTypeError(
            f"N must be an integer in [1, {MAX_GRID_POINTS}] in START:STOP:N, got {parts[2]!r} in {text!r}"
        )
    return np.linspace(start, stop, int(parts[2]))


def angle_grid(text: str) -> np.ndarray:
    """`number_range` of initial angles, inside (-pi/2, pi/2)."""
    try:
        return validation.check_grid("theta0", number_range(text), open_bound=0.5 * math.pi)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def spin_grid(text: str) -> np.ndarray:
    """`number_range` of initial spin rates ``omega0/Omega``, within ``MAX_SPIN_RATIO``."""
    grid = number_range(text)
    try:
        for v in (grid.min(), grid.max()):
            validation.check_spin("omega_ratio", v)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return grid


def add_run_flags(p: argparse.ArgumentParser, batched: bool = True) -> None:
    """The run and formation flags of every command; ``batched``: the command runs the batched
    loop (which has ``--dtype``)."""
    p.add_argument(
        "--situation",
        type=int,
        choices=(1, 2, 3),
        default=1,
        help="situation 1, 2 or 3 (docs/model.md §3); default 1",
    )
    p.add_argument(
        "--orbits",
        type=checked(lambda name, v: validation.check_orbits(v), "orbits"),
        default=10.0,
        help=f"horizon in orbital periods, in [{validation.MIN_ORBITS:g}, {validation.MAX_ORBITS:g}] "
        "(default 10)",
    )
    p.add_argument(
        "--mother",
        choices=("free", "held"),
        default=None,
        help="mother satellite mode (default: situation 1 free, 2 and 3 held)",
    )
    lo, hi = validation.RTOL_RANGE
    float32 = "; 1e-6 with --dtype float32" if batched else ""
    p.add_argument(
        "--rtol",
        type=checked(lambda name, v: validation.check_rtol(v), "rtol"),
        default=None,
        help=f"relative tolerance of the adaptive solvers, in [{lo:g}, {hi:g}] (default 1e-8{float32})",
    )
    p.add_argument(
        "--atol",
        type=checked(lambda name, v: validation.check_atol(v), "atol"),
        default=None,
        help=f"absolute tolerance, units of L0 and Omega L0, in (0, {validation.ATOL_MAX:g}] "
        f"(default 1e-9{float32.replace('1e-6', '1e-7')})",
    )
    g = p.add_argument_group("formation parameters (SI; defaults: the paper's values)")
    positive = lambda name: checked(validation.check_positive, name)
    g.add_argument(
        "--mass-kg",
        type=per_entry("mass_kg", 3, "body S0, S1, S2"),
        default=paper.MASS_KG,
        metavar="KG",
        help="mass m of each satellite, or m0,m1,m2 one per body (e.g. 20000,1000,1000), kg (default "
        f"{paper.MASS_KG:g})",
    )
    g.add_argument(
        "--rest-length-m",
        type=per_entry("rest_length_m", 2, "tether S0-S1, S0-S2"),
        default=paper.REST_LENGTH_M,
        metavar="M",
        help="unstrained tether length L0, or L1,L2 one per tether (e.g. 10000,8000), m (default "
        f"{paper.REST_LENGTH_M:g})",
    )
    g.add_argument(
        "--axial-stiffness-N",
        type=per_entry("axial_stiffness_N", 2, "tether S0-S1, S0-S2"),
        default=paper.AXIAL_STIFFNESS_N,
        metavar="N",
        help=f"tether axial stiffness EA, or EA1,EA2 one per tether, N (default {paper.AXIAL_STIFFNESS_N:g})",
    )
    g.add_argument(
        "--orbit-rate-rad-s",
        type=positive("orbit_rate_rad_s"),
        default=paper.ORBIT_RATE_RAD_S,
        metavar="RAD_S",
        help=f"orbital rate Omega, rad/s (default {paper.ORBIT_RATE_RAD_S:g}; one orbit "
        f"{2 * math.pi / paper.ORBIT_RATE_RAD_S:.0f} s); "
        "on an eccentric orbit, its mean motion",
    )
    g.add_argument(
        "--eccentricity",
        type=checked(lambda name, v: validation.check_eccentricity(v), "eccentricity"),
        default=0.0,
        metavar="E",
        help=f"eccentricity of the orbit, in [0, {validation.MAX_ECCENTRICITY:g}) (default 0: circular; "
        "docs/model.md §9)",
    )
    g.add_argument(
        "--true-anomaly0",
        type=checked(validation.check_finite, "true_anomaly0_rad"),
        default=0.0,
        metavar="RAD",
        help="true anomaly of the orbit where the run starts, rad (default 0: perigee)",
    )
    p.add_argument(
        "--tilt0",
        type=checked(validation.check_angle, "tilt0_rad"),
        default=0.0,
        metavar="RAD",
        help="the S0-S1 line turned out of the situation's plane at the start, rad, in (-pi/2, pi/2) "
        "(default 0; situations 2 and 3 need --control none or pd; docs/model.md §4)",
    )
    p.add_argument(
        "--tilt-rate0",
        type=checked(validation.check_spin, "tilt_rate0"),
        default=0.0,
        metavar="RATE",
        help="the initial out-of-plane rate over Omega (default 0)",
    )
    p.add_argument(
        "--control",
        choices=("ideal", "pd", "none"),
        default="ideal",
        help="out-of-plane suppression of situations 2 and 3: ideal (default), pd or none (docs/model.md §3)",
    )


def add_tether_flags(p: argparse.ArgumentParser) -> None:
    """The flags of tethers with mass (docs/model.md §10): their mass and the beads carrying it."""
    p.add_argument(
        "--tether-mass-kg",
        type=per_entry("tether_mass_kg", 2, "tether S0-S1, S0-S2", validation.check_non_negative),
        default=0.0,
        metavar="KG",
        help="mass of each tether, or M1,M2 one per tether, kg (default 0: massless); needs --beads",
    )
    p.add_argument(
        "--beads",
        type=checked(lambda name, v: validation.check_int(name, v, 0), "beads"),
        default=0,
        metavar="B",
        help="beads per tether carrying its mass (docs/model.md §10; default 0: massless tethers)",
    )


def knots(name: str, columns: tuple[str, ...], timed: bool = True):
    """An argparse ``type`` for a schedule's knots ``A:B,A:B,...`` (one entry of ``len(columns)``
    numbers per knot, each parsed by `ltsf_jax.core.validation.parse_number`, never evaluated;
    with ``timed``, the first column the knot times, judged by
    `ltsf_jax.core.validation.check_knot_times`)."""

    def parse(text: str):
        rows = [part.split(":") for part in text.split(",")]
        shape = ":".join(columns)
        try:
            if any(len(r) != len(columns) for r in rows):
                raise ValueError(f"{name} must be knots {shape},{shape},..., got {text!r}")
            table = [
                tuple(validation.parse_number(f"{name} {c}", v) for c, v in zip(columns, r)) for r in rows
            ]
            if timed:
                validation.check_knot_times(f"{name} times", [r[0] for r in table])
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None
        return tuple(table)

    return parse


def add_reel_flags(p: argparse.ArgumentParser, thrust: bool = False) -> None:
    """The reel's flags (docs/model.md §11) and, with ``thrust`` (`simulate`'s), the tension
    law's (§11.4) and the thrust's (§12)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--reel",
        type=knots("reel", ("TIME_S", "LENGTH_M")),
        default=None,
        metavar="T:L,...",
        help="both tethers' rest length over time: knots in s and m, PCHIP between them, held after "
        "(docs/model.md §11)",
    )
    g.add_argument(
        "--reel-smooth",
        type=knots("reel-smooth", ("START_M", "FINAL_M", "SECONDS"), timed=False),
        default=None,
        metavar="START_M:FINAL_M:SECONDS",
        help="a deployment or retrieval along the S-curve that starts and stops at rest, then held",
    )
    if not thrust:
        return
    g.add_argument(
        "--reel-tension",
        type=knots("reel-tension", ("START_M", "TARGET_M"), timed=False),
        default=None,
        metavar="START_M:TARGET_M",
        help="a reel on a tension servo from START_M to TARGET_M under Rupp's law, gains 2 and 3 "
        "(docs/model.md §11.4)",
    )
    p.add_argument(
        "--thrust",
        type=knots("thrust", ("TIME_S", "RADIAL_N", "TANGENTIAL_N")),
        default=None,
        metavar="T:FR:FT,...",
        help="force on both sub-satellites over time, along and across their tethers: knots in s and N, "
        "PCHIP between them, off after the last (docs/model.md §12)",
    )
    p.add_argument(
        "--max-force",
        type=checked(validation.check_positive, "max_force_N"),
        default=None,
        metavar="N",
        help="the thrusters' bound on each component, N (default: none)",
    )


def schedules_of(args) -> dict:
    """``reel`` and ``thrust`` of `RunOptions` from the flags of `add_reel_flags` (those set)."""
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..physics.reel import ReelSchedule
    from ..physics.tension_law import TensionLaw
    from ..physics.thrust import ThrustSchedule

    out = {}
    if getattr(args, "reel", None):
        out["reel"] = ReelSchedule([t for t, _ in args.reel], [length for _, length in args.reel])
    if getattr(args, "reel_smooth", None):
        if len(args.reel_smooth) != 1:
            raise ValueError(f"--reel-smooth takes one START_M:FINAL_M:SECONDS, got {len(args.reel_smooth)}")
        out["reel"] = ReelSchedule.smooth(*args.reel_smooth[0])
    if getattr(args, "reel_tension", None):
        if len(args.reel_tension) != 1:
            raise ValueError(f"--reel-tension takes one START_M:TARGET_M, got {len(args.reel_tension)}")
        start, target = args.reel_tension[0]
        out["reel"] = TensionLaw(target_length_m=target, start_length_m=start)
    if getattr(args, "thrust", None):
        forces = [(fr, ft) for _, fr, ft in args.thrust]
        out["thrust"] = ThrustSchedule([k[0] for k in args.thrust], forces, max_force_N=args.max_force)
    return out


def add_class_flags(p: argparse.ArgumentParser) -> None:
    """Flags of the commands that classify batches of runs (``domain``, ``table``)."""
    p.add_argument(
        "--threshold",
        type=checked(validation.check_fraction, "collapse_threshold"),
        default=0.95,
        help="tether collapse threshold as a fraction of L0 (default 0.95)",
    )
    p.add_argument(
        "--solver",
        choices=SOLVER_CHOICES,
        default=None,
        help="tsit5 (default, adaptive: --rtol/--atol), dopri5, dopri8, or blanes_moan4: fixed-step "
        "symplectic splitting with exact Coriolis rotation, --steps-per-orbit steps per orbit (faster "
        "maps, looser runs; the default with --beads on a circular orbit)",
    )
    p.add_argument(
        "--steps-per-orbit",
        type=checked(validation.check_int, "steps_per_orbit"),
        default=None,
        help="steps per orbit of --solver blanes_moan4 (default 1024; with --beads, enough for the chain's "
        "fastest mode, docs/model.md §10)",
    )
    p.add_argument(
        "--dtype",
        choices=("float64", "float32"),
        default="float64",
        help="arithmetic of the batched runs' state (default float64; float32: about 2x faster maps at class "
        "agreement measured in benchmarks/README.md, adaptive tolerances from 1e-6)",
    )


def params_of(args):
    """The `ltsf_jax.FormationParams` of the formation flags."""
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..physics.params import FormationParams
    from .environment_flags import environment_fields

    fields = dict(
        mass_kg=args.mass_kg,
        rest_length_m=args.rest_length_m,
        axial_stiffness_N=args.axial_stiffness_N,
        orbit_rate_rad_s=args.orbit_rate_rad_s,
        eccentricity=args.eccentricity,
        tether_mass_kg=args.tether_mass_kg,  # `add_tether_flags` (docs/model.md §10)
    )
    return FormationParams(**(fields | environment_fields(args)))  # J2 and drag (§13)


def options_of(args, **extra):
    """The `RunOptions` of the command's run flags."""
    # imported after parsing: `ltsf --help` and argument errors answer without loading JAX
    from ..solvers.options import RunOptions

    return RunOptions(
        orbits=args.orbits,
        mother=args.mother,
        rtol=args.rtol,
        atol=args.atol,
        true_anomaly0_rad=args.true_anomaly0,
        tilt0_rad=args.tilt0,
        tilt_rate0=args.tilt_rate0,
        control=args.control,
        **schedules_of(args),
        **extra,
    )


def join_negative_ranges(argv: list[str]) -> list[str]:
    """``--theta0 -1.5:1.5:25`` -> ``--theta0=-1.5:1.5:25`` (argparse takes ``-1.5:...`` for an option)."""
    out: list[str] = []
    for token in argv:
        if out and out[-1] in ("--theta0", "--omega") and token.startswith("-") and ":" in token:
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out
