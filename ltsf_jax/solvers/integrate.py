"""Single-trajectory simulation on `diffrax.diffeqsolve` (float64), SI in and out.

`simulate` takes SI parameters and ``(theta0, omega_ratio)``; `simulate_dimensionless`
takes the groups of docs/model.md §2. Both integrate in the internal L0 unit
(`ltsf_jax.physics.dynamics`) and never raise from inside JAX: a failed solve (max steps,
non-finite state) comes back with ``success = False`` and its ``result`` code.

The tension switch (``d = L0``) makes the vector field's derivative jump, so an adaptive
step that straddles it loses order; ``smoothing > 0`` replaces the kink by a softplus of
that width (`ltsf_jax.physics.tether.positive_part`).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ..core.resources import available_memory_bytes, format_bytes
from ..core.validation import check_finite, check_int, check_spin
from ..physics.beads import formation_start, graph_jacobi, graph_vector_field
from ..physics.dynamics import (
    Model,
    angle_and_rate,
    full_components,
    full_vector_field,
    in_plane,
    make_model,
    reduced_to_full,
    reduced_vector_field,
)
from ..physics.initial import normal_axis
from ..physics.jacobi import jacobi_integral
from ..physics.local_frame import orbiting_vector_field
from ..physics.orbit import mean_of_true, true_anomaly
from ..physics.params import DimensionlessGroups, FormationParams
from ..physics.reel import ReelSchedule
from ..physics.reeled import reel_law_rates, reeled_vector_field
from ..physics.situations import Situation
from ..physics.thrust import ThrustSchedule, push_components
from .assembly import run_model
from .options import RunOptions
from .record import RunRecord, resolve_diffrax, resolved_field
from .solve import SolveConfig, saved

SAVES_PER_ORBIT = 400
BYTES_PER_BODY_SAMPLE = 4 * 7 * 8
"""Bytes of one body's saved sample, about: its 6 states and a share of the time, in the solve
and three copies."""
DEFAULTS = dict(model="full", solver="tsit5", rtol=1e-8, atol=1e-9)
"""The diffrax path's defaults for the `RunOptions` fields left ``None``."""


class Trajectory(eqx.Module):
    """A simulated trajectory in SI.

    **Fields:** ``t_s`` (n,) times in s; ``positions_m`` (n, bodies, 3) and
    ``velocities_m_s`` (n, bodies, 3), indexed [time, body, x/y/z of the orbital frame],
    the bodies S0, S1, S2, then the beads of each tether from S0 outward (docs/model.md
    §10; 3 bodies for massless tethers); ``masses_kg`` each body's mass; ``segments`` the
    tethers' segments as ``(near body, far body, rest length m, EA N)``; ``result`` the
    diffrax result code; ``success`` (bool) true when the solve finished and every state is
    finite; ``num_steps`` accepted steps; ``orbit_rate_rad_s``,
    ``length_unit_m`` the units used (``L0``, `FormationParams.length_unit_m`);
    ``rest_length_m`` (n, 2) each tether's rest length over time, m, and ``reel_rate_m_s``
    (n, 2) its rate, m/s (a reel, docs/model.md §11; constant and 0 without one);
    ``thrust_N`` (n, 2, 3) the thrust on S1 and S2 in the orbital frame, N (docs/model.md §12;
    0 without thrust); ``orbit_position_m``, ``orbit_velocity_m_s`` (n, 3): O's inertial state
    under J2 or drag (§13, the Earth's axis along z; ``None`` on a Kepler orbit);
    ``situation``; ``model`` ("full" or "reduced": a reduced run fills S0 = 0 and S2 = -S1);
    ``eccentricity`` and ``true_anomaly0_rad``: O's orbit and where on it the run started
    (docs/model.md §9); ``options``: the run's `RunOptions`, every setting resolved
    (`ltsf_jax.solvers.record.RunRecord`).
    """

    t_s: Float[Array, " n"]
    positions_m: Float[Array, "n bodies 3"]
    velocities_m_s: Float[Array, "n bodies 3"]
    result: diffrax.RESULTS
    success: Bool[Array, ""]
    num_steps: Array
    orbit_rate_rad_s: float = eqx.field(static=True)
    length_unit_m: float = eqx.field(static=True)
    situation: Situation = eqx.field(static=True)
    model: str = eqx.field(static=True)
    eccentricity: float = eqx.field(static=True, default=0.0)
    true_anomaly0_rad: float = eqx.field(static=True, default=0.0)
    options: RunOptions | None = eqx.field(static=True, default=None)
    masses_kg: tuple[float, ...] = eqx.field(static=True, default=())
    segments: tuple[tuple[int, int, float, float], ...] = eqx.field(static=True, default=())
    rest_length_m: Float[Array, "n 2"] | None = None
    reel_rate_m_s: Float[Array, "n 2"] | None = None
    thrust_N: Float[Array, "n 2 3"] | None = None
    orbit_position_m: Float[Array, "n 3"] | None = None
    orbit_velocity_m_s: Float[Array, "n 3"] | None = None

    @property
    def true_anomaly(self) -> Float[Array, " n"]:
        """O's true anomaly ``nu`` at each sample, unwrapped (rad): ``nu0 + Omega t`` on a
        circular orbit, through Kepler's equation on an eccentric one (docs/model.md §9)."""
        if self.eccentricity == 0.0:
            return self.true_anomaly0_rad + self.t_s * self.orbit_rate_rad_s
        M = mean_of_true(self.true_anomaly0_rad, self.eccentricity) + self.t_s * self.orbit_rate_rad_s
        nu = true_anomaly(M, self.eccentricity)
        return nu + 2.0 * math.pi * jnp.round((M - nu) / (2.0 * math.pi))

    @property
    def tether_distances_m(self) -> Float[Array, "n 2"]:
        """``(d01, d02)``: distances S0–S1 and S0–S2, m."""
        return jnp.linalg.norm(self.separations_m, axis=-1)

    @property
    def separations_m(self) -> Float[Array, "n 2 3"]:
        """S1 and S2 relative to S0, m (orbital frame)."""
        return self.positions_m[:, 1:3, :] - self.positions_m[:, :1, :]

    @property
    def tether_segments(self) -> tuple[tuple[int, int, float, float], ...]:
        """`segments`; for a trajectory made without them (the testbed's), the two tethers
        S0–S1, S0–S2 of ``length_unit_m``, their ``EA`` unknown (NaN)."""
        return self.segments or tuple((0, i + 1, self.length_unit_m, math.nan) for i in range(2))

    @property
    def segment_strains(self) -> Float[Array, "n segments"]:
        """Each segment's strain ``d/l - 1`` over time (`tether_segments`; with a reel, the
        rest lengths of each sample, `rest_length_m`); negative when slack."""
        near, far, rest = (jnp.asarray(c) for c in list(zip(*self.tether_segments))[:3])
        if self.rest_length_m is not None and len(self.tether_segments) == 2:
            rest = self.rest_length_m
        return (
            jnp.linalg.norm(self.positions_m[:, far, :] - self.positions_m[:, near, :], axis=-1) / rest - 1.0
        )

    @property
    def reel_power_W(self) -> Float[Array, "n 2"]:
        """The power each tether's reel takes from the formation, W: ``EA (eps + eps^2/2) L'``
        with the strain ``eps`` (0 when slack) and the reel's rate ``L'`` (docs/model.md §11);
        0 without a reel."""
        if self.reel_rate_m_s is None:
            raise ValueError(
                "this trajectory records no reel rate (reel_rate_m_s): simulate it with simulate"
            )
        eps = jnp.maximum(self.segment_strains, 0.0)
        ea = jnp.asarray([s[3] for s in self.tether_segments])
        return ea * (eps + 0.5 * eps * eps) * self.reel_rate_m_s

    @property
    def thrust_power_W(self) -> Float[Array, "n 2"]:
        """The power of the thrust on S1 and S2, W: ``F_i . v_i`` with the velocities in the
        rotating frame (docs/model.md §12); 0 without thrust."""
        if self.thrust_N is None:
            raise ValueError("this trajectory records no thrust (thrust_N): simulate it with simulate")
        return jnp.sum(self.thrust_N * self.velocities_m_s[:, 1:3], axis=-1)

    @property
    def segment_tensions_N(self) -> Float[Array, "n segments"]:
        """Each segment's tension ``EA max(d/l - 1, 0)`` over time, N (`segments`)."""
        return jnp.asarray([s[3] for s in self.tether_segments]) * jnp.maximum(self.segment_strains, 0.0)

    @property
    def tilt_rad(self) -> Float[Array, "n 2"]:
        """Out-of-plane angle of each tether S0-S1, S0-S2 (rad): ``asin(sep . n / |sep|)``
        with ``n`` the situation's plane normal (`ltsf_jax.physics.initial.normal_axis`;
        docs/model.md §4)."""
        rel = self.separations_m
        n = jnp.asarray(normal_axis(self.situation))
        return jnp.arcsin(jnp.clip(rel @ n / jnp.linalg.norm(rel, axis=-1), -1.0, 1.0))

    def _xi(self):
        y = jnp.stack([self.positions_m, self.velocities_m_s / self.orbit_rate_rad_s], axis=1)
        return in_plane(y, self.situation)

    @property
    def angle_rad(self) -> Float[Array, " n"]:
        """Unwrapped angle ``alpha`` of S1 about S0 in the situation's plane (docs/model.md §3), rad."""
        return jnp.unwrap(angle_and_rate(self._xi())[0])

    @property
    def spin_ratio(self) -> Float[Array, " n"]:
        """``omega/Omega = alpha'/Omega`` of S1 about S0."""
        return angle_and_rate(self._xi())[1]

    def jacobi_m2_s2(self, params: FormationParams) -> Float[Array, " n"]:
        """Jacobi integral per unit mass (docs/model.md §6), m^2/s^2; NaN on an eccentric
        orbit, which has none (§9), and under J2 or drag (§13.4). With a reel it changes by the
        reel's work: ``m1 dJ/dt`` is minus the total `reel_power_W` (§11); with thrust, plus the
        total `thrust_power_W` (§12)."""
        if self.orbit_position_m is not None:  # J2 and drag: none is conserved (§13.4)
            return jnp.full(self.t_s.shape, jnp.nan)
        L0, W = params.length_unit_m, params.orbit_rate_rad_s
        y = jnp.stack([self.positions_m / L0, self.velocities_m_s / (L0 * W)], axis=1)
        if self.options is not None and self.options.beads:  # tethers with mass (§10)
            return graph_jacobi(y, run_model(params, self.situation, self.options)) * (W * L0) ** 2
        if self.options is not None and self.options.reel is not None:  # the lengths of each sample (§11)
            assert self.rest_length_m is not None, "a reeled trajectory records its rest lengths"
            model = run_model(params, self.situation, self.options)
            rest = (self.rest_length_m[:, 0] / L0, self.rest_length_m[:, 1] / L0)
            return jacobi_integral(y, model, rest=rest) * (W * L0) ** 2
        model = make_model(
            params.rho, params.kappa, self.situation, eccentricity=params.eccentricity, ratios=params.ratios
        )
        return jacobi_integral(y, model) * (W * L0) ** 2


@eqx.filter_jit
def solve(
    model: Model,
    y0: Array,
    tau1: Array,
    n_save: int,
    config: SolveConfig,
    *,
    reduced: bool,
    adjoint: diffrax.AbstractAdjoint | None = None,
) -> diffrax.Solution:
    """Integrate from ``tau = 0`` to ``tau1`` (internal units), saving ``n_save`` even samples.

    ``adjoint=diffrax.ForwardMode()`` for ``jax.jvp``/``jacfwd`` through the solve. Under a
    tension law (docs/model.md §11.4) the state is ``(y, L)``, the tethers' rest lengths ``L``
    starting at the law's.
    """
    state = y0
    if reduced:
        field = reduced_vector_field
    elif model.tension_law is not None:
        field, state = reeled_vector_field, (y0, jnp.stack([model.tension_law.start] * 2))
    elif model.environment is not None:
        field, state = orbiting_vector_field, (y0, model.environment.orbit0)
    else:
        field = full_vector_field if model.graph is None else graph_vector_field
    saveat = diffrax.SaveAt(ts=jnp.linspace(0.0, tau1, n_save))
    thrust = model.thrust  # steps land on the kinks and switches of a linear or held program (§12)
    jumps = None if thrust is None or thrust.interpolation == "pchip" else thrust.tau
    return config.diffeqsolve(
        field, state, 0.0, tau1, args=model, saveat=saveat, adjoint=adjoint, jump_ts=jumps
    )


def _run(record: RunRecord, theta0, omega_ratio, n_save):
    """Validate the start, solve in the L0 unit and return ``(solution, full states, extra)``:
    the rest lengths (n, 2) in units of ``L0`` under a tension law (§11.4), O's inertial states
    (n, 2, 3) under J2 or drag (§13), else ``None``."""
    theta0 = check_finite("theta0", theta0)
    omega_ratio = check_spin("omega_ratio", omega_ratio)
    n_save = (
        int(SAVES_PER_ORBIT * record.options.orbits) + 1 if n_save is None else check_int("n_save", n_save, 2)
    )
    bodies = 3 if record.model.graph is None else record.model.graph.bodies
    need, available = n_save * bodies * BYTES_PER_BODY_SAMPLE, available_memory_bytes()
    if available is not None and need > 0.5 * available:
        raise ValueError(
            f"n_save = {n_save} samples need ~{format_bytes(need)} of memory, more than half the "
            f"{format_bytes(available)} available; save fewer (n_save) or simulate a shorter horizon"
        )
    y0 = formation_start(record.model, theta0, omega_ratio, record.start, record.reduced)
    assert record.solve is not None  # a record of resolve_diffrax
    sol = solve(record.model, y0, jnp.asarray(record.tau1), n_save, record.solve, reduced=record.reduced)
    _, ys = saved(sol)
    extra = None
    if record.model.tension_law is not None or record.model.environment is not None:
        ys, extra = ys
    ys = reduced_to_full(ys, record.situation) if record.reduced else ys
    return sol, ys, extra


def _success(sol, ys):
    return (sol.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(ys))


def simulate(
    params: FormationParams,
    situation,
    theta0: float,
    omega_ratio: float,
    options: RunOptions | None = None,
    *,
    n_save: int | None = None,
    **settings,
) -> Trajectory:
    """Simulate one formation from ``(theta0, omega_ratio)`` (docs/model.md §3–§5), SI out.

    **Arguments:**
    - ``params``: `FormationParams` (SI).
    - ``situation``: 1, 2 or 3 (docs/model.md §3).
    - ``theta0``: initial angle ``alpha0`` of S1 in the situation's plane, rad.
    - ``omega_ratio``: initial spin rate ``omega0/Omega`` (dimensionless).
    - ``options``: `RunOptions` (horizon, mother, control, start, model, solver and
      tolerances); ``**settings``: any of its fields as keywords, overriding it. Defaults
      here: the full model, Tsit5 at rtol 1e-8, atol 1e-9 (on the state in units of
      ``L0`` and ``Omega L0``), a budget of `default_max_steps`.
    - ``n_save``: evenly spaced samples (default 400 per orbit, endpoints included).
    """
    record = resolve_diffrax(
        params, situation, options, settings, defaults=DEFAULTS, time_varying=True, environment=True
    )
    sol, ys, extra = _run(record, theta0, omega_ratio, n_save)
    lengths = extra if record.model.tension_law is not None else None
    orbit = extra if record.model.environment is not None else None
    L0, W = params.length_unit_m, params.orbit_rate_rad_s
    t_s = saved(sol)[0] / W
    reel = record.options.reel
    if lengths is not None:  # a tension law's lengths, states of the run, and their rates (§11.4)
        rates = reel_law_rates(full_components(ys), (lengths[:, 0], lengths[:, 1]), record.model)
        rest, rate = lengths * L0, jnp.stack(rates, axis=-1) * (L0 * W)
    elif not isinstance(reel, ReelSchedule):
        rest = jnp.broadcast_to(jnp.asarray(params.rest_lengths_m, dtype=float), (t_s.shape[0], 2))
        rate = jnp.zeros_like(rest)
    else:
        rest, rate = (jnp.asarray(a) for a in reel.evaluate(t_s))
    return Trajectory(
        t_s=t_s,
        positions_m=ys[:, 0] * L0,
        velocities_m_s=ys[:, 1] * (L0 * W),
        result=sol.result,
        success=_success(sol, ys),
        num_steps=sol.stats["num_accepted_steps"],
        orbit_rate_rad_s=W,
        length_unit_m=L0,
        situation=record.situation,
        model=resolved_field(record.options.model, "model"),
        eccentricity=params.eccentricity,
        true_anomaly0_rad=record.options.true_anomaly0_rad,
        options=record.options,
        rest_length_m=rest,
        reel_rate_m_s=rate,
        thrust_N=thrust_vectors(record.options.thrust, ys[:, 0], t_s, record.situation),
        orbit_position_m=None if orbit is None else orbit[:, 0] * L0,
        orbit_velocity_m_s=None if orbit is None else orbit[:, 1] * (L0 * W),
        **body_graph(params, record.model),
    )


def thrust_vectors(schedule: ThrustSchedule | None, r, t_s, situation) -> Array:
    """``(n, 2, 3)``: the thrust on S1 and S2 in the orbital frame, N, at times ``t_s`` with the
    bodies at ``r`` (n, bodies, 3; any unit); zeros without a program (docs/model.md §12)."""
    if schedule is None:
        return jnp.zeros((r.shape[0], 2, 3))
    force = jnp.asarray(schedule.evaluate(t_s))  # (n, 2, 2): radial, tangential
    pushes = push_components(force, [[r[:, b, k] for k in range(3)] for b in range(3)], situation)
    return jnp.stack([jnp.stack(p, axis=-1) for p in pushes], axis=1)


def body_graph(params: FormationParams, model: Model) -> dict:
    """A `Trajectory`'s ``masses_kg`` and ``segments`` (SI) of ``model``'s bodies and tethers."""
    m1, (L1, _), (EA1, _) = params.masses_kg[1], params.rest_lengths_m, params.axial_stiffnesses_N
    g = model.graph
    if g is None:
        segments = tuple(
            (0, i + 1, params.rest_lengths_m[i], params.axial_stiffnesses_N[i]) for i in range(2)
        )
        return dict(masses_kg=params.masses_kg, segments=segments)
    rest, ea = (L1 * float(v) for v in g.rest), (EA1 * float(v) for v in g.stiffness)
    return dict(
        masses_kg=tuple(m1 * float(m) for m in g.mass),
        segments=tuple(zip(g.near, g.far, rest, ea)),
    )


class DimensionlessTrajectory(eqx.Module):
    """A trajectory in the units of docs/model.md §2: time ``tau = Omega t``, lengths over ``l_r``.

    ``positions`` and ``velocities`` (n, 3, 3) as in `Trajectory` (velocities in units of
    ``Omega l_r``).
    """

    tau: Float[Array, " n"]
    positions: Float[Array, "n 3 3"]
    velocities: Float[Array, "n 3 3"]
    result: diffrax.RESULTS
    success: Bool[Array, ""]


def simulate_dimensionless(
    groups: DimensionlessGroups,
    situation,
    theta0: float,
    omega_ratio: float,
    options: RunOptions | None = None,
    *,
    n_save: int | None = None,
    **settings,
) -> DimensionlessTrajectory:
    """`simulate` in the dimensionless form of docs/model.md §2 (P12–P14); same arguments."""
    record = resolve_diffrax(groups, situation, options, settings, defaults=DEFAULTS)
    sol, ys, _ = _run(record, theta0, omega_ratio, n_save)
    return DimensionlessTrajectory(
        tau=saved(sol)[0],
        positions=ys[:, 0] * groups.L0_bar,
        velocities=ys[:, 1] * groups.L0_bar,
        result=sol.result,
        success=_success(sol, ys),
    )
