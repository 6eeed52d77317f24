"""The ``ltsf`` flags of the environment (docs/model.md §13): J2, drag and the atmosphere.

Plain Python until a command runs, as `ltsf_jax.interface.flags`: each value is parsed and
judged there, and `environment_fields` turns them into `ltsf_jax.FormationParams` fields.
"""

from __future__ import annotations

import argparse
import math

from ..core import validation
from .flags import checked, per_entry


def add_environment_flags(p: argparse.ArgumentParser) -> None:
    """J2, drag, the atmosphere and O's altitude and orbit plane."""
    g = p.add_argument_group("environment (docs/model.md §13; default: none, the paper's Kepler orbit)")
    g.add_argument(
        "--altitude-km",
        type=checked(validation.check_positive, "altitude_km"),
        default=None,
        metavar="KM",
        help="O's altitude above the equatorial radius, km, in place of --orbit-rate-rad-s "
        "(Omega = sqrt(mu/(R_E + h)^3))",
    )
    g.add_argument("--j2", action="store_true", help="the Earth's oblateness (J2) acts on O and every body")
    g.add_argument(
        "--inclination",
        type=checked(validation.check_finite, "inclination_rad"),
        default=0.0,
        metavar="RAD",
        help="inclination of O's orbit, rad, in [0, pi] (default 0)",
    )
    g.add_argument(
        "--argument-of-latitude",
        type=checked(validation.check_finite, "argument_of_latitude_rad"),
        default=0.0,
        metavar="RAD",
        help="where O starts, from the ascending node, rad (default 0)",
    )
    g.add_argument(
        "--drag-area-m2",
        type=per_entry("drag_area_m2", 3, "body S0, S1, S2", validation.check_non_negative),
        default=0.0,
        metavar="M2",
        help="each body's area facing the flow, or A0,A1,A2 one per body, m^2 (default 0: no drag)",
    )
    g.add_argument(
        "--drag-coefficient",
        type=per_entry("drag_coefficient", 3, "body S0, S1, S2", validation.check_non_negative),
        default=2.2,
        metavar="CD",
        help="each body's drag coefficient, or one per body (default 2.2)",
    )
    g.add_argument(
        "--atmosphere",
        choices=("exponential", "nrlmsis"),
        default="exponential",
        help="the density: Vallado's exponential model (default) or NRLMSIS 2.1 (needs the extra 'msis')",
    )
    g.add_argument("--epoch", default="2010-01-01T12:00", help="UTC start of an NRLMSIS run, ISO 8601")
    for name, default, what in (
        ("f107", 150.0, "daily F10.7 solar flux, sfu"),
        ("f107a", 150.0, "81-day mean F10.7, sfu"),
        ("ap", 4.0, "daily geomagnetic Ap index"),
    ):
        g.add_argument(
            f"--{name}",
            type=checked(validation.check_finite, name),
            default=default,
            help=f"NRLMSIS: {what} (default {default:g})",
        )


def environment_fields(args) -> dict:
    """The `ltsf_jax.FormationParams` fields of the environment flags (none for a command without them)."""
    if not hasattr(args, "j2"):
        return {}
    from ..physics.atmosphere import ExponentialAtmosphere, Msis  # after parsing: --help without JAX

    atmosphere = (
        Msis(epoch_utc=args.epoch, f107=args.f107, f107a=args.f107a, ap=args.ap)
        if args.atmosphere == "nrlmsis"
        else ExponentialAtmosphere()
    )
    out: dict[str, object] = dict(
        j2=bool(args.j2),
        inclination_rad=args.inclination,
        argument_of_latitude_rad=args.argument_of_latitude,
        drag_area_m2=args.drag_area_m2,
        drag_coefficient=args.drag_coefficient,
        atmosphere=atmosphere,
    )
    if args.altitude_km is not None:
        out["orbit_rate_rad_s"] = math.sqrt(
            validation.EARTH_MU_M3_S2 / (validation.EARTH_RADIUS_M + 1e3 * args.altitude_km) ** 3
        )
    return out
