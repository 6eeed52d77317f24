"""Spin-up by thrust, designed by gradient (docs/model.md §12.1).

The scenario (situation 1, the paper's gravity-gradient case, mother free by default): the
formation swings like a pendulum at full length, from a batch of perturbed starts
``(theta0, omega0/Omega)``, each at its static stretch (``prestretch``), and tangential
thrust of at most ``F_max`` on both sub-satellites (`ltsf_jax.physics.thrust`) should carry
it into a steady spin at ``omega/Omega = target`` in minimum time, the tethers taut
throughout. The spin is judged by the rigid line's invariant ``w``
(`ltsf_jax.analyses.design`); once the thrust stops, ``w`` holds (up to the tethers' stretch and
the Coriolis coupling of a free mother). A thrust below the gravity gradient's largest torque
(``F_max < (3/2) m Omega^2 L0``) cannot turn the line over at once: it must pump the swing.

A program is ``F_t(t) = F_max tanh(z_k)`` at ``knots + 1`` knots evenly spaced over its
duration ``T``, PCHIP between them (so ``|F_t| <= F_max``), the same on S1 and S2 (a pure
torque); ``log T`` and the ``z_k`` are the design variables. The loss, averaged over the
starts, is

    T / (2 pi) + w_spin ((w(T) - target)/target)^2 + w_slack mean(max(-eps, 0)^2)

(``eps`` each tether's strain at the saved samples). `design_spin_up` minimises it with
``optax.adam`` through the differentiable diffrax solve (reverse mode);
`spin_up_figures` measures any program (the designed one, `pumping_schedule`'s bang-bang
baseline, their PWPF pulses) by the plain `ltsf_jax.simulate`.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..core.validation import check_finite, check_int, check_non_negative, check_positive
from ..physics.beads import formation_start
from ..physics.params import FormationParams
from ..physics.thrust import Thrust, ThrustSchedule
from ..solvers.integrate import simulate, solve
from ..solvers.record import RunRecord, resolve_diffrax
from .design import (
    DESIGN_SETTINGS,
    SEPARATRIX,
    DesignedProgram,
    batch_over,
    check_starts,
    coast_runs,
    equivalent_spin,
    final_spin,
    minimise,
    slack_penalty,
)


class SpinUpGoal(eqx.Module):
    """The spin-up to design (module docstring).

    **Fields:** ``target_spin``: ``omega/Omega`` of the spin wanted, beyond the separatrix
    (``|target| > sqrt(3)``; ``< 0`` turns the way the orbit does); ``max_force_N``: the
    thrusters' bound, N; ``knots``: intervals of the program (>= 2); ``starts``: the batch of
    perturbed ``(theta0, omega0/Omega)``; ``weight_spin``, ``weight_slack``: the loss's weights;
    ``coast_orbits``: orbits after the program over which `spin_up_figures` judges the spin;
    ``mother``: ``"free"`` or ``"held"``.
    """

    target_spin: float = -3.0
    max_force_N: float = 200.0
    knots: int = 8
    starts: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.2, 0.3), (-0.2, -0.3))
    weight_spin: float = 20.0
    weight_slack: float = 1e7
    coast_orbits: float = 0.5
    mother: str = "free"

    def __check_init__(self):
        target = check_finite("target_spin", self.target_spin)
        if abs(target) <= SEPARATRIX:
            raise ValueError(
                "target_spin must be a spin beyond the separatrix, |omega/Omega| > sqrt(3) = "
                f"{SEPARATRIX:.4f} (docs/model.md §7.1), got {self.target_spin!r}"
            )
        check_positive("max_force_N", self.max_force_N)
        check_int("knots", self.knots, 2)
        check_starts(self.starts)
        check_non_negative("weight_spin", self.weight_spin)
        check_non_negative("weight_slack", self.weight_slack)
        check_positive("coast_orbits", self.coast_orbits)
        if self.mother not in ("free", "held"):
            raise ValueError(f"mother must be one of 'free', 'held', got {self.mother!r}")


def unit_forces_N(params: FormationParams) -> np.ndarray:
    """``m_i Omega^2 L0`` of S1 and S2, N: the forces that accelerate each by the model's unit."""
    return np.asarray(params.masses_kg[1:3], dtype=float) * params.orbit_rate_rad_s**2 * params.length_unit_m


def program(design: Float[Array, " n"], goal: SpinUpGoal, units_N) -> tuple[Thrust, Array]:
    """``(thrust, T)`` of a design vector ``(log T, z_0 .. z_knots)`` (module docstring), in the
    model's units: ``T`` in ``tau``, the force ``F_max tanh(z_k)`` on each sub-satellite over its
    ``units_N`` (`unit_forces_N`)."""
    T = jnp.exp(design[0])
    force = goal.max_force_N * jnp.tanh(design[1:])
    per_body = [jnp.stack([jnp.zeros_like(force), force / u], axis=-1) for u in units_N]
    return Thrust.of(T * jnp.linspace(0.0, 1.0, goal.knots + 1), jnp.stack(per_body, axis=1)), T


def initial_design(goal: SpinUpGoal, orbits: float = 1.0) -> Array:
    """Thrust at ``tanh(2) = 0.96`` of the bound toward the target's sign, over ``orbits``."""
    z = 2.0 * math.copysign(1.0, goal.target_spin) * jnp.ones(goal.knots + 1)  # F_t < 0 spins to omega < 0
    return jnp.concatenate([jnp.log(jnp.asarray([2.0 * math.pi * orbits])), z])


def design_record(params: FormationParams, goal: SpinUpGoal) -> RunRecord:
    """The run record of the design's solves (situation 1, `DESIGN_SETTINGS`, static stretch; a
    step budget for programs of up to 4 orbits, beyond which a solve fails and the design stops)."""
    settings = dict(DESIGN_SETTINGS, prestretch=True, mother=goal.mother, orbits=4.0)
    return resolve_diffrax(params, 1, None, settings, defaults={}, time_varying=True)


def loss_terms(design, record: RunRecord, goal: SpinUpGoal, units_N, n_save: int = 256) -> dict:
    """The loss of the module docstring, its terms, and each start's ``w(T)`` (``final_spin``)."""
    thrust, T = program(design, goal, units_N)
    model = eqx.tree_at(lambda m: m.thrust, record.model, thrust, is_leaf=lambda x: x is None)
    config = record.solve
    assert config is not None  # a record of resolve_diffrax

    def one(theta0, omega0):
        y0 = formation_start(model, theta0, omega0, record.start, False)
        ys = solve(model, y0, T, n_save, config, reduced=False).ys
        assert ys is not None
        return final_spin(ys[-1]), slack_penalty(ys, 1.0)

    spins, slack = batch_over(one, goal.starts)
    terms = dict(
        time=T / (2.0 * math.pi),
        spin=jnp.mean(((spins - goal.target_spin) / goal.target_spin) ** 2),
        slack=jnp.mean(slack),
    )
    terms["loss"] = terms["time"] + goal.weight_spin * terms["spin"] + goal.weight_slack * terms["slack"]
    return dict(terms, final_spin=spins)


def design_spin_up(
    params: FormationParams,
    goal: SpinUpGoal | None = None,
    *,
    iterations: int = 400,
    learning_rate: float = 0.05,
    initial_orbits: float = 1.0,
    progress: bool = True,
) -> DesignedProgram:
    """Minimise the spin-up loss with ``optax.adam`` from `initial_design` over ``initial_orbits``;
    the best iterate's program as a `DesignedProgram`. ``progress``: a tqdm bar."""
    goal = SpinUpGoal() if goal is None else goal
    record, units = design_record(params, goal), unit_forces_N(params)
    loss = lambda x: loss_terms(x, record, goal, units)["loss"]
    x0 = initial_design(goal, check_positive("initial_orbits", initial_orbits))
    best, history = minimise(
        loss,
        x0,
        iterations=iterations,
        learning_rate=learning_rate,
        desc="spin-up design",
        progress=progress,
    )
    return DesignedProgram(schedule_of(best, goal, params), np.asarray(best), history)


def schedule_of(design, goal: SpinUpGoal, params: FormationParams) -> ThrustSchedule:
    """The program of ``design`` as an SI `ThrustSchedule` (PCHIP, bound ``goal.max_force_N``)."""
    design = np.asarray(design, dtype=float)
    force = goal.max_force_N * np.tanh(design[1:])
    times = math.exp(design[0]) / params.orbit_rate_rad_s * np.linspace(0.0, 1.0, goal.knots + 1)
    return ThrustSchedule(times, np.stack([np.zeros_like(force), force], -1), max_force_N=goal.max_force_N)


def pumping_schedule(
    params: FormationParams,
    goal: SpinUpGoal | None = None,
    start: tuple[float, float] = (0.0, 0.0),
    *,
    iterations: int = 12,
    horizon_orbits: float = 4.0,
) -> ThrustSchedule:
    """The bang-off baseline: ``F_t = F_max sign(target)`` while the swing moves toward the
    target's sign (``alpha' target > 0``, or from rest), 0 while it swings back, until ``w``
    reaches the target, for one ``start``. Each push adds the most energy the bound allows in
    that direction, and the swing can only go over the top the target's way. Found as the
    fixed point of simulating a held program and switching it where that run's ``alpha'``
    changes sign (to 0.1 s); a one-line error if the target is not reached within
    ``horizon_orbits``."""
    goal = SpinUpGoal() if goal is None else goal
    W, F, s = params.orbit_rate_rad_s, goal.max_force_N, math.copysign(1.0, goal.target_spin)
    switches, end = [], 2.0 * math.pi * check_positive("horizon_orbits", horizon_orbits) / W
    first = start[1] * s >= 0.0  # the first push: at rest, or swinging toward the target
    reached = np.zeros(0, dtype=int)
    for _ in range(check_int("iterations", iterations)):
        orbits = end * W / (2.0 * math.pi)
        tr = simulate(
            params,
            1,
            *start,
            orbits=orbits,
            thrust=on_off_program(switches, end, F * s, first),
            prestretch=True,
            mother=goal.mother,
            n_save=int(2000 * orbits) + 1,
        )
        t, rate = np.asarray(tr.t_s), np.asarray(tr.spin_ratio)
        w = np.asarray(equivalent_spin(jnp.asarray(tr.angle_rad), jnp.asarray(tr.spin_ratio)))
        reached = np.flatnonzero(s * w >= abs(goal.target_spin))
        if reached.size:
            k = reached[0]
            gap = abs(goal.target_spin) - s * w[k - 1]
            new_end = t[k - 1] + (t[k] - t[k - 1]) * gap / (s * (w[k] - w[k - 1]))
        else:  # not yet: switch along this run's swing over the whole horizon
            k, new_end = t.size, end
        flips = np.flatnonzero(np.sign(rate[1:k]) != np.sign(rate[: k - 1])) + 1
        new = [float(t[i - 1] - rate[i - 1] * (t[i] - t[i - 1]) / (rate[i] - rate[i - 1])) for i in flips]
        new = [v for v in new if v > 0.0]
        done = len(new) == len(switches) and np.allclose(new, switches, atol=0.1) and abs(new_end - end) < 0.1
        switches, end = new, float(new_end)
        if done:
            break
    if not reached.size:
        raise ValueError(f"pumping_schedule: the target spin is not reached within {horizon_orbits:g} orbits")
    return on_off_program(switches, end, F * s, first)


def on_off_program(switches: list, end_s: float, force_N: float, first: bool) -> ThrustSchedule:
    """Tangential ``force_N`` on both sub-satellites, on and off in turn at ``switches`` (s),
    on first if ``first``, off from ``end_s`` on."""
    values = [force_N if (k % 2 == 0) == first else 0.0 for k in range(len(switches) + 1)]
    return ThrustSchedule(
        [0.0, *switches, end_s],
        [(0.0, v) for v in values] + [(0.0, 0.0)],
        interpolation="hold",
        max_force_N=abs(force_N),
    )


def spin_up_figures(
    params: FormationParams,
    schedule: ThrustSchedule,
    goal: SpinUpGoal | None = None,
    n_save_per_orbit: int = 2000,
) -> dict:
    """A program's figures over the goal's starts, each run by `ltsf_jax.simulate` (its
    default tolerances, static stretch) to the program's end plus ``goal.coast_orbits``:
    ``time_orbits``, ``peak_force_N``, ``impulse_N_s`` (``int |F_t| dt`` on each
    sub-satellite), ``peak_tension_N``, ``least_strain``, and ``final_spins`` (each start's
    mean ``w`` over the coast), ``spin_error`` (their mean ``|w - target| / |target|``),
    ``worst_spin_error``, ``spin_ripple`` (the largest spread of ``w`` over a coast)."""
    goal = SpinUpGoal() if goal is None else goal
    W = params.orbit_rate_rad_s
    rows = []
    for tr, w in coast_runs(
        params,
        goal.starts,
        goal.mother,
        schedule.duration_s,
        goal.coast_orbits,
        n_save_per_orbit,
        thrust=schedule,
    ):
        rows.append(
            dict(
                success=bool(tr.success),
                spin=float(np.mean(w)),
                ripple=float(np.ptp(w)),
                tension=float(np.max(np.asarray(tr.segment_tensions_N))),
                strain=float(np.min(np.asarray(tr.segment_strains))),
            )
        )
    grid = np.linspace(0.0, schedule.duration_s, 20001)
    force = np.abs(schedule.evaluate(grid)[:, :, 1])
    errors = [abs(r["spin"] - goal.target_spin) / abs(goal.target_spin) for r in rows]
    return dict(
        success=all(r["success"] for r in rows),
        time_orbits=schedule.duration_s * W / (2.0 * math.pi),
        peak_force_N=schedule.peak_force_N,
        impulse_N_s=float(np.mean(np.sum(0.5 * (force[1:] + force[:-1]) * np.diff(grid)[:, None], axis=0))),
        peak_tension_N=max(r["tension"] for r in rows),
        least_strain=min(r["strain"] for r in rows),
        final_spins=tuple(r["spin"] for r in rows),
        spin_error=float(np.mean(errors)),
        worst_spin_error=float(np.max(errors)),
        spin_ripple=max(r["ripple"] for r in rows),
    )
