"""The testbed plant: air-bearing simulators on an inertial table, thrusters applying the orbit
(docs/model.md §8).

Three simulators of mass ``m_g`` float on a flat table joined by real tethers
(``L_g0``, ``EA_g``). The table is an inertial lab frame; it carries the plane of the
chosen situation (table axes = the situation's ``(e_a, e_b)``, docs/model.md §3) and its
normal reaction removes the out-of-plane axis (the testbed's version of the ideal
suppression control). Everything else the orbit would do is applied by on-board
cold-gas nozzles (4 radial, 4 tangential; resultant through the centre, parallel to the
table), which produce the *equivalent* force (P8–P11)::

    m_g r_g'' = T_g (tethers, real) + F_thr,
    F_thr     = m_g [ g_g(r_g) + Omega_g^2 (x_g, 0, z_g - r_Og) + 2 Omega_g (z_g', 0, -x_g') ]_plane

with the testbed's equivalent Earth (``mu_g``, centre at ``(0, 0, r_Og)``) and rate
``Omega_g`` of `ltsf_jax.testbed.similarity.TestbedParams`; gravity plus centrifugal use
the cancellation-free `ltsf_jax.physics.gravity.tidal_acceleration`. With ideal
continuous thrust and constant mass this is exactly the rotating-frame orbital model in
the table's variables, so a similar testbed reproduces the orbit's dimensionless
trajectory (`simulate_testbed`; tested against `ltsf_jax.simulate`). The mother is free
(its own thrusters) in situation 1 and anchored to the table ("held") in situations 2
and 3 by default.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.validation import check_choice, check_finite, check_int, check_positive, check_spin
from ..physics.dynamics import MOTHER_MODES, coriolis, make_model
from ..physics.gravity import tidal_acceleration
from ..physics.initial import equilibrium_length, initial_full
from ..physics.orbit import require_circular
from ..physics.params import one_value
from ..physics.situations import Situation, get_situation
from ..solvers.integrate import Trajectory
from ..solvers.options import RunOptions
from ..solvers.record import merge_options, resolved_field, solve_config
from ..solvers.solve import SolveConfig, saved
from .similarity import TestbedParams


class TablePlant(eqx.Module):
    """Numbers of the testbed as arrays (one compile serves all), switches static.

    ``rest_length_m``, ``axial_stiffness_N``: one value, or one per tether (unequal
    simulators and tethers, docs/model.md §9.2); ``length_unit_m``: ``L_g0`` (of tether
    S0-S1)."""

    rest_length_m: Float[Array, "*tethers"]
    axial_stiffness_N: Float[Array, "*tethers"]
    orbit_rate_rad_s: Float[Array, ""]
    rho: Float[Array, ""]  # r_Og / L_g0
    basis: Float[Array, "2 3"]  # rows e_a, e_b of the situation
    mother_held: bool = eqx.field(static=True)
    length_unit_m: Float[Array, ""] | None = None


def table_plant(tb: TestbedParams, situation: Situation, held: bool) -> TablePlant:
    """The `TablePlant` of testbed ``tb`` in ``situation``'s plane; ``held``: mother anchored."""
    f = lambda v: jnp.asarray(v, dtype=float)
    unit = tb.formation.length_unit_m
    return TablePlant(
        f(tb.rest_length_m),
        f(tb.axial_stiffness_N),
        f(tb.orbit_rate_rad_s),
        f(tb.orbit_radius_m / unit),
        f(situation.basis),
        held,
        f(unit),
    )


def equivalent_acceleration(plant: TablePlant, r_m, v_m_s):
    """In-plane equivalent acceleration (P8–P11) at table positions/velocities ``(..., 2)``."""
    L, W = plant.length_unit_m, plant.orbit_rate_rad_s
    assert L is not None  # a plant of table_plant
    r3 = r_m @ plant.basis
    v3 = v_m_s @ plant.basis
    tidal = tidal_acceleration(r3 / L, plant.rho) * (W * W * L)
    return (tidal + W * coriolis(v3)) @ plant.basis.T


def tether_forces(plant: TablePlant, r_m):
    """Tension-only tether forces on S0, S1, S2 (P3, P4), N, from table positions (3, 2)."""
    sep = r_m[1:] - r_m[:1]  # (2, 2): S0->S1, S0->S2
    d = jnp.sqrt(jnp.sum(sep * sep, axis=-1))
    tension = plant.axial_stiffness_N * jnp.maximum(d / plant.rest_length_m - 1.0, 0.0)
    pull = -(tension / d)[:, None] * sep  # on S1, S2
    return jnp.concatenate([-jnp.sum(pull, axis=0, keepdims=True), pull], axis=0)


def per_body(mass_kg):
    """A mass as the loop's forces ``(3, 2)`` divide by it: one value, or ``(3, 1)`` per body."""
    return jnp.reshape(mass_kg, (-1, 1)) if jnp.ndim(mass_kg) else mass_kg


def table_acceleration(plant: TablePlant, r_m, thrust_N, mass_kg):
    acc = (tether_forces(plant, r_m) + thrust_N) / per_body(mass_kg)
    if plant.mother_held:
        acc = acc.at[0].set(0.0)
    return acc


def equivalent_force_N(
    testbed: TestbedParams,
    situation,
    positions_m: Float[Array, "*n 3 2"],
    velocities_m_s: Float[Array, "*n 3 2"],
    mass_kg: float | None = None,
) -> Float[Array, "*n 3 2"]:
    """Thruster force each simulator must produce to emulate the orbit (P8–P11), N.

    ``positions_m``, ``velocities_m_s``: table coordinates ``(a, b)`` of S0, S1, S2 in the
    situation's plane, relative to the emulated orbital frame's origin. ``mass_kg``
    defaults to the nominal ``testbed.mass_kg``.
    """
    sit = get_situation(situation)
    plant = table_plant(testbed, sit, False)
    m = jnp.asarray(testbed.mass_kg if mass_kg is None else mass_kg, float)
    return per_body(m) * equivalent_acceleration(
        plant, jnp.asarray(positions_m, float), jnp.asarray(velocities_m_s, float)
    )


def _continuous_field(t, y, args):
    plant, m_nominal, m0, m_rate = args
    r, v = y[0], y[1]
    thrust = per_body(m_nominal) * equivalent_acceleration(plant, r, v)
    return jnp.stack([v, table_acceleration(plant, r, thrust, m0 + m_rate * t)])


def initial_table_state(
    testbed: TestbedParams,
    situation,
    theta0: float,
    omega_ratio: float,
    prestretch: bool = False,
    held: bool = False,
) -> Float[Array, "2 3 2"]:
    """Table state ``[pos/vel, S0/S1/S2, a/b]`` of docs/model.md §4 in testbed SI units.

    S0 at rest at the origin, S1 at ``d0 (sin theta0, cos theta0)``, moving at
    ``omega_g0 d0 (cos theta0, -sin theta0)`` with ``omega_g0 = omega_ratio Omega_g``;
    S2 = -S1. ``d0 = L_g0`` (unstretched, as a release on the table) or, with
    ``prestretch``, the static equilibrium length of `ltsf_jax.physics.initial.equilibrium_length`.
    Unequal simulators and tethers: the start of `ltsf_jax.physics.initial.initial_full`
    (each tether at its own length, the free mother's centre of mass at O, §9.2) in
    testbed units.
    """
    sit = get_situation(situation)
    ratios = testbed.formation.ratios
    if ratios is not None:
        model = make_model(
            testbed.formation.rho,
            testbed.formation.kappa,
            sit,
            mother="held" if held else "free",
            ratios=ratios,
        )
        y = (
            initial_full(model, theta0, omega_ratio, prestretch) @ jnp.asarray(sit.basis).T
        )  # (2, 3, 2) in L_g0, Omega_g L_g0
        L = testbed.formation.length_unit_m
        return y * jnp.asarray([L, L * testbed.orbit_rate_rad_s])[:, None, None]
    d0 = 1.0
    if prestretch:
        model = make_model(testbed.formation.rho, testbed.formation.kappa, sit)
        d0 = equilibrium_length(model, theta0, omega_ratio)
    L, w = (
        one_value(testbed.rest_length_m, "rest_length_m") * d0,
        omega_ratio * testbed.orbit_rate_rad_s,
    )  # equal tethers here
    s, c = jnp.sin(jnp.asarray(theta0, float)), jnp.cos(jnp.asarray(theta0, float))
    r1 = L * jnp.stack([s, c])
    v1 = w * L * jnp.stack([c, -s])
    z = jnp.zeros(2)
    return jnp.stack([jnp.stack([z, r1, -r1]), jnp.stack([z, v1, -v1])])


def mother_held(situation: Situation, mother) -> bool:
    """Whether the mother is anchored: ``mother`` (``"free"``, ``"held"``) or the situation's default."""
    return (
        situation.default_mother if mother is None else check_choice("mother", mother, MOTHER_MODES)
    ) == "held"


@eqx.filter_jit
def _solve_continuous(plant, y0, t1, n_save, m_nominal, m0, m_rate, config: SolveConfig):
    saveat = diffrax.SaveAt(ts=jnp.linspace(0.0, t1, n_save))
    return config.diffeqsolve(
        _continuous_field, y0, 0.0, t1, args=(plant, m_nominal, m0, m_rate), saveat=saveat
    )


DEFAULTS = dict(solver="tsit5", rtol=1e-10)
"""`simulate_testbed`'s defaults for the `RunOptions` fields left ``None`` (``atol``: see there)."""


def simulate_testbed(
    testbed: TestbedParams,
    situation,
    theta0: float,
    omega_ratio: float,
    options: RunOptions | None = None,
    *,
    n_save: int | None = None,
    mass_start_kg: float | None = None,
    mass_end_kg: float | None = None,
    **settings,
) -> Trajectory:
    """The testbed with ideal continuous thrusters, integrated in testbed SI (adaptive Tsit5).

    Thrust is the exact equivalent force (P8–P11) of the true state computed with the
    nominal mass ``testbed.mass_kg``; the true mass goes linearly from ``mass_start_kg``
    to ``mass_end_kg`` over the run (both default to the nominal mass: exact similarity).
    Returns a `Trajectory` in testbed SI with positions in the orbital-frame axes of the
    situation (table axes embedded, out-of-plane coordinate 0), ``orbit_rate_rad_s =
    Omega_g`` and ``rest_length_m = L_g0``; map it with `TestbedParams.trajectory_to_orbit`.

    ``options`` (`RunOptions`) and ``**settings``, as for every run: the horizon
    (``orbits``, of ``2 pi/Omega_g`` each; the paper's table holds about 1.2), ``mother``
    (default: the situation's), ``prestretch`` (the static equilibrium length of
    docs/model.md §4, which avoids the slack bounces whose switching makes adaptive solves
    converge slowly), the solver (default Tsit5 at ``rtol`` 1e-10 on the table state in
    SI), ``atol`` (default ``rtol * L_g0 * min(1, Omega_g)``, metres and m/s mixed) and
    the step budget (default ``16384`` steps per orbit begun, plus 4096). The plant
    emulates the ideal suppression by the table's reaction: ``control``, ``gains`` and
    ``smoothing`` are not its settings.
    """
    require_circular(testbed.formation, "simulate_testbed", "its plant emulates a circular orbit")
    options = merge_options(options, settings, **DEFAULTS)
    if (
        (options.control, options.smoothing, options.model) != ("ideal", 0.0, None)
        or options.reel
        or options.thrust
    ):
        raise ValueError(
            "simulate_testbed's plant is the table (its reaction is the ideal suppression, its tethers the "
            "exact law at a constant length, its thrust the rig's): control, smoothing, model, reel and "
            f"thrust are not its settings, got control={options.control!r}, smoothing={options.smoothing!r}, "
            f"model={options.model!r}, reel={options.reel!r}, thrust={options.thrust!r}"
        )
    if (options.tilt0_rad, options.tilt_rate0) != (0.0, 0.0):
        raise ValueError(
            "simulate_testbed's formation floats on a flat table: it cannot start out of the plane "
            "(tilt0_rad, tilt_rate0 must be 0)"
        )
    sit = get_situation(situation)
    theta0, omega_ratio = check_finite("theta0", theta0), check_spin("omega_ratio", omega_ratio)
    orbits, held = options.orbits, options.mother_for(sit) == "held"
    m = testbed.mass_kg
    if isinstance(m, tuple) and (mass_start_kg is not None or mass_end_kg is not None):
        raise ValueError(
            "mass_start_kg and mass_end_kg drift the mass of equal simulators; a testbed of unequal "
            "simulators (one mass_kg per body) runs at its nominal masses: leave them None"
        )
    m0 = m if mass_start_kg is None else mass_start_kg
    m1 = m if mass_end_kg is None else mass_end_kg
    if not isinstance(m, tuple):
        check_positive("mass_start_kg", m0)
        check_positive("mass_end_kg", m1)
    n_save = int(400 * orbits) + 1 if n_save is None else check_int("n_save", n_save, 2)
    t1 = orbits * testbed.orbital_period_s
    options = options.with_defaults(
        atol=resolved_field(options.rtol, "rtol")
        * testbed.formation.length_unit_m
        * min(1.0, testbed.orbit_rate_rad_s),
        max_steps=int(16384 * math.ceil(orbits)) + 4096,
    ).replace(mother="held" if held else "free")
    plant = table_plant(testbed, sit, held)
    y0 = initial_table_state(testbed, sit, theta0, omega_ratio, options.prestretch, held)
    f = lambda v: jnp.asarray(v, dtype=float)
    sol = _solve_continuous(
        plant, y0, f(t1), n_save, f(m), f(m0), (f(m1) - f(m0)) / t1, solve_config(options)
    )
    ts, ys = saved(sol)
    return Trajectory(
        t_s=ts,
        positions_m=ys[:, 0] @ plant.basis,
        velocities_m_s=ys[:, 1] @ plant.basis,
        result=sol.result,
        success=(sol.result == diffrax.RESULTS.successful) & jnp.all(jnp.isfinite(ys)),
        num_steps=sol.stats["num_accepted_steps"],
        orbit_rate_rad_s=testbed.orbit_rate_rad_s,
        length_unit_m=testbed.formation.length_unit_m,
        situation=sit,
        rest_length_m=jnp.full((ts.shape[0], 2), testbed.formation.length_unit_m),
        model="testbed",
        options=options,
    )
