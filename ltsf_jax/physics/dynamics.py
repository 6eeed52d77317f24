"""Equations of motion in the internal L0 unit: full 18-state and reduced 4-state models.

Units: lengths over ``L0``, time ``tau = Omega t`` (so ``Omega = 1``), accelerations over
``Omega^2 L0``. The state of the full model is ``y`` of shape ``(2, 3, 3)`` indexed
``[position/velocity, body S0/S1/S2, x/y/z]``; the reduced model's state is
``xi = (a, a', b, b')`` of S1 in the situation's plane (docs/model.md §5). ``rho = r_O/L0`` and
``kappa = EA/(m Omega^2 L0)`` (see `ltsf_jax.physics.params`).

Per body (docs/model.md §1, P1–P7, P17–P19, P24–P25, P28–P29 with the corrected denominator)::

    r_i'' = tidal(r_i) + (2 z_i', 0, -2 x_i') + tether pulls + thrust + control

On an eccentric orbit (docs/model.md §9, `ltsf_jax.physics.orbit`) the frame's rate
``nu'`` and radius ``r_O`` vary with time: ``tidal`` is taken about the current ``r_O``
and scaled by ``k = mu/r_O^3``, the frame adds ``(nu'^2 - k) (x, 0, z)`` (centrifugal
beyond the circular part) and the Euler term ``nu'' (z, 0, -x)``, and the Coriolis term
is ``2 nu' (z', 0, -x')``. At ``e = 0`` every extra term is exactly zero.

An asymmetric formation (docs/model.md §9.2, `Bodies`) has a mass per body and a rest
length and stiffness per tether: tether ``i`` pulls its sub-satellite by
``kappa s_i max(d_i/l_i - 1, 0) / (m_i/m1)`` and the mother by the same force over
``m0/m1``. ``Model.bodies`` is ``None`` for the paper's formation, which then computes
exactly what it always has.

The control (docs/model.md §3) acts on the situation's suppressed axis: ``"ideal"`` cancels that
acceleration component exactly (a workless constraint), ``"pd"`` adds a finite-gain
force ``-(kp q + kd q')`` per unit mass (gains in units of ``Omega^2`` and ``Omega``),
``"none"`` leaves the axis free. With the mother ``held``, S0's acceleration is zero
(station keeping at the origin).
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..core.validation import check_choice, check_eccentricity, check_finite, check_non_negative
from .environment import Environment
from .graph import Graph
from .gravity import tidal_components
from .orbit import frame_motion, kepler_iterations, mean_of_true
from .reel import Reel
from .situations import Situation, get_situation
from .tension_law import TensionFeedback
from .tether import pull_components
from .thrust import Thrust, thrust_components

CONTROLS = ("ideal", "pd", "none")
MOTHER_MODES = ("free", "held")


class Bodies(eqx.Module):
    """The masses and tethers of an asymmetric formation (docs/model.md §9.2), in the
    reference of body S1 and tether S0-S1: ``mass = (m0, m1, m2)/m1``, ``rest = (L1, L2)/L1``,
    ``stiffness = (EA1, EA2)/EA1`` (arrays, so one compiled solve serves every ratio)."""

    mass: Float[Array, 3]
    rest: Float[Array, 2]
    stiffness: Float[Array, 2]

    @classmethod
    def of(cls, ratios) -> Bodies:
        """From `ltsf_jax.physics.params.FormationParams.ratios` ``(m0/m1, m2/m1, L2/L1, EA2/EA1)``."""
        m0, m2, l2, s2 = (float(r) for r in ratios)
        f = lambda *v: jnp.asarray(v, dtype=float)
        return cls(f(m0, 1.0, m2), f(1.0, l2), f(1.0, s2))


def tether_constants(model: Model, tether: int, tau: ArrayLike = 0.0) -> tuple:
    """``(kappa s_i, l_i)``: stiffness and rest length of tether ``tether`` (0: S0-S1, 1:
    S0-S2) at ``tau`` in the L0 unit (§9.2; with a reel, its length at ``tau``, §11; with a
    tension law, its length at the start, which the run's state carries on, §11.4);
    ``(kappa, 1.0)`` for the paper's formation."""
    bodies = model.bodies
    stiffness = model.kappa if bodies is None else model.kappa * bodies.stiffness[tether]
    if model.reel is not None:
        return stiffness, model.reel.length(tau, tether)
    if model.tension_law is not None:
        return stiffness, model.tension_law.start
    return stiffness, 1.0 if bodies is None else bodies.rest[tether]


def rest_lengths(model: Model, tau: ArrayLike = 0.0) -> tuple:
    """The tethers' rest lengths at ``tau`` in units of ``L0``: Python 1.0s for the paper's formation."""
    return tuple(tether_constants(model, i, tau)[1] for i in range(2))


def require_symmetric(model, entry: str, why: str) -> None:
    """Refuse ``entry`` for an asymmetric formation (docs/model.md §9.2), saying ``why``;
    ``model``: a `Model`, or `FormationParams` / `DimensionlessGroups`."""
    if getattr(model, "bodies", None) is not None or getattr(model, "ratios", None) is not None:
        raise ValueError(
            f"{entry} assumes equal bodies and tethers ({why}); this formation has mass_kg, rest_length_m or "
            "axial_stiffness_N per body or tether: use the full model (simulate with model='full', sweep, "
            "diagnose, critical values)"
        )


class Model(eqx.Module):
    """Everything the vector fields need: numbers as arrays, switches as static fields.

    ``rho`` and ``kappa`` are JAX arrays so that one compiled solve serves every
    parameter set and derivatives with respect to them exist (docs/model.md §2 groups).
    ``eccentricity`` and ``mean_anomaly0`` (O's mean anomaly at ``tau = 0``) place the
    frame on its orbit (docs/model.md §9); ``eccentric`` (static) switches the terms of a
    varying frame on, so a circular run computes exactly what it always has;
    ``kepler_iterations`` (static): Newton steps on Kepler's equation, enough for any
    eccentricity up to the model's (`ltsf_jax.physics.orbit.kepler_iterations`).
    ``bodies``: the masses and tethers of an asymmetric formation (`Bodies`), ``None``
    for equal ones (docs/model.md §9.2). ``graph``: the bodies and segments of tethers with
    mass (`ltsf_jax.physics.graph.Graph`, whose field is `ltsf_jax.physics.beads`), ``None``
    for massless tethers (§10). ``reel``: the tethers' rest lengths over time (§11);
    ``tension_law``: a reel on a tension servo, its lengths a state of the run (§11.4,
    `ltsf_jax.physics.reeled`); ``thrust``: the force program on the sub-satellites (§12);
    ``None`` for none of them. ``environment``: J2 and drag, with O's orbit a state of the run
    (§13, `ltsf_jax.physics.local_frame`); ``None``: the Kepler frame.
    """

    rho: Float[Array, ""]
    kappa: Float[Array, ""]
    kp: Float[Array, ""]
    kd: Float[Array, ""]
    situation: Situation = eqx.field(static=True)
    mother_held: bool = eqx.field(static=True)
    control: str = eqx.field(static=True)
    smoothing: float = eqx.field(static=True)
    eccentricity: Float[Array, ""] | float = 0.0
    mean_anomaly0: Float[Array, ""] | float = 0.0
    eccentric: bool = eqx.field(static=True, default=False)
    kepler_iterations: int = eqx.field(static=True, default=0)
    bodies: Bodies | None = None
    graph: Graph | None = None
    reel: Reel | None = None
    thrust: Thrust | None = None
    tension_law: TensionFeedback | None = None
    environment: Environment | None = None

    def __check_init__(self):
        check_choice("control", self.control, CONTROLS)
        check_non_negative("smoothing", self.smoothing)
        if self.reel is not None and (
            self.graph is not None or (self.bodies is None and not self.reel.shared)
        ):
            raise ValueError(
                "a reel needs massless tethers (reels on tethers with mass, beads, are not modelled), and a "
                "reel of two schedules the formation's bodies (make_model sets them)"
            )
        if self.tension_law is not None and (self.graph is not None or self.reel is not None):
            raise ValueError(
                "a tension law moves the rest lengths of massless tethers (beads are not modelled with it), "
                "in place of a reel schedule, not with one"
            )
        if self.thrust is not None and self.graph is not None:
            raise ValueError(
                "thrust acts on the sub-satellites of massless tethers (beads are not modelled with it)"
            )
        if self.environment is not None and (self.graph is not None or self.tension_law is not None):
            raise ValueError(
                "J2 and drag (docs/model.md §13) act on massless tethers without a tension law: beads and "
                "TensionLaw reels are not modelled with them (a ReelSchedule is)"
            )


def make_model(
    rho,
    kappa,
    situation,
    *,
    mother: str | None = None,
    control: str = "ideal",
    gains: tuple[float, float] = (100.0, 20.0),
    smoothing: float = 0.0,
    eccentricity: float = 0.0,
    true_anomaly0: float = 0.0,
    ratios: tuple | None = None,
    graph: Graph | None = None,
    reel: Reel | None = None,
    thrust: Thrust | None = None,
    tension_law: TensionFeedback | None = None,
    environment: Environment | None = None,
) -> Model:
    """Build a `Model`; ``mother=None`` takes the situation's default of docs/model.md §3.

    ``gains = (kp, kd)`` of the ``"pd"`` control, in units of ``Omega^2`` and ``Omega``
    (default: a 10 Omega, critically damped loop). ``eccentricity`` of O's orbit and its
    true anomaly at ``tau = 0``, rad (0: perigee; docs/model.md §9). ``ratios``:
    ``(m0/m1, m2/m1, L2/L1, EA2/EA1)`` of an asymmetric formation
    (`ltsf_jax.physics.params.FormationParams.ratios`; ``None``: equal bodies and tethers).
    ``graph``: tethers with mass (`ltsf_jax.physics.graph.bead_chain`; ``None``: massless).
    ``reel``: the tethers' rest lengths over time (`ltsf_jax.physics.reel.Reel`, §11; with one
    schedule per tether, equal bodies and tethers take the asymmetric form's arrays, ratios 1).
    ``thrust``: the force program on the sub-satellites (`ltsf_jax.physics.thrust.Thrust`, §12).
    ``tension_law``: a reel on a tension servo (`ltsf_jax.physics.tension_law.TensionFeedback`, §11.4).
    ``environment``: J2 and drag (`ltsf_jax.physics.environment.environment_of`, §13).
    """
    sit = get_situation(situation)
    mother = sit.default_mother if mother is None else check_choice("mother", mother, MOTHER_MODES)
    if len(gains) != 2:
        raise ValueError(f"gains must be a pair (kp, kd), got {gains!r}")
    kp, kd = (check_non_negative(name, g) for name, g in zip(("gains kp", "gains kd"), gains))
    e, nu0 = check_eccentricity(eccentricity), check_finite("true_anomaly0", true_anomaly0)
    f = lambda v: jnp.asarray(v, dtype=float)
    return Model(
        f(rho),
        f(kappa),
        f(kp),
        f(kd),
        sit,
        mother == "held",
        control,
        check_non_negative("smoothing", smoothing),
        f(e),
        mean_of_true(f(nu0), f(e)),
        e > 0.0,
        kepler_iterations(e) if e > 0.0 else 0,
        None if ratios is None and (reel is None or reel.shared) else Bodies.of(ratios or (1.0,) * 4),
        graph,
        reel,
        thrust,
        tension_law,
        environment,
    )


def frame_components(tau, r: Sequence, v: Sequence, model: Model) -> list:
    """Gravity and the frame's inertial accelerations of a point at ``r`` moving at ``v``
    (components, any equal shapes): all but the tethers and the control.

    Circular orbit (docs/model.md §1): ``tidal(r) + (2 z', 0, -2 x')``. Eccentric orbit
    (§9): the terms of the module docstring at O's place on its orbit at ``tau``.
    """
    x, _, z = r
    if not model.eccentric:
        acc = list(tidal_components(*r, rho=model.rho))
        acc[0], acc[2] = acc[0] + 2.0 * v[2], acc[2] - 2.0 * v[0]  # Coriolis (2 z', 0, -2 x'), P7
        return acc
    o = frame_motion(tau, model.eccentricity, model.mean_anomaly0, model.rho, model.kepler_iterations)
    t = tidal_components(*r, rho=o.r_O)
    c = o.nu_dot * o.nu_dot - o.k
    return [
        o.k * t[0] + c * x + o.nu_ddot * z + 2.0 * o.nu_dot * v[2],
        o.k * t[1],
        o.k * t[2] + c * z - o.nu_ddot * x - 2.0 * o.nu_dot * v[0],
    ]


def coriolis(v: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """``-2 Omega_vec x v`` with ``Omega_vec = (0, -1, 0)``: ``(2 z', 0, -2 x')`` (P7, circular orbit)."""
    return jnp.stack([2.0 * v[..., 2], jnp.zeros_like(v[..., 1]), -2.0 * v[..., 0]], axis=-1)


def full_components(y: Float[Array, "... 2 3 3"]) -> tuple:
    """The 18 components of a full state as a flat tuple, ``c[9 p + 3 b + k] = y[..., p, b, k]``.

    The structure-of-arrays layout of the batched loops: under ``vmap`` each component is
    one contiguous array over the lanes.
    """
    return tuple(y[..., p, b, k] for p in range(2) for b in range(3) for k in range(3))


def stack_full(c: tuple) -> Float[Array, "... 2 3 3"]:
    """Inverse of `full_components`."""
    rows = [jnp.stack(c[3 * i : 3 * i + 3], axis=-1) for i in range(6)]
    return jnp.stack([jnp.stack(rows[:3], axis=-2), jnp.stack(rows[3:], axis=-2)], axis=-3)


def full_field_components(tau, c: tuple, model: Model, rest: tuple | None = None, frame=None) -> tuple:
    """`full_vector_field` on the flat component tuple of `full_components` (docs/model.md §1, §3);
    ``rest``: the tethers' rest lengths (a tension law's state, §11.4) in place of the model's;
    ``frame``: ``(body, r, v) -> acceleration`` but for tethers and control, in place of
    `frame_components` (the local frame of an integrated orbit, §13)."""
    r = [c[3 * b : 3 * b + 3] for b in range(3)]
    v = [c[9 + 3 * b : 12 + 3 * b] for b in range(3)]
    if frame is None:
        acc = [frame_components(tau, r[b], v[b], model) for b in range(3)]
    else:
        acc = [list(frame(b, r[b], v[b])) for b in range(3)]
    bodies = model.bodies
    for b in (1, 2):  # tethers S0-S1, S0-S2 (P3, P4); unequal bodies and tethers: §9.2
        kappa_b, rest_b = tether_constants(model, b - 1, tau)
        rest_b = rest_b if rest is None else rest[b - 1]
        p = near = pull_components(r[b], r[0], kappa_b, model.smoothing, rest_b)
        if bodies is not None:  # each end accelerated by its own mass
            p, near = [u / bodies.mass[b] for u in p], [u / bodies.mass[0] for u in p]
        for k in range(3):
            acc[b][k] = acc[b][k] + p[k]
            acc[0][k] = acc[0][k] - near[k]
    if model.thrust is not None:  # on the sub-satellites only (§12)
        for b, push in zip((1, 2), thrust_components(tau, r, model.thrust, model.situation)):
            acc[b] = [a + u for a, u in zip(acc[b], push)]
    axis = model.situation.suppressed_axis
    if axis is not None and model.control != "none":
        for b in range(3):
            if model.control == "ideal":
                acc[b][axis] = jnp.zeros_like(acc[b][axis])
            else:
                acc[b][axis] = acc[b][axis] - model.kp * r[b][axis] - model.kd * v[b][axis]
    if model.mother_held:
        acc[0] = [jnp.zeros_like(a) for a in acc[0]]
    return tuple(x for b in range(3) for x in v[b]) + tuple(a for b in range(3) for a in acc[b])


def full_vector_field(tau, y: Float[Array, "2 3 3"], model: Model) -> Float[Array, "2 3 3"]:
    """Time derivative of the 18-state full model (docs/model.md §1, §3)."""
    return stack_full(full_field_components(tau, full_components(y), model))


def plane_to_3d(a, b, situation) -> Float[Array, "... 3"]:
    """``a e_a + b e_b`` as a 3-vector (shapes broadcast)."""
    a, b = jnp.broadcast_arrays(jnp.asarray(a, dtype=float), jnp.asarray(b, dtype=float))
    return jnp.stack(embed_in_plane(a, b, get_situation(situation)), axis=-1)


def embed_in_plane(a, b, situation) -> list:
    """``a e_a + b e_b`` as three components, ``a`` and ``b`` of one shape (every situation's
    basis vectors are signed unit axes)."""
    e_a, e_b = situation.e_a, situation.e_b
    return [a * e_a[k] if e_a[k] else (b * e_b[k] if e_b[k] else jnp.zeros_like(a)) for k in range(3)]


def component_along(vec, e) -> Array:
    """``vec . e`` for a signed unit axis ``e``."""
    k = next(k for k in range(3) if e[k])
    return vec[k] * e[k]


def line_field_components(tau, s: tuple, model: Model, tether: int = 0) -> tuple:
    """`line_vector_field` on the components ``(x, y, z, x', y', z')`` (any equal shapes) of
    the sub-satellite on tether ``tether`` (0: S0-S1, 1: S0-S2), the mother held at the
    origin."""
    r, v = s[:3], s[3:]
    acc = frame_components(tau, r, v, model)
    kappa_i, rest_i = tether_constants(model, tether, tau)
    pull = pull_components(r, None, kappa_i, model.smoothing, rest_i)
    if model.bodies is not None:
        pull = [u / model.bodies.mass[tether + 1] for u in pull]
    return (*v, *(a + p for a, p in zip(acc, pull)))


def line_vector_field(tau, s: Float[Array, 6], model: Model) -> Float[Array, 6]:
    """Time derivative of the line model ``s = (r1, r1')`` in the L0 unit (docs/model.md §5.1).

    S0 is held at the origin and S2 mirrors S1 (``r2 = -r1``), so the formation stays a
    straight line through S0, free to leave the situation's plane: the reduced model
    with its out-of-plane degree of freedom. No control acts; in situation 1 the orbit
    plane is invariant and the reduced model is this model's in-plane part.
    """
    return jnp.stack(line_field_components(tau, tuple(s[..., k] for k in range(6)), model), axis=-1)


def reduced_field_components(tau, xi: tuple, model: Model, tether: int = 0) -> tuple:
    """`reduced_vector_field` on the components ``(a, a', b, b')`` (any equal shapes) of the
    sub-satellite on tether ``tether`` (0: S0-S1, 1: S0-S2; they differ in an asymmetric
    formation, §9.2), the mother held at the origin: the line model's in-plane part."""
    sit = model.situation
    r, v = embed_in_plane(xi[0], xi[2], sit), embed_in_plane(xi[1], xi[3], sit)
    acc = line_field_components(tau, (*r, *v), model, tether)[3:]
    return xi[1], component_along(acc, sit.e_a), xi[3], component_along(acc, sit.e_b)


def reduced_vector_field(tau, xi: Float[Array, 4], model: Model) -> Float[Array, 4]:
    """Time derivative of the reduced model ``xi = (a, a', b, b')`` (docs/model.md §5, P29 corrected).

    S0 is fixed at the origin and the motion is held in the plane (ideal constraint), so
    the out-of-plane component of S1's acceleration is dropped; S2 mirrors S1.
    """
    return jnp.stack(reduced_field_components(tau, tuple(xi[..., k] for k in range(4)), model), axis=-1)


def reduced_to_full(xi: Float[Array, "... 4"], situation) -> Float[Array, "... 2 3 3"]:
    """Full-model state of a reduced state: S0 at rest at the origin, S2 = -S1."""
    r1 = plane_to_3d(xi[..., 0], xi[..., 2], situation)
    v1 = plane_to_3d(xi[..., 1], xi[..., 3], situation)
    return line_to_full(jnp.concatenate([r1, v1], axis=-1))


def reduced_to_line(xi: Float[Array, "... 4"], situation) -> Float[Array, "... 6"]:
    """Line-model state ``(r1, r1')`` of a reduced state (in the situation's plane)."""
    sit = get_situation(situation)
    return jnp.stack(
        embed_in_plane(xi[..., 0], xi[..., 2], sit) + embed_in_plane(xi[..., 1], xi[..., 3], sit), axis=-1
    )


def line_to_full(s: Float[Array, "... 6"]) -> Float[Array, "... 2 3 3"]:
    """Full-model state of a line-model state: S0 at rest at the origin, S2 = -S1."""
    r1, v1 = s[..., :3], s[..., 3:]
    zero = jnp.zeros_like(r1)
    return jnp.stack([jnp.stack([zero, r1, -r1], -2), jnp.stack([zero, v1, -v1], -2)], -3)


def in_plane(y: Float[Array, "... 2 3 3"], situation) -> Float[Array, "... 4"]:
    """``(a, a', b, b')`` of S1 relative to S0, from a full state."""
    basis = jnp.asarray(get_situation(situation).basis)
    rel = y[..., 1, :] - y[..., 0, :]  # (..., 2[pos, vel], 3)
    ab = rel @ basis.T  # (..., 2, 2) = [pos/vel, a/b]
    return jnp.stack([ab[..., 0, 0], ab[..., 1, 0], ab[..., 0, 1], ab[..., 1, 1]], axis=-1)


def angle_and_rate(xi: Float[Array, "... 4"]) -> tuple[Float[Array, ...], Float[Array, ...]]:
    """Angle ``alpha = atan2(a, b)`` (wrapped to (-pi, pi]) and spin rate ``alpha'`` (units Omega)."""
    return angle_rate_components(xi[..., 0], xi[..., 1], xi[..., 2], xi[..., 3])


def angle_rate_components(a, da, b, db, arctan2=jnp.arctan2):
    """`angle_and_rate` on the components ``(a, a', b, b')`` (``arctan2``: which one, e.g.
    `ltsf_jax.solvers.elementary.arctan2`, which vectorizes on a CPU)."""
    return arctan2(a, b), (b * da - a * db) / (a * a + b * b)
