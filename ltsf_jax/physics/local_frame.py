"""The local frame on O's integrated orbit, and the full model in it (docs/model.md §13.3).

Under J2 or drag (`ltsf_jax.physics.environment`) O no longer flies a Kepler orbit: its inertial
position and velocity ``(R, V)`` are states of the run, integrated under the same field as the
bodies, and the frame follows them: ``z`` towards the Earth's centre (``-R/r``), ``y`` against
the orbit's normal (``-h/|h|``, ``h = R x V``), ``x = y x z`` (along the motion). Its angular
velocity, in its own components, is::

    omega = (0, -|h|/r^2, -r (a_O . h)/|h|^2)

(the last term turns the orbit's plane: J2 and drag out of it), and ``omega'`` its time
derivative, taken through O's acceleration ``a_O`` and its rate (``jax.linearize``). A body at ``r``
moving at ``r'`` in the frame then obeys, with ``k = mu/r_O^3`` and gravity's difference in
Battin's form (`ltsf_jax.physics.gravity`)::

    r'' = k (tidal(r) - (x, 0, z)) - 2 omega x r' - omega' x r - omega x (omega x r)
          + C^T (p(R + C r, V + C (r' + omega x r)) - p_O(R, V)) + tethers and control

where ``C`` has the frame's axes as columns and ``p`` is the environment's acceleration beyond
central gravity (each body's drag with its own ballistic factor, O's with the formation's). With
J2 and drag off this is the circular orbit's field of docs/model.md §1, term for term.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array

from .dynamics import Model, full_components, full_field_components, stack_full
from .environment import Environment, cross, dot, orbit_field, perturbation
from .gravity import tidal_components


class LocalFrame(NamedTuple):
    """The frame at one instant: ``axes`` (x, y, z, each three inertial components), O's state
    ``R``, ``V``, acceleration ``a`` and its part ``p`` beyond central gravity (J2 and drag), its
    radius ``r``, and ``omega``, ``omega_dot`` in the frame's components (module docstring)."""

    axes: tuple
    R: tuple
    V: tuple
    a: tuple
    p: tuple
    r: Array
    omega: tuple
    omega_dot: tuple


def frame_rate(R, V, a) -> tuple:
    """``omega = (0, -|h|/r^2, -r (a . h)/|h|^2)`` in the frame's components (module docstring)."""
    h = cross(R, V)
    h2, r = dot(h, h), jnp.sqrt(dot(R, R))
    H = jnp.sqrt(h2)
    return (jnp.zeros_like(H), -H / (r * r), -r * dot(a, h) / h2)


def local_frame(tau, R, V, env: Environment) -> LocalFrame:
    """`LocalFrame` of O at ``(R, V)`` (component tuples) at ``tau``."""
    tau = jnp.asarray(tau, float)
    # one evaluation of O's field gives a, its part p beyond central gravity, and the linear map
    # of a's rate along the orbit (R' = V, V' = a): an NRLMSIS density is looked up once
    a, linear, p = jax.linearize(lambda t, R, V: orbit_field(t, R, V, env), tau, R, V, has_aux=True)
    omega, omega_dot = jax.jvp(frame_rate, (R, V, a), (V, a, linear(jnp.ones_like(tau), V, a)))
    h = cross(R, V)
    r, H = jnp.sqrt(dot(R, R)), jnp.sqrt(dot(h, h))
    z_axis, y_axis = tuple(-u / r for u in R), tuple(-u / H for u in h)
    return LocalFrame((cross(y_axis, z_axis), y_axis, z_axis), R, V, a, p, r, omega, omega_dot)


def to_inertial(frame: LocalFrame, u) -> tuple:
    """``C u``: frame components ``u`` as inertial ones."""
    x, y, z = frame.axes
    return tuple(u[0] * x[k] + u[1] * y[k] + u[2] * z[k] for k in range(3))


def body_frame_acceleration(tau, r, v, frame: LocalFrame, ballistic, env: Environment) -> list:
    """A body's acceleration at ``r`` moving at ``v`` in the frame (components), but for its
    tethers and the control: gravity's difference, the frame's terms and the environment's
    difference from O's (module docstring)."""
    x, _, z = r
    k = env.mu / frame.r**3
    t = tidal_components(*r, rho=frame.r)
    w, w_dot = frame.omega, frame.omega_dot
    coriolis, euler = cross(w, v), cross(w_dot, r)
    centrifugal = cross(w, cross(w, r))
    acc = [k * (t[0] - x), k * t[1], k * (t[2] - z)]
    acc = [acc[i] - 2.0 * coriolis[i] - euler[i] - centrifugal[i] for i in range(3)]
    if not (env.with_j2 or env.with_drag):
        return acc
    spin = cross(w, r)
    R_i = tuple(a + b for a, b in zip(frame.R, to_inertial(frame, r)))
    V_i = tuple(a + b for a, b in zip(frame.V, to_inertial(frame, [v[i] + spin[i] for i in range(3)])))
    diff = tuple(a - b for a, b in zip(perturbation(tau, R_i, V_i, ballistic, env), frame.p))
    return [acc[i] + dot(diff, frame.axes[i]) for i in range(3)]


def orbiting_field_components(tau, c: tuple, model: Model) -> tuple:
    """The full model and O's orbit on the flat components ``c``: the 18 of
    `ltsf_jax.physics.dynamics.full_components`, then O's ``R`` and ``V`` (inertial, 3 each);
    the derivatives in the same order."""
    env = model.environment
    assert env is not None, "the local frame needs a model with an environment"
    frame = local_frame(tau, c[18:21], c[21:24], env)

    def field(b, r, v):
        return body_frame_acceleration(tau, r, v, frame, env.ballistic[b], env)

    return full_field_components(tau, c[:18], model, frame=field) + tuple(c[21:24]) + tuple(frame.a)


def orbiting_vector_field(tau, state: tuple, model: Model) -> tuple:
    """Time derivative of ``(y, orbit)``: the full model's ``y`` (2, 3, 3) and O's inertial
    ``orbit = (R, V)`` (2, 3) (module docstring)."""
    y, orbit = state
    c = full_components(y) + tuple(orbit[0]) + tuple(orbit[1])
    out = orbiting_field_components(tau, c, model)
    return stack_full(out[:18]), jnp.stack([jnp.stack(out[18:21]), jnp.stack(out[21:24])])
