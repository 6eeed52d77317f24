"""Checks of user input, in one place: each raises a ``ValueError`` that names the input
and the allowed range, before anything is integrated.

Every entry point of the package validates with these, and the command line with the
same functions while it parses its arguments (so they load JAX only where an array
check needs it); messages speak the user's terms
(``"orbits must be finite and > 0 (allowed range (0, inf)), got 0.0"``).
"""

from __future__ import annotations

import math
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


def check_positive(name: str, value) -> float:
    """A finite number ``> 0``."""
    v = _number(name, value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0 (allowed range (0, inf)), got {value!r}")
    return v


def check_per_entry(name: str, value, count: int, what: str):
    """``value`` as a float (one number: every entry equal) or as a tuple of ``count``
    floats (one per ``what``), each finite and ``> 0``; the error names the entry."""
    if isinstance(value, (list, tuple, np.ndarray)):
        entries = (
            list(np.asarray(value, dtype=object).ravel()) if isinstance(value, np.ndarray) else list(value)
        )
        if len(entries) != count:
            raise ValueError(
                f"{name} must be one number or {count} numbers (one per {what}), got {len(entries)}: "
                f"{value!r}"
            )
        return tuple(check_positive(f"{name}[{i}]", v) for i, v in enumerate(entries))
    return check_positive(name, value)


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


def check_orbits(orbits) -> float:
    """The horizon ``orbits`` in orbital periods, ``> 0``."""
    return check_positive("orbits", orbits)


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
