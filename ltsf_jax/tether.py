"""Elastic, tension-only tethers (SPEC §1, P3–P4).

``T = EA (d/L0 - 1)`` along the tether when ``d > L0``, else 0. In the internal L0 unit
the strain is ``d - 1`` (``d`` in tether lengths) and the force per unit mass is
``kappa * max(d - 1, 0)`` with ``kappa = EA/(m Omega^2 L0)``.

The switch at ``d = L0`` keeps the force continuous but not its derivative. For
reference-quality or differentiated runs an optional smoothing replaces ``max(e, 0)``
by ``delta * softplus(e / delta)`` (``delta`` is a strain, e.g. 1e-6); ``delta = 0``
(the default) is the exact tension-only law.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def positive_part(e: Float[Array, "..."], smoothing: float = 0.0) -> Float[Array, "..."]:
    """``max(e, 0)``, or ``smoothing * softplus(e/smoothing)`` when ``smoothing > 0``."""
    if smoothing == 0.0:
        return jnp.maximum(e, 0.0)
    return smoothing * jax.nn.softplus(e / smoothing)


def strain(separation: Float[Array, "... 3"]) -> Float[Array, "..."]:
    """Tether strain ``(d - L0)/L0`` from a separation vector in units of ``L0``."""
    return jnp.sqrt(jnp.sum(separation * separation, axis=-1)) - 1.0


def pull_components(dx, dy, dz, kappa, smoothing: float = 0.0):
    """`pull` on separate components of the separation (any equal shapes)."""
    d = jnp.sqrt(dx * dx + dy * dy + dz * dz)
    t = -kappa * positive_part(d - 1.0, smoothing) / d
    return t * dx, t * dy, t * dz


def pull(separation: Float[Array, "... 3"], kappa, smoothing: float = 0.0) -> Float[Array, "... 3"]:
    """Acceleration of the far end of a tether, ``-kappa max(d-1,0) sep/d`` (P3, P4).

    ``separation`` points from the near end to the far end (units of ``L0``); the near
    end receives the opposite acceleration (equal masses).
    """
    s = separation
    return jnp.stack(pull_components(s[..., 0], s[..., 1], s[..., 2], kappa, smoothing), axis=-1)


def elastic_energy_components(dx, dy, dz, kappa):
    """`elastic_energy` on separate components of the separation (any equal shapes)."""
    e = jnp.sqrt(dx * dx + dy * dy + dz * dz) - 1.0
    return 0.5 * kappa * jnp.maximum(e, 0.0) ** 2


def elastic_energy(separation: Float[Array, "... 3"], kappa) -> Float[Array, "..."]:
    """Stored energy per unit mass, ``kappa max(d-1,0)^2 / 2`` (units ``Omega^2 L0^2``).

    This is the exact law's energy; with smoothing on, the Jacobi integral built from it
    is conserved only up to ``O(kappa * smoothing^2)``.
    """
    s = separation
    return elastic_energy_components(s[..., 0], s[..., 1], s[..., 2], kappa)


def tension_N(params, separation_m: Float[Array, "... 3"]) -> Float[Array, "..."]:
    """SI tension ``EA max(d/L0 - 1, 0)`` in N for a separation vector in m."""
    e = strain(jnp.asarray(separation_m) / params.rest_length_m)
    return params.axial_stiffness_N * jnp.maximum(e, 0.0)
