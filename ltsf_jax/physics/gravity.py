"""Orbital gravity plus centrifugal acceleration in the rotating frame, without cancellation.

docs/model.md §1: the frame o-xyz sits on a circular orbit of radius ``r_O``; the Earth's centre is
at ``R = (0, 0, r_O)``. The non-inertial, non-Coriolis part of the acceleration of a
point at ``r = (x, y, z)`` is (P1, P2, P5–P7)::

    a(r) = g(r) + Omega^2 (x, 0, z - r_O),     g(r) = -mu (r - R)/|r - R|^3.

Near the origin the two terms cancel to ``O(|r|/r_O)``; summed naively, float64 loses
about three digits and float32 everything. With ``g(0) = Omega^2 R`` and Battin's
``f(q) = (1+q)^(3/2) - 1 = q (3 + 3q + q^2)/(1 + (1+q)^(3/2))`` one gets the exact form::

    s    = (|r|^2 - 2 r_O z) / r_O^2          (so |r - R|^2 = r_O^2 (1 + s))
    a(r) = Omega^2 (1+s)^(-3/2) (x f(s), -y, (z - r_O) f(s))

in which no large terms cancel. In the internal L0 unit (lengths over ``L0``, time
``tau = Omega t``), ``Omega = 1`` and ``r_O = rho``.

The matching potential (Jacobi integral, docs/model.md §6) per unit mass, relative to the origin::

    U(r) - U(0) = Omega^2 [ y^2/2 - (r_O s)^2 (2 + w)/(2 w (1 + w)^2) ],   w = sqrt(1+s),

which is ``Omega^2 (y^2 - 3 z^2)/2`` to leading order (Hill's tidal potential).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def _s(x, y, z, rho):
    """``s = (|r|^2 - 2 rho z)/rho^2``: ``|r - R|^2 = rho^2 (1 + s)``."""
    return (x * x + y * y + z * z - 2.0 * rho * z) * (1.0 / (rho * rho))


def tidal_components(x, y, z, rho):
    """`tidal_acceleration` on separate coordinates (any equal shapes): ``(a_x, a_y, a_z)``.

    Elementwise, with one square root per point: the form the batched loops use (a
    structure-of-arrays state keeps every lane's coordinate contiguous). The in-plane
    factor ``f(s) (1+s)^(-3/2)`` is written as one division and ``s`` as a product, so that
    XLA's CPU fusion keeps one buffer per point for it (`ltsf_jax.solvers.backend`).
    """
    s = _s(x, y, z, rho)
    q = (1.0 + s) * jnp.sqrt(1.0 + s)  # (1+s)^(3/2) = |r - R|^3 / r_O^3
    fs = (
        s * (3.0 + 3.0 * s + s * s) / ((1.0 + q) * q)
    )  # Battin f(s) (1+s)^(-3/2), f = s (3 + 3s + s^2)/(1 + q)
    return x * fs, -y / q, (z - rho) * fs


def tidal_acceleration(r: Float[Array, "... 3"], rho) -> Float[Array, "... 3"]:
    """Gravity plus centrifugal acceleration (docs/model.md §1, stable form), internal L0 unit.

    **Arguments:** ``r``: position(s) in units of ``L0``; ``rho = r_O/L0``.
    **Returns:** acceleration in units of ``Omega^2 L0``.
    """
    return jnp.stack(tidal_components(r[..., 0], r[..., 1], r[..., 2], rho), axis=-1)


def tidal_potential_components(x, y, z, rho):
    """`tidal_potential` on separate coordinates (any equal shapes)."""
    s = _s(x, y, z, rho)
    rs, w = rho * s, jnp.sqrt(1.0 + s)
    return 0.5 * y * y - rs * rs * (2.0 + w) / (2.0 * w * (1.0 + w) ** 2)


def tidal_potential(r: Float[Array, "... 3"], rho) -> Float[Array, ...]:
    """Potential of `tidal_acceleration` relative to the origin, units of ``Omega^2 L0^2``."""
    return tidal_potential_components(r[..., 0], r[..., 1], r[..., 2], rho)


def tidal_acceleration_m_s2(params, r_m: Float[ArrayLike, "... 3"]) -> Float[Array, "... 3"]:
    """SI wrapper of `tidal_acceleration`: position in m -> acceleration in m/s^2."""
    L0 = params.length_unit_m
    a = tidal_acceleration(jnp.asarray(r_m) / L0, params.rho)
    return a * params.orbit_rate_rad_s**2 * L0
