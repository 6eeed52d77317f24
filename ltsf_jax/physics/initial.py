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

from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from .dynamics import Model, embed_in_plane, frame_components, reduced_to_full, stack_full, tether_constants


def equilibrium_length(model: Model, theta0, omega_ratio, iterations: int = 6) -> Float[Array, ""]:
    """Static stretch ``d0`` (units of L0) of the paper's formation, solving
    ``kappa (d/l - 1) = d w^2 + u.(gravity and frame) - L''`` on S1's side (S2 mirrors it),
    with ``l`` the rest length at the start (1, or a reel's length at ``t = 0``, §11) and
    ``L''`` the reel's acceleration there, which a sub-satellite following its tether needs
    (0 without a reel; `reel_accelerations`).

    ``u`` is the tether direction, ``w = omega_ratio``, and gravity and the frame's
    accelerations are those at ``tau = 0`` (`ltsf_jax.physics.dynamics.frame_components`);
    the fixed-point map contracts by ``O(w^2/kappa)``, so a few iterations reach machine
    precision. For equal bodies the mother's reactions to the two tethers cancel, so this is
    the balance of a held mother and of a free one alike. An asymmetric formation:
    `equilibrium_lengths`.
    """
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    u = embed_in_plane(jnp.sin(theta0), jnp.cos(theta0), model.situation)
    t = embed_in_plane(jnp.cos(theta0), -jnp.sin(theta0), model.situation)
    rest, follow = tether_constants(model, 0)[1], reel_accelerations(model)[0]
    d = rest * jnp.ones_like(theta0)
    for _ in range(iterations):
        acc = frame_components(
            0.0, tuple(d * u[k] for k in range(3)), tuple(w * d * t[k] for k in range(3)), model
        )
        d = rest * (1.0 + (w * w * d + sum(u[k] * acc[k] for k in range(3)) - follow) / model.kappa)
    return d


def equilibrium_lengths(model: Model, theta0, omega_ratio, iterations: int = 8) -> tuple[Array, Array]:
    """``(d1, d2)``, units of L0: the static stretches of an asymmetric formation (§9.2).

    The line spins rigidly at ``w = omega_ratio`` with S1 at ``+d1 u`` and S2 at ``-d2 u``
    from S0, about the formation's centre of mass at O (a free mother) or about S0 at O (a
    held one). Both lengths stay constant at the start when the tensions
    ``T_i = kappa s_i (d_i/l_i - 1)`` (per unit mass of S1) balance each tether's relative
    radial acceleration, the mother's recoil included::

        T_1 (1/mu_1 + 1/mu_0) - T_2/mu_0 = R_1,     T_2 (1/mu_2 + 1/mu_0) - T_1/mu_0 = R_2
        R_i = w^2 d_i + u_i . (a(r_i, v_i) - a(r_0, v_0)) - L_i''

    with ``u_i`` the outward direction of tether ``i``, ``a`` gravity and the frame's
    accelerations at ``tau = 0`` and ``mu_b = m_b/m1``; a held mother has no recoil
    (``1/mu_0 -> 0``). The fixed-point map (lengths -> ``R`` -> tensions -> lengths)
    contracts by ``O(w^2/kappa)``. ``L_i''``: a reel's acceleration at the start (§11), which a
    sub-satellite following its tether needs (0 without a reel).
    """
    b = model.bodies
    assert b is not None, "equilibrium_lengths is for an asymmetric formation (model.bodies)"
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    u = embed_in_plane(jnp.sin(theta0), jnp.cos(theta0), model.situation)
    t = embed_in_plane(jnp.cos(theta0), -jnp.sin(theta0), model.situation)
    (k1, l1), (k2, l2) = (tether_constants(model, i) for i in range(2))
    follow = reel_accelerations(model)
    inv0 = 0.0 if model.mother_held else 1.0 / b.mass[0]
    inv1, inv2 = 1.0 / b.mass[1], 1.0 / b.mass[2]
    d1, d2 = l1 * jnp.ones_like(theta0), l2 * jnp.ones_like(theta0)
    for _ in range(iterations):
        shift = 0.0 if model.mother_held else (b.mass[1] * d1 - b.mass[2] * d2) / jnp.sum(b.mass)
        s = (-shift, d1 - shift, -d2 - shift)  # along u from O: S0, S1, S2
        acc = [
            frame_components(
                0.0, tuple(s_b * u[k] for k in range(3)), tuple(w * s_b * t[k] for k in range(3)), model
            )
            for s_b in s
        ]
        rel = [sum(u[k] * (acc[b_][k] - acc[0][k]) for k in range(3)) for b_ in (1, 2)]
        r1, r2 = w * w * d1 + rel[0] - follow[0], w * w * d2 - rel[1] - follow[1]
        a11, a22 = inv1 + inv0, inv2 + inv0
        det = a11 * a22 - inv0 * inv0
        T1, T2 = (a22 * r1 + inv0 * r2) / det, (a11 * r2 + inv0 * r1) / det
        d1, d2 = l1 * (1.0 + T1 / k1), l2 * (1.0 + T2 / k2)
    return d1, d2


def initial_reduced(
    model: Model, theta0: Float[ArrayLike, ""], omega_ratio: Float[ArrayLike, ""], prestretch: bool = False
) -> Float[Array, 4]:
    """Reduced state ``xi0 = (a, a', b, b')`` in the L0 unit (docs/model.md §4); with a reel
    (§11) at its length at the start, moving along the tether at its rate there."""
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    rest = tether_constants(model, 0)[1]  # 1.0, or a reel's length at the start (§11)
    d = equilibrium_length(model, theta0, w) if prestretch else rest * jnp.ones_like(theta0)
    s, c = jnp.sin(theta0), jnp.cos(theta0)
    if model.reel is not None:  # moving out (or in) at the reel's rate at the start (§11)
        u = reel_rates(model)[0]
        return jnp.stack([d * s, w * d * c + u * s, d * c, -w * d * s + u * c])
    return jnp.stack([d * s, w * d * c, d * c, -w * d * s])


def reel_accelerations(model: Model) -> tuple:
    """Each tether's reel acceleration ``d^2L/dtau^2`` just after the start (§11), which a
    sub-satellite following its tether needs: Python 0.0s without a reel."""
    return (0.0, 0.0) if model.reel is None else tuple(model.reel.start_acceleration(i) for i in range(2))


def reel_rates(model: Model) -> tuple:
    """Each tether's reel rate ``dL/dtau`` at the start (§11): Python 0.0s without a reel."""
    return (0.0, 0.0) if model.reel is None else tuple(model.reel.rate(0.0, i) for i in range(2))


class Start(NamedTuple):
    """How a run starts, beyond ``(theta0, omega_ratio)`` (static; docs/model.md §4):
    ``prestretch`` (the static stretch instead of the rest length), ``tilt0`` (rad) and
    ``tilt_rate0`` (units of ``Omega``) out of the situation's plane."""

    prestretch: bool = False
    tilt0: float = 0.0
    tilt_rate0: float = 0.0


def initial_state(model: Model, theta0, omega_ratio, start: Start, reduced: bool = False):
    """`initial_reduced` or `initial_full` of ``start``."""
    if reduced:
        return initial_reduced(model, theta0, omega_ratio, start.prestretch)
    return initial_full(model, theta0, omega_ratio, start.prestretch, start.tilt0, start.tilt_rate0)


def is_tilted(tilt0, tilt_rate0) -> bool:
    """Whether a start leaves the situation's plane (a traced tilt counts as tilted)."""
    plain = isinstance(tilt0, (int, float)) and isinstance(tilt_rate0, (int, float))
    return not (plain and tilt0 == 0.0 and tilt_rate0 == 0.0)


def normal_axis(situation) -> list[float]:
    """The unit normal of the situation's plane, along the axis it does not contain: +y in
    situation 1, +x in 2, +z in 3 (docs/model.md §3)."""
    return [0.0 if (situation.e_a[k] or situation.e_b[k]) else 1.0 for k in range(3)]


def tilted_line(model: Model, theta0, omega_ratio, tilt0, tilt_rate0) -> tuple[list, list]:
    """``(u, q)``: the tether direction of a tilted start and its velocity per unit length.

    The in-plane line at ``theta0`` (``u0 = sin(theta0) e_a + cos(theta0) e_b``) is turned
    out of the plane by ``tilt0`` about the in-plane axis perpendicular to it
    (``t = cos(theta0) e_a - sin(theta0) e_b``), towards the plane's normal ``n``
    (`normal_axis`): ``u = cos(tilt0) u0 + sin(tilt0) n``. It spins in its plane at
    ``omega_ratio`` about ``t``'s normal and out of it at ``tilt_rate0``:
    ``q = omega_ratio t + tilt_rate0 (-sin(tilt0) u0 + cos(tilt0) n)`` (units of ``Omega``).
    """
    theta0, psi, rate = (jnp.asarray(v, float) for v in (theta0, tilt0, tilt_rate0))
    w = jnp.asarray(omega_ratio, float)
    u0 = embed_in_plane(jnp.sin(theta0), jnp.cos(theta0), model.situation)
    t = embed_in_plane(jnp.cos(theta0), -jnp.sin(theta0), model.situation)
    n = normal_axis(model.situation)
    c, s = jnp.cos(psi), jnp.sin(psi)
    u = [c * u0[k] + s * n[k] for k in range(3)]
    q = [w * t[k] + rate * (-s * u0[k] + c * n[k]) for k in range(3)]
    return u, q


def line_balance(model: Model, u, q, tether: int = 0, iterations: int = 6):
    """Static stretch ``d`` of a line of direction ``u`` moving at ``d q`` with S0 at rest at
    O (units of L0): ``kappa_i (d/l_i - 1)/mu_i = d |q|^2 + u . (gravity and frame) - L_i''``,
    the balance of `equilibrium_length` along a tilted line (``L_i''``: `reel_accelerations`)."""
    stiffness, rest = tether_constants(model, tether)
    follow = reel_accelerations(model)[tether]
    if model.bodies is not None:
        stiffness = stiffness / model.bodies.mass[tether + 1]
    speed2 = sum(qk * qk for qk in q)
    d = rest * jnp.ones_like(speed2)
    for _ in range(iterations):
        r, v = tuple(d * u[k] for k in range(3)), tuple(d * q[k] for k in range(3))
        acc = frame_components(0.0, r, v, model)
        d = rest * (1.0 + (speed2 * d + sum(u[k] * acc[k] for k in range(3)) - follow) / stiffness)
    return d


def tilted_full(model: Model, theta0, omega_ratio, prestretch, tilt0, tilt_rate0) -> Float[Array, "2 3 3"]:
    """The full state of a tilted start (`tilted_line`): S1 at ``d1 u``, S2 at ``-d2 u``
    (S2 placed symmetrically), moving at ``+-d_i q``, S0 at rest at O; for a free mother of
    an asymmetric formation the whole state shifted so that the centre of mass sits at O at
    rest, as in the plane. ``prestretch``: each tether at its static stretch along the
    tilted line, with S0 at O (`line_balance`; the mother's recoil of §9.2 enters only the
    in-plane start's `equilibrium_lengths`)."""
    u, q = tilted_line(model, theta0, omega_ratio, tilt0, tilt_rate0)
    rest = [tether_constants(model, i)[1] for i in range(2)]
    one = jnp.ones_like(jnp.asarray(theta0, float))
    d = [line_balance(model, u, q, i) if prestretch else rest[i] * one for i in range(2)]
    if model.bodies is None and prestretch:
        d[1] = d[0]  # S2 mirrors S1, as the in-plane start's
    zero = 0.0 * one
    out = reel_rates(model)  # moving along the tethers at the reel's rates (§11)
    r = [[zero] * 3, [d[0] * u[k] for k in range(3)], [-d[1] * u[k] for k in range(3)]]
    v = [[zero] * 3, [d[0] * q[k] + out[0] * u[k] for k in range(3)]]
    v.append([-d[1] * q[k] - out[1] * u[k] for k in range(3)])
    if model.bodies is not None and not model.mother_held:  # the centre of mass at O, at rest
        m = model.bodies.mass
        for p in (r, v):
            centre = [sum(m[b] * p[b][k] for b in range(3)) / jnp.sum(m) for k in range(3)]
            for b in range(3):
                p[b] = [p[b][k] - centre[k] for k in range(3)]
    return stack_full(tuple(x for p in (r, v) for b in range(3) for x in p[b]))


def initial_full(
    model: Model,
    theta0: Float[ArrayLike, ""],
    omega_ratio: Float[ArrayLike, ""],
    prestretch: bool = False,
    tilt0=0.0,
    tilt_rate0=0.0,
) -> Float[Array, "2 3 3"]:
    """Full state ``(2, 3, 3)`` in the L0 unit (docs/model.md §4; §9.2 for an asymmetric
    formation: each tether at its own length, the centre of mass at O at rest when the
    mother is free). ``tilt0`` (rad) and ``tilt_rate0`` (units of ``Omega``): a start turned
    out of the situation's plane (`tilted_full`, docs/model.md §4); 0 for the in-plane
    start, computed exactly as it always is."""
    if is_tilted(tilt0, tilt_rate0):
        return tilted_full(model, theta0, omega_ratio, prestretch, tilt0, tilt_rate0)
    if model.bodies is None:
        return reduced_to_full(initial_reduced(model, theta0, omega_ratio, prestretch), model.situation)
    theta0, w = jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)
    u = embed_in_plane(jnp.sin(theta0), jnp.cos(theta0), model.situation)
    t = embed_in_plane(jnp.cos(theta0), -jnp.sin(theta0), model.situation)
    d = (
        equilibrium_lengths(model, theta0, w)
        if prestretch
        else [tether_constants(model, i)[1] * jnp.ones_like(theta0) for i in range(2)]
    )
    zero = jnp.zeros_like(theta0)
    out = reel_rates(model)  # moving along the tethers at the reel's rates (§11)
    r = [[zero] * 3, [d[0] * u[k] for k in range(3)], [-d[1] * u[k] for k in range(3)]]
    v = [[zero] * 3, [w * d[0] * t[k] + out[0] * u[k] for k in range(3)]]
    v.append([-w * d[1] * t[k] - out[1] * u[k] for k in range(3)])
    if not model.mother_held:  # the centre of mass at O, at rest
        m = model.bodies.mass
        for q in (r, v):
            centre = [sum(m[b] * q[b][k] for b in range(3)) / jnp.sum(m) for k in range(3)]
            for b in range(3):
                q[b] = [q[b][k] - centre[k] for k in range(3)]
    return stack_full(tuple(x for q in (r, v) for b in range(3) for x in q[b]))
