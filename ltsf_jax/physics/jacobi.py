"""The Jacobi integral of the full and reduced models (docs/model.md §6), in the internal L0
unit of `ltsf_jax.physics.dynamics`: conserved on a circular orbit without control, NaN on an
eccentric one (§9), changed by a reel's work (§11) or thrust's (§12).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .dynamics import Model, embed_in_plane, full_components, tether_constants
from .gravity import tidal_potential_components
from .tether import elastic_energy_components


def not_conserved(value, model: Model) -> Array:
    """``value``, or NaN (not available) where the frame's orbit is eccentric (the system is
    then time-periodic and has no Jacobi integral, docs/model.md §9) or under J2 or drag (O's
    frame turns unevenly and drag takes energy, §13.4)."""
    return value * jnp.nan if model.eccentric or model.environment is not None else value


def jacobi_components(c: tuple, model: Model, tau: ArrayLike = 0.0, rest: tuple | None = None):
    """`jacobi_integral` on the flat component tuple of `full_components`."""
    r = [c[3 * b : 3 * b + 3] for b in range(3)]
    sep = [tuple(r[b][k] - r[0][k] for k in range(3)) for b in (1, 2)]
    tethers = [tether_constants(model, i, tau) for i in range(2)]
    if rest is not None:
        tethers = [(k, rest[i]) for i, (k, _) in enumerate(tethers)]
    elastic = sum(elastic_energy_components(*sep[i], *tethers[i]) for i in range(2))
    if model.bodies is None:
        kinetic = 0.5 * sum(u * u for u in c[9:])
        potential = sum(tidal_potential_components(*r[b], rho=model.rho) for b in range(3))
        return not_conserved(kinetic + potential + elastic, model)
    m = model.bodies.mass  # per unit mass of S1 (§9.2)
    kinetic = sum(0.5 * m[b] * sum(u * u for u in c[9 + 3 * b : 12 + 3 * b]) for b in range(3))
    potential = sum(m[b] * tidal_potential_components(*r[b], rho=model.rho) for b in range(3))
    return not_conserved(kinetic + potential + elastic, model)


def jacobi_integral(
    y: Float[Array, "... 2 3 3"], model: Model, tau: ArrayLike = 0.0, rest: tuple | None = None
) -> Float[Array, ...]:
    """Jacobi integral of the full model per unit mass, units ``Omega^2 L0^2`` (docs/model.md §6).

    ``J = sum_i |v_i|^2/2 + sum_i U(r_i) + sum_tethers kappa max(d-1,0)^2/2``, conserved
    (asymmetric formation, §9.2: per unit mass of S1, each body's terms weighted by
    ``m_i/m1``, each tether's by ``EA_i L_i/(EA1 L1)``),
    without control and with the ideal constraints (their forces do no work while the
    constrained velocity is zero, and a held mother does not move). NaN on an eccentric
    orbit, where no such integral exists (docs/model.md §9). With a reel (§11) the tethers'
    lengths at ``tau`` (any shape broadcasting with ``y``'s samples) enter, or ``rest``, the
    two tethers' lengths (each broadcasting with ``y``'s samples; a tension law's, §11.4), and
    ``J`` is no longer conserved: it changes by the reel's work (`ltsf_jax.physics.reel`).
    """
    return jacobi_components(full_components(y), model, tau, rest)


def reduced_jacobi_components(xi: tuple, model: Model, tether: int = 0, tau: ArrayLike = 0.0):
    """`reduced_jacobi_integral` on the components ``(a, a', b, b')`` of the sub-satellite
    on tether ``tether`` (per unit mass of S1, as `jacobi_integral`)."""
    r = embed_in_plane(xi[0], xi[2], model.situation)
    if model.bodies is None:
        J = (
            0.5 * (xi[1] ** 2 + xi[3] ** 2)
            + tidal_potential_components(*r, rho=model.rho)
            + elastic_energy_components(*r, *tether_constants(model, tether, tau))
        )
        return not_conserved(J, model)
    J = model.bodies.mass[tether + 1] * (
        0.5 * (xi[1] ** 2 + xi[3] ** 2) + tidal_potential_components(*r, rho=model.rho)
    ) + elastic_energy_components(*r, *tether_constants(model, tether, tau))
    return not_conserved(J, model)


def reduced_jacobi_integral(xi: Float[Array, "... 4"], model: Model) -> Float[Array, ...]:
    """Jacobi integral of S1 in the reduced model (units ``Omega^2 L0^2``; NaN on an
    eccentric orbit)."""
    return reduced_jacobi_components(tuple(xi[..., k] for k in range(4)), model)
