"""Elastic, tension-only tethers (docs/model.md §1, P3–P4).

``T = EA (d/L0 - 1)`` along the tether when ``d > L0``, else 0. In the internal L0 unit
the strain is ``d - 1`` (``d`` in tether lengths) and the force per unit mass is
``kappa * max(d - 1, 0)`` with ``kappa = EA/(m Omega^2 L0)``.

The switch at ``d = L0`` keeps the force continuous but not its derivative. An optional
smoothing replaces ``max(e, 0)`` by ``delta * softplus(e / delta)`` (``delta`` is a
strain, e.g. 1e-6); ``delta = 0`` (the default) is the exact tension-only law.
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


def pull_components(dx, dy, dz, kappa, smoothing: float = 0.0):
    """Acceleration ``-kappa max(d-1,0) sep/d`` of a tether's far end (P3, P4), per component.

    ``(dx, dy, dz)``: the separation from the near end to the far end in units of ``L0``
    (any equal shapes); the near end receives the opposite acceleration (equal masses).
    """
    d = jnp.sqrt(dx * dx + dy * dy + dz * dz)
    t = -kappa * positive_part(d - 1.0, smoothing) / d
    return t * dx, t * dy, t * dz


def elastic_energy_components(dx, dy, dz, kappa):
    """Stored energy per unit mass ``kappa max(d-1,0)^2 / 2`` (units ``Omega^2 L0^2``) of a
    tether with separation ``(dx, dy, dz)`` in units of ``L0``.

    This is the exact law's energy; with smoothing on, the Jacobi integral built from it
    is conserved only up to ``O(kappa * smoothing^2)``.
    """
    e = jnp.sqrt(dx * dx + dy * dy + dz * dz) - 1.0
    return 0.5 * kappa * jnp.maximum(e, 0.0) ** 2
