"""Checks of user input, in one place: each raises a ``ValueError`` that names the input
and the allowed range, before anything is integrated.

Every entry point of the package validates with these, and the command line with the
same functions while it parses its arguments (so they load JAX only where an array
check needs it); messages speak the user's terms
(``"orbits must be finite and > 0 (allowed range (0, inf)), got 0.0"``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np


def require_float64(entry: str) -> None:
    """Refuse to compute when JAX's float64 is off: the model needs it (docs/model.md §2),
    and in float32 the solves fail or lose the tether strain's digits without a word."""
    import jax  # imported here: the scalar checks serve the command line before JAX loads

    # jax's Config declares no attribute per flag (they are set at runtime): hence the ignore
    if not jax.config.jax_enable_x64:  # pyright: ignore[reportAttributeAccessIssue]
        raise ValueError(
            f"{entry} computes in float64, and JAX's float64 is off: call "
            "jax.config.update('jax_enable_x64', True) before using ltsf_jax (or start Python with "
            "JAX_ENABLE_X64=1)"
        )


def _number(name: str, value) -> float:
    """``float(value)`` for a real number (not a string or a bool), else a ``ValueError``."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None


def check_finite(name: str, value) -> float:
    """``float(value)``, or a ``ValueError`` naming ``name`` if it is not a finite number."""
    v = _number(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


_NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_PLAIN = re.compile(rf"[+-]?(?:{_NUMBER}|inf|infinity|nan)", re.IGNORECASE)
_PI = re.compile(rf"(?P<sign>[+-]?)(?:(?P<factor>{_NUMBER})\s*\*?\s*)?pi(?:\s*/\s*(?P<divisor>{_NUMBER}))?")
NUMBER_FORMS = "a number (0.5, -1e-3) or a multiple of pi (pi, -pi/4, 0.5*pi, 3pi/4)"


def parse_number(name: str, text: str) -> float:
    """The number written in ``text``: a decimal literal, or a multiple of ``pi``
    (`NUMBER_FORMS`). Parsed by a grammar, never evaluated, so an expression such as
    ``9**9**9`` is refused at once; ``inf`` and ``nan`` parse (the range checks refuse them).
    """
    t = text.strip()
    if len(t) <= 64 and _PLAIN.fullmatch(t):
        return float(t)
    m = _PI.fullmatch(t) if len(t) <= 64 else None
    if m is None:
        raise ValueError(f"{name} must be {NUMBER_FORMS}, got {text!r}")
    value = float(m["factor"] or 1.0) * math.pi / float(m["divisor"] or 1.0)
    return -value if m["sign"] == "-" else value


def check_positive(name: str, value) -> float:
    """A finite number ``> 0``."""
    v = _number(name, value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0 (allowed range (0, inf)), got {value!r}")
    return v


def check_per_entry(name: str, value, count: int, what: str, check=None):
    """``value`` as a float (one number: every entry equal) or as a tuple of ``count``
    floats (one per ``what``), each passing ``check`` (default `check_positive`: finite and
    ``> 0``); the error names the entry."""
    check = check or check_positive
    if isinstance(value, (list, tuple, np.ndarray)):
        entries = (
            list(np.asarray(value, dtype=object).ravel()) if isinstance(value, np.ndarray) else list(value)
        )
        if len(entries) != count:
            raise ValueError(
                f"{name} must be one number or {count} numbers (one per {what}), got {len(entries)}: "
                f"{value!r}"
            )
        return tuple(check(f"{name}[{i}]", v) for i, v in enumerate(entries))
    return check(name, value)


def check_non_negative(name: str, value) -> float:
    """A finite number ``>= 0``."""
    v = _number(name, value)
    if not math.isfinite(v) or v < 0.0:
        raise ValueError(f"{name} must be finite and >= 0 (allowed range [0, inf)), got {value!r}")
    return v


def check_fraction(name: str, value) -> float:
    """A number in ``(0, 1]`` (a fraction of a length, such as a collapse threshold)."""
    v = _number(name, value)
    if not 0.0 < v <= 1.0:
        raise ValueError(f"{name} must be in (0, 1] (a fraction of L0), got {value!r}")
    return v


MAX_ECCENTRICITY = 0.9
"""The largest eccentricity (excluded) of the orbit of O (docs/model.md §9)."""


def check_eccentricity(value) -> float:
    """An orbital eccentricity in ``[0, MAX_ECCENTRICITY)``."""
    v = _number("eccentricity", value)
    if not 0.0 <= v < MAX_ECCENTRICITY:
        raise ValueError(
            f"eccentricity must be in [0, {MAX_ECCENTRICITY}) (0: circular orbit), got {value!r}"
        )
    return v


def check_int(name: str, value, minimum: int = 1) -> int:
    """An integer ``>= minimum`` (a float with an integer value is accepted)."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    try:
        ok = int(value) == value and int(value) >= minimum
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_choice(name: str, value, allowed: Sequence):
    """``value`` if it is one of ``allowed``."""
    if isinstance(value, bool) or value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")
    return value


EARTH_RADIUS_M = 6.378137e6
"""The Earth's equatorial radius (WGS 84), m."""
EARTH_MU_M3_S2 = 3.986004418e14
"""The Earth's gravitational parameter, m^3/s^2: a formation with it flies above the Earth."""
MIN_PERIGEE_ALTITUDE_M = 100e3
"""The lowest altitude of O's perigee over the Earth's surface, m (the Karman line: lower, an
orbit decays within one revolution)."""
MAX_TETHER_OVER_ORBIT = 1e-2
"""The longest tether as a fraction of the orbit's radius: the paper's is 1.4e-3 (10 km at
6951 km). The model's gravity is exact, but a formation is a small thing on O's orbit: a
tether of 1 % of ``r_O`` (70 km in low orbit) is longer than any flown."""
MAX_TETHER_FREQUENCY = 1e5
"""The fastest tether (``sqrt(EA_i/(m_i Omega^2 L_i))``, units of ``Omega``; the paper's is 92):
every run resolves its oscillation, about 47 adaptive steps per period, so a tether 1000
times faster than the paper's takes some 4 million steps per orbit."""


def check_formation(
    masses_kg, rest_lengths_m, axial_stiffnesses_N, orbit_rate_rad_s, mu_m3_s2, eccentricity
) -> None:
    """Refuse a formation that is not one the model describes, naming the field and the
    bound: O's orbit outside the Earth (with the Earth's ``mu``: perigee at least
    `MIN_PERIGEE_ALTITUDE_M` up and every body above the surface), each tether at most
    `MAX_TETHER_OVER_ORBIT` of the orbit's radius, and finite groups with tethers no faster
    than `MAX_TETHER_FREQUENCY` (a run must be able to step through them).

    The numbers are those of `ltsf_jax.physics.params.FormationParams` (one per body or
    tether); plain Python, so the command line checks them before JAX loads.
    """
    W, e = orbit_rate_rad_s, eccentricity
    a = (mu_m3_s2 / W**2) ** (1.0 / 3.0)
    lengths, stiffnesses, masses = rest_lengths_m, axial_stiffnesses_N, masses_kg
    longest, perigee = max(lengths), a * (1.0 - e)
    earth = mu_m3_s2 == EARTH_MU_M3_S2  # O and the formation fly above the Earth
    if earth and perigee < EARTH_RADIUS_M + MIN_PERIGEE_ALTITUDE_M:
        fastest = math.sqrt(mu_m3_s2 * (1.0 - e) ** 3 / (EARTH_RADIUS_M + MIN_PERIGEE_ALTITUDE_M) ** 3)
        where = (
            f"{perigee / 1e3:.4g} km from the Earth's centre, inside the Earth"
            if perigee < EARTH_RADIUS_M
            else f"only {(perigee - EARTH_RADIUS_M) / 1e3:.4g} km above the Earth's surface"
        )
        raise ValueError(
            f"orbit_rate_rad_s = {orbit_rate_rad_s!r} rad/s and eccentricity = {e:g} put O's perigee "
            f"{where} (radius {EARTH_RADIUS_M / 1e3:.0f} km); it must be at least "
            f"{MIN_PERIGEE_ALTITUDE_M / 1e3:g} "
            f"km up: orbit_rate_rad_s <= {fastest:.4g} rad/s at this eccentricity"
        )
    if longest > MAX_TETHER_OVER_ORBIT * a:
        raise ValueError(
            f"rest_length_m = {longest:g} m is {longest / a:.3g} of the orbit's radius ({a:.4g} m); each "
            "tether "
            f"must be at most {MAX_TETHER_OVER_ORBIT:g} of it (allowed range (0, "
            f"{MAX_TETHER_OVER_ORBIT * a:.4g}] m)"
        )
    if earth and perigee - longest < EARTH_RADIUS_M:
        raise ValueError(
            f"rest_length_m = {longest:g} m reaches below the Earth's surface from O's perigee "
            f"({(perigee - EARTH_RADIUS_M) / 1e3:.4g} km up): allowed range (0, "
            f"{perigee - EARTH_RADIUS_M:.4g}] m"
        )
    for i, (EA, L) in enumerate(zip(stiffnesses, lengths)):
        with np.errstate(over="ignore", divide="ignore"):
            frequency = float(np.sqrt(np.float64(EA) / (np.float64(masses[i + 1]) * W * W * L)))
        if not (math.isfinite(frequency) and frequency <= MAX_TETHER_FREQUENCY):
            raise ValueError(
                f"mass_kg, axial_stiffness_N, rest_length_m and orbit_rate_rad_s make tether S0-S{i + 1} "
                "oscillate at "
                f"sqrt(EA/(m Omega^2 L)) = {frequency:.3g} Omega (the paper's: 92); allowed up to "
                f"{MAX_TETHER_FREQUENCY:g} Omega, which already takes millions of steps per orbit"
            )


MAX_SPIN_RATIO = 1e3
"""The largest ``|omega0/Omega|`` of a start: ten times the paper's tether frequency (92),
above which no tether holds a spinning line (its static stretch diverges at the tether's
own frequency); a spin of 1e308 would have started at infinite speed."""


def check_spin(name: str, value) -> float:
    """A spin rate ``omega0/Omega``: finite, ``|value| <= MAX_SPIN_RATIO``."""
    v = check_finite(name, value)
    if not abs(v) <= MAX_SPIN_RATIO:
        raise ValueError(
            f"{name} must be in [-{MAX_SPIN_RATIO:g}, {MAX_SPIN_RATIO:g}] (omega0/Omega), got {value!r}"
        )
    return v


RTOL_RANGE = (1e-14, 1e-3)
"""Relative tolerances whose answer means something: below ``1e-14`` (50 float64 ulps) the
step control asks for digits float64 does not have; above ``1e-3`` the solution has none
to give (the tether's fast mode is not resolved)."""
ATOL_MAX = 1e-3
"""The largest absolute tolerance, in units of ``L0`` and ``Omega L0``: 1e-3 ``L0`` is 10 m of
the paper's 10 km tether, a third of its static stretch."""


def check_rtol(value) -> float:
    """A relative tolerance in `RTOL_RANGE`."""
    v = check_positive("rtol", value)
    lo, hi = RTOL_RANGE
    if not lo <= v <= hi:
        raise ValueError(
            f"rtol must be in [{lo:g}, {hi:g}] (a solution of that relative accuracy), got {value!r}"
        )
    return v


def check_atol(value) -> float:
    """An absolute tolerance in ``(0, ATOL_MAX]``."""
    v = check_positive("atol", value)
    if v > ATOL_MAX:
        raise ValueError(f"atol must be in (0, {ATOL_MAX:g}] (units of L0 and Omega L0), got {value!r}")
    return v


MIN_ORBITS = 0.01
"""The shortest horizon, in orbits: about one oscillation of the paper's tether (92 per orbit),
the model's fastest motion. A class needs more (docs/model.md §7: a swing or a spin takes an
orbit to tell apart), and the command line says so below one orbit; a run of 1e-9 orbits
would have been "pendulum-like"."""
MAX_ORBITS = 1e4
"""The longest horizon, in orbits (about 2 years of the paper's orbit)."""


def check_orbits(orbits) -> float:
    """The horizon ``orbits`` in orbital periods, in ``[MIN_ORBITS, MAX_ORBITS]``."""
    v = check_positive("orbits", orbits)
    if not MIN_ORBITS <= v <= MAX_ORBITS:
        raise ValueError(
            f"orbits must be in [{MIN_ORBITS:g}, {MAX_ORBITS:g}] (orbital periods), got {orbits!r}"
        )
    return v


ANGLE_RANGE = "the open interval (-pi/2, pi/2) = (-1.5708, 1.5708) rad"
"""Where the initial angles ``theta0`` of a map (a sweep, a critical value, a periodic-orbit
search) lie: docs/model.md §7's domain (S2 = -S1, so a start at ``theta0 + pi`` is the same
formation with S1 and S2 swapped). A single run (`simulate`, `diagnose`, section points,
the testbed) takes any finite angle: its formation may start in any orientation."""


def check_angle(name: str, value) -> float:
    """An initial angle of a map, in `ANGLE_RANGE`."""
    v = check_finite(name, value)
    if not abs(v) < 0.5 * math.pi:
        raise ValueError(f"{name} must lie in {ANGLE_RANGE}, got {value!r}")
    return v


def check_angles(name: str, value):
    """`check_array_finite`, every value in `ANGLE_RANGE` (tracers pass unchecked)."""
    import jax.core  # imported here: the scalar checks serve the command line before JAX loads
    import jax.numpy as jnp

    arr = check_array_finite(name, value)
    if not isinstance(arr, jax.core.Tracer) and not bool(jnp.all(jnp.abs(arr) < 0.5 * math.pi)):
        raise ValueError(
            f"{name} must lie in {ANGLE_RANGE}, got values up to {float(jnp.max(jnp.abs(arr))):.6g}"
        )
    return arr


def check_grid(name: str, values, *, open_bound: float | None = None) -> np.ndarray:
    """A finite, non-empty 1-D float array; optionally inside ``(-open_bound, open_bound)``."""
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of numbers, got {values!r}") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values, got {arr[~np.isfinite(arr)][:3]} ...")
    if open_bound is not None and np.any(np.abs(arr) >= open_bound):
        where = (
            ANGLE_RANGE
            if open_bound == 0.5 * math.pi
            else f"the open interval (-{open_bound:.6g}, {open_bound:.6g})"
        )
        raise ValueError(f"{name} must lie in {where}, got values up to {np.abs(arr).max():.6g}")
    return arr


def check_array_finite(name: str, value):
    """A JAX array of finite values; tracers (under a user's ``vmap``/``jit``) pass unchecked."""
    import jax.core  # imported here: the scalar checks serve the command line before JAX loads
    import jax.numpy as jnp

    if isinstance(value, jax.core.Tracer):
        return jnp.asarray(value, dtype=float)
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return jnp.asarray(arr)


def check_knot_times(name: str, times) -> np.ndarray:
    """A schedule's knot times (s): at least 2, finite, from ``>= 0`` (the run's start), strictly
    increasing; as a float array, or a one-line error."""
    t = np.asarray(times, dtype=float)
    if t.size < 2:
        raise ValueError(f"{name} must hold at least 2 times, got {t.size}")
    for k, v in enumerate(t):
        check_finite(f"{name}[{k}]", v)
    if t[0] < 0.0:
        raise ValueError(f"{name} must start at >= 0 s (the run's start), got {float(t[0])!r}")
    if np.any(np.diff(t) <= 0.0):
        k = int(np.argmax(np.diff(t) <= 0.0))
        raise ValueError(
            f"{name} must be strictly increasing, got {float(t[k])!r} then {float(t[k + 1])!r} at index "
            f"{k + 1}"
        )
    return t
