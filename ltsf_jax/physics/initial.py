"""Initial conditions from ``(theta0, omega_ratio)`` (docs/model.md §4).

S0 at rest at the origin; S1 at distance ``d0`` at angle ``alpha0`` in the situation's
plane, S2 = -S1; ``v1 = omega0 d0 (cos(alpha0) e_a - sin(alpha0) e_b)``, ``v2 = -v1``.
``omega_ratio = omega0/Omega`` is dimensionless. ``d0 = L0`` (unstretched) by default;
``prestretch=True`` takes the static equilibrium length at which the tether tension
balances the radial part of the tidal, Coriolis and centripetal accelerations of the
initial motion, so the tether's fast radial mode starts (nearly) unexcited.

An asymmetric formation (docs/model.md §9.2) starts each sub-satellite at its own tether's
rest length (or its own static stretch), on opposite sides of S0 as for equal ones; with
the mother free, the whole formation is then shifted so that its centre of mass sits at
O at rest (the mother held stays at O).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .dynamics import Model, embed_in_plane, frame_components, reduced_to_full, stack_full, tether_constants


def equilibrium_length(model: Model, theta0, omega_ratio, iterations: int = 6, tether: int = 0) -> Float[Array, ""]:
    """Static stretch ``d0`` (units of L0) solving ``kappa (d-1) = d w^2 + u.(gravity and frame)``.

    ``u`` is the tether direction, ``w = omega_ratio``, and gravity and the frame's
    accelerations are those at ``tau = 0`` (`ltsf_jax.physics.dynamics.frame_components`);
    the fixed-point map contracts by ``O(w^2/kappa)``, so a few iterations reach machine
    precision. ``tether`` 1 (S0-S2) of an asymmetric formation solves
    ``kappa s_2 (d/l_2 - 1)/(m2/m1) = ...`` with its own ratios (§9.2), on S1's side as the
    mirrored start of equal tethers does (the tidal field differs between the two sides
    by ``O(d/rho)``, a relative 1e-6 of the stretch).
    """
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    u = embed_in_plane(jnp.sin(theta0), jnp.cos(theta0), model.situation)
    t = embed_in_plane(jnp.cos(theta0), -jnp.sin(theta0), model.situation)
    b = model.bodies
    stiffness, rest = tether_constants(model, tether)
    if b is not None:  # the tension's acceleration of the sub-satellite
        stiffness = stiffness / b.mass[tether + 1]
    d = rest * jnp.ones_like(theta0)
    for _ in range(iterations):
        acc = frame_components(0.0, tuple(d * u[k] for k in range(3)), tuple(w * d * t[k] for k in range(3)), model)
        outward = w * w * d + sum(u[k] * acc[k] for k in range(3))
        d = 1.0 + outward / stiffness if b is None else rest * (1.0 + outward / stiffness)
    return d


def initial_reduced(model: Model, theta0: Float[ArrayLike, ""], omega_ratio: Float[ArrayLike, ""], prestretch: bool = False) -> Float[Array, "4"]:
    """Reduced state ``xi0 = (a, a', b, b')`` in the L0 unit (docs/model.md §4)."""
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    d = equilibrium_length(model, theta0, w) if prestretch else jnp.ones_like(theta0)
    s, c = jnp.sin(theta0), jnp.cos(theta0)
    return jnp.stack([d * s, w * d * c, d * c, -w * d * s])


def initial_full(model: Model, theta0: Float[ArrayLike, ""], omega_ratio: Float[ArrayLike, ""], prestretch: bool = False) -> Float[Array, "2 3 3"]:
    """Full state ``(2, 3, 3)`` in the L0 unit (docs/model.md §4; §9.2 for an asymmetric
    formation: each tether at its own length, the centre of mass at O at rest when the
    mother is free)."""
    if model.bodies is None:
        return reduced_to_full(initial_reduced(model, theta0, omega_ratio, prestretch), model.situation)
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    u = embed_in_plane(jnp.sin(theta0), jnp.cos(theta0), model.situation)
    t = embed_in_plane(jnp.cos(theta0), -jnp.sin(theta0), model.situation)
    d = [equilibrium_length(model, theta0, w, tether=i) if prestretch else model.bodies.rest[i] * jnp.ones_like(theta0) for i in range(2)]
    zero = jnp.zeros_like(theta0)
    r = [[zero] * 3, [d[0] * u[k] for k in range(3)], [-d[1] * u[k] for k in range(3)]]
    v = [[zero] * 3, [w * d[0] * t[k] for k in range(3)], [-w * d[1] * t[k] for k in range(3)]]
    if not model.mother_held:  # the centre of mass at O, at rest
        m = model.bodies.mass
        for q in (r, v):
            centre = [sum(m[b] * q[b][k] for b in range(3)) / jnp.sum(m) for k in range(3)]
            for b in range(3):
                q[b] = [q[b][k] - centre[k] for k in range(3)]
    return stack_full(tuple(x for q in (r, v) for b in range(3) for x in q[b]))
