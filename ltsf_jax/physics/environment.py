"""The environment's forces: the Earth's oblateness (J2) and atmospheric drag (docs/model.md §13).

Vectors here are inertial (the Earth's axis along z), as tuples of three components of any equal
shapes, in the model's units: lengths over ``L0``, time ``tau = Omega t``, accelerations over
``Omega^2 L0``; ``mu = rho^3`` (so O's unperturbed circular orbit has rate 1).

- J2 (§13.1): ``a = -(3/2) J2 mu R_E^2 / r^5 (x (1 - 5 z^2/r^2), y (1 - 5 z^2/r^2), z (3 - 5 z^2/r^2))``.
- Drag (§13.2): ``a = -B rho_air(h) |v_air| v_air`` with the air's velocity the Earth's turn,
  ``v_air = V - omega_E z_hat x R``, and the ballistic factor ``B = C_D A L0/(2 m)`` (m^3/kg; times
  the density in kg/m^3 it is the model's unit of ``1/L0``), the density from the run's atmosphere
  (`ltsf_jax.physics.atmosphere`) at the altitude above the ellipsoid.

`Environment` carries the numbers; `orbit_acceleration` is O's (gravity, J2 and the drag of a body
with the formation's ballistic factor) and `body_acceleration` a body's, but for its tethers.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.validation import EARTH_RADIUS_M
from .atmosphere import EARTH_ROTATION_RAD_S, ExponentialAtmosphere, Msis, altitude_m
from .params import FormationParams

EARTH_J2 = 1.08262668e-3
"""The Earth's second zonal harmonic (EGM 2008), with the equatorial radius
`ltsf_jax.core.validation.EARTH_RADIUS_M`."""


class Environment(eqx.Module):
    """The environment of a run in the model's units (module docstring).

    ``mu = rho^3``; ``j2`` (``EARTH_J2`` or 0) and ``earth_radius`` (``R_E/L0``) of the J2 term;
    ``ballistic``: ``B_i = C_D,i A_i L0/(2 m_i)`` per body S0, S1, S2 and ``ballistic_orbit``
    ``sum C_D A L0/(2 sum m)``, that of the formation as one body, which O flies; ``earth_rate``:
    ``omega_E/Omega``; ``orbit0``: O's inertial position and velocity at ``tau = 0``, (2, 3).
    Static: ``atmosphere``, ``length_unit_m`` (``L0``), ``time_unit_s`` (``1/Omega``), and which
    terms are on (``with_j2``, ``with_drag``: a term that is off is not computed).
    """

    mu: Float[Array, ""]
    j2: Float[Array, ""]
    earth_radius: Float[Array, ""]
    ballistic: Float[Array, 3]
    ballistic_orbit: Float[Array, ""]
    earth_rate: Float[Array, ""]
    orbit0: Float[Array, "2 3"]
    atmosphere: ExponentialAtmosphere | Msis = eqx.field(static=True)
    length_unit_m: float = eqx.field(static=True)
    time_unit_s: float = eqx.field(static=True)
    with_j2: bool = eqx.field(static=True)
    with_drag: bool = eqx.field(static=True)


def dot(u, w):
    """``u . w`` of component tuples."""
    return u[0] * w[0] + u[1] * w[1] + u[2] * w[2]


def cross(u, w) -> tuple:
    """``u x w`` of component tuples."""
    return (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])


def j2_acceleration(R, env: Environment) -> tuple:
    """The J2 term at ``R`` (module docstring)."""
    r2 = dot(R, R)
    z2 = R[2] * R[2] / r2
    c = -1.5 * env.j2 * env.mu * env.earth_radius**2 / (r2 * r2 * jnp.sqrt(r2))
    return (c * R[0] * (1.0 - 5.0 * z2), c * R[1] * (1.0 - 5.0 * z2), c * R[2] * (3.0 - 5.0 * z2))


def air_velocity(R, V, env: Environment) -> tuple:
    """The velocity relative to the turning atmosphere, ``V - omega_E z_hat x R``."""
    return (V[0] + env.earth_rate * R[1], V[1] - env.earth_rate * R[0], V[2])


def drag_acceleration(tau, R, V, ballistic, env: Environment) -> tuple:
    """Drag ``-B rho_air |v_air| v_air`` on a body of ballistic factor ``ballistic`` at ``(R, V)``."""
    u = air_velocity(R, V, env)
    L0 = env.length_unit_m
    position = jnp.stack(jnp.broadcast_arrays(*R), axis=-1) * L0
    density = env.atmosphere.density_kg_m3(altitude_m(position), position, tau * env.time_unit_s)
    c = -ballistic * density * jnp.sqrt(dot(u, u))
    return tuple(c * w for w in u)


def perturbation(tau, R, V, ballistic, env: Environment) -> tuple:
    """The environment's acceleration at ``(R, V)`` beyond central gravity: J2 and drag, those on."""
    out = (0.0, 0.0, 0.0)
    if env.with_j2:
        out = tuple(a + b for a, b in zip(out, j2_acceleration(R, env)))
    if env.with_drag:
        out = tuple(a + b for a, b in zip(out, drag_acceleration(tau, R, V, ballistic, env)))
    return out


def orbit_field(tau, R, V, env: Environment) -> tuple[tuple, tuple]:
    """``(a, p)``: O's acceleration (central gravity, and J2 and the formation's drag, those on)
    and its part ``p`` beyond central gravity."""
    r2 = dot(R, R)
    c = -env.mu / (r2 * jnp.sqrt(r2))
    extra = perturbation(tau, R, V, env.ballistic_orbit, env)
    return tuple(c * x + p for x, p in zip(R, extra)), extra


def orbit_acceleration(tau, R, V, env: Environment) -> tuple:
    """O's acceleration (`orbit_field`'s first part)."""
    return orbit_field(tau, R, V, env)[0]


def orbit_start(env: Environment, rho, inclination_rad, argument_of_latitude_rad) -> Float[Array, "2 3"]:
    """O's inertial state at ``tau = 0``: at ``argument_of_latitude_rad`` from the ascending node
    (on the x axis) of an orbit of inclination ``inclination_rad``, at radius ``rho``, moving
    across the radius at the locally circular speed ``sqrt(r (-a . r_hat))`` of gravity and J2
    there (exactly circular on the equator; ``rho`` with J2 off)."""
    ci, si = jnp.cos(inclination_rad), jnp.sin(inclination_rad)
    cu, su = jnp.cos(argument_of_latitude_rad), jnp.sin(argument_of_latitude_rad)
    unit = (cu, ci * su, si * su)
    along = (-su, ci * cu, si * cu)
    R = tuple(rho * u for u in unit)
    pull = -env.mu / rho**2 + (dot(j2_acceleration(R, env), unit) if env.with_j2 else 0.0)
    speed = jnp.sqrt(-rho * pull)
    return jnp.stack([jnp.stack(R), jnp.stack([speed * a for a in along])])


def environment_of(params) -> Environment | None:
    """The `Environment` of ``params`` in the model's units, or ``None`` where neither J2 nor
    drag acts (or ``params`` are dimensionless groups, which carry no environment)."""
    if not isinstance(params, FormationParams) or not params.perturbed:
        return None
    L0, W, rho = params.length_unit_m, params.orbit_rate_rad_s, params.rho
    area, coefficient, mass = params.drag_areas_m2, params.drag_coefficients, params.masses_kg
    f = lambda v: jnp.asarray(v, dtype=float)
    env = Environment(
        f(rho**3),
        f(EARTH_J2 if params.j2 else 0.0),
        f(EARTH_RADIUS_M / L0),
        f([c * a * L0 / (2.0 * m) for c, a, m in zip(coefficient, area, mass)]),
        f(sum(c * a for c, a in zip(coefficient, area)) * L0 / (2.0 * sum(mass))),
        f(EARTH_ROTATION_RAD_S / W),
        jnp.zeros((2, 3)),
        params.atmosphere,
        L0,
        1.0 / W,
        bool(params.j2),
        params.drag,
    )
    start = orbit_start(env, f(rho), f(params.inclination_rad), f(params.argument_of_latitude_rad))
    return eqx.tree_at(lambda e: e.orbit0, env, start)
