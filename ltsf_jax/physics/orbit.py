"""The orbit of the frame's origin O: a Kepler ellipse, and the frame's motion along it.

docs/model.md §9. O flies an ellipse of eccentricity ``e`` whose mean motion is the
orbital rate ``n`` (``orbit_rate_rad_s``), so the period ``2 pi / n`` does not depend on
``e``. In the internal units (lengths over ``L0``, time ``tau = n t``) the semi-major
axis is ``rho = a/L0`` and ``mu = rho^3``. With the true anomaly ``nu`` (0 at perigee)
and ``p = 1 - e^2``::

    r_O   = rho p / (1 + e cos nu)              nu'  = (1 + e cos nu)^2 / p^(3/2)
    r_O'  = rho e sin nu / sqrt(p)              nu'' = -2 r_O' nu' / r_O

and ``k = mu / r_O^3 = ((1 + e cos nu)/p)^3`` is the squared rate of the circular orbit
through O's current radius. The time is mapped to ``nu`` through Kepler's equation
``M = E - e sin E``, ``M = M0 + tau``. ``e = 0`` gives ``nu = M``, ``r_O = rho``,
``nu' = k = 1``, ``nu'' = 0``: the circular orbit of docs/model.md §1.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

KEPLER_ITERATIONS = ((0.05, 2), (0.3, 3), (0.5, 4), (0.8, 5), (0.9, 6))
"""``(largest e, Newton iterations)``: from the start ``E = M + e sin M`` these many
iterations on Kepler's equation reach round-off for every ``M`` (measured, and checked in
the tests at each edge)."""


def kepler_iterations(e: float) -> int:
    """Newton iterations that `eccentric_anomaly` needs at eccentricity ``e`` (`KEPLER_ITERATIONS`)."""
    return next((n for top, n in KEPLER_ITERATIONS if e <= top), KEPLER_ITERATIONS[-1][1])


def wrap_angle(angle):
    """``angle`` brought into ``[-pi, pi]``."""
    return angle - 2.0 * math.pi * jnp.round(angle / (2.0 * math.pi))


def eccentric_anomaly(
    mean_anomaly: Float[ArrayLike, ...], e: Float[ArrayLike, ...], iterations: int | None = None
) -> Float[Array, ...]:
    """``E`` solving Kepler's equation ``E - e sin E = M`` (``M`` wrapped to ``[-pi, pi]``), rad.

    ``iterations``: Newton steps from ``E = M + e sin M``; default: enough for any ``e < 0.9``
    (`kepler_iterations` gives fewer for a given ``e``)."""
    M = wrap_angle(jnp.asarray(mean_anomaly, float))
    E = M + e * jnp.sin(M)
    for _ in range(KEPLER_ITERATIONS[-1][1] if iterations is None else iterations):
        E = E - (E - e * jnp.sin(E) - M) / (1.0 - e * jnp.cos(E))
    return E


def true_of_eccentric(E, e):
    """True anomaly ``nu = 2 atan2(sqrt(1+e) sin(E/2), sqrt(1-e) cos(E/2))``, rad."""
    return 2.0 * jnp.arctan2(jnp.sqrt(1.0 + e) * jnp.sin(0.5 * E), jnp.sqrt(1.0 - e) * jnp.cos(0.5 * E))


def mean_of_true(nu: Float[ArrayLike, ...], e: Float[ArrayLike, ...]) -> Float[Array, ...]:
    """Mean anomaly ``M = E - e sin E`` of the true anomaly ``nu`` (inverse of `true_anomaly`), rad."""
    nu = jnp.asarray(nu, float)
    E = 2.0 * jnp.arctan2(jnp.sqrt(1.0 - e) * jnp.sin(0.5 * nu), jnp.sqrt(1.0 + e) * jnp.cos(0.5 * nu))
    return E - e * jnp.sin(E)


def true_anomaly(tau: Float[ArrayLike, ...], e, mean_anomaly0=0.0) -> Float[Array, ...]:
    """True anomaly of O at ``tau`` (``M = mean_anomaly0 + tau``), in ``[-pi, pi]``, rad."""
    return true_of_eccentric(eccentric_anomaly(mean_anomaly0 + jnp.asarray(tau, float), e), e)


class FrameMotion(NamedTuple):
    """O's orbit at one instant, internal units (module docstring): ``nu`` rad, ``r_O`` in
    ``L0``, ``nu_dot`` in ``n``, ``nu_ddot`` in ``n^2``, ``k = mu/r_O^3`` in ``n^2``."""

    nu: Array
    r_O: Array
    r_O_dot: Array
    nu_dot: Array
    nu_ddot: Array
    k: Array


def frame_motion(tau, e, mean_anomaly0, rho, iterations: int | None = None) -> FrameMotion:
    """`FrameMotion` at ``tau`` on the ellipse of eccentricity ``e`` and semi-major axis ``rho``
    (docs/model.md §9); ``iterations`` as in `eccentric_anomaly`.

    From ``E`` directly, without the true anomaly's angle: with ``g = 1 - e cos E``,
    ``r_O = rho g``, ``1 + e cos nu = p/g``, ``sin nu = sqrt(p) sin E / g``, ``k = 1/g^3``.
    """
    E = eccentric_anomaly(mean_anomaly0 + jnp.asarray(tau, float), e, iterations)
    cE, sE = jnp.cos(E), jnp.sin(E)
    p, g = 1.0 - e * e, 1.0 - e * cE
    sqrt_p = jnp.sqrt(p)
    w = p / g  # 1 + e cos nu
    r_O = rho * g
    r_O_dot = rho * e * sE / g  # rho e sin(nu) / sqrt(p)
    nu_dot = w * w / (p * sqrt_p)
    return FrameMotion(
        true_of_eccentric(E, e), r_O, r_O_dot, nu_dot, -2.0 * r_O_dot * nu_dot / r_O, 1.0 / (g * g * g)
    )


SECTION_NEEDS_CIRCULAR = (
    "on an eccentric orbit the flow depends on time and a section point does not fix its image; "
    "use ltsf_jax.stroboscopic_map or stroboscopic_orbit (one orbital period, docs/model.md §9)"
)
"""Why the Poincaré-section analyses refuse an eccentric orbit (`require_circular`)."""
PERTURBED_NOT_AUTONOMOUS = (
    "J2 or drag (docs/model.md §13) make the field vary from orbit to orbit (O's orbit decays, its "
    "plane turns), and this analysis assumes an autonomous or periodic one: use simulate, or the "
    "batched loop's diagnose, sweep and critical values"
)
"""Why the analyses of an autonomous or periodic field refuse J2 and drag (`require_circular`,
`ltsf_jax.solvers.record.resolve_diffrax`)."""


def require_circular(params, entry: str, why: str = SECTION_NEEDS_CIRCULAR) -> None:
    """Refuse an eccentric orbit (``params.eccentricity > 0``): ``entry`` needs a circular one,
    because ``why``; and O's orbit under J2 or drag (docs/model.md §13), which is not one."""
    if getattr(params, "perturbed", False):
        raise ValueError(f"{entry}: {PERTURBED_NOT_AUTONOMOUS}")
    if params.eccentricity != 0.0:
        raise ValueError(
            f"{entry} needs a circular orbit (eccentricity 0), got eccentricity={params.eccentricity!r}: "
            f"{why}"
        )
