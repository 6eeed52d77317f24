"""Deployment by reel, designed by gradient (docs/model.md §11.3).

The scenario (situation 1, the paper's gravity-gradient case, mother free by default): the
formation hangs near the local vertical at ``start_fraction`` of its length, from a batch of
perturbed starts ``(theta0, omega0/Omega)``, each at its static stretch (``prestretch``), and
the reels (one program for both tethers) should pay it out to ``L0`` in minimum time, into a
steady motion at ``w = target_spin`` (the rigid line's invariant, `ltsf_jax.analyses.design`;
the default 0 is the formation at rest in the orbiting frame on the local vertical, turning
once per orbit inertially), with the tethers taut throughout and the reel's rate within its
bound.

A program pays out ``L_b - L_a`` over ``knots`` equal intervals of its duration ``T``: the
increments are ``(L_b - L_a) softmax(z)``, so the length only grows and ends at ``L_b``; one
more knot a further ``T/knots`` on holds ``L_b``, so the reel stops at rest (PCHIP: a zero
secant gives a zero slope). ``log T`` and the ``z_k`` are the design variables. The loss,
averaged over the starts, is

    T / (2 pi) + w_spin (w(T + coast) - target)^2
               + w_slack mean(max(margin - kappa eps / (3 l), 0)^2)
               + w_rate mean(max(|L'| / L'_max - 1, 0)^2)

(``eps`` each tether's strain over its current rest length ``l`` at the saved samples, so
``kappa eps / (3 l)`` is its tension over the gravity gradient's pull at rest on the vertical,
``3 m Omega^2 l``; ``L'`` on 40 points per interval). The margin keeps the design away from
the slack switch, where the undamped tethers snap and the loss is rough (docs/model.md §11.1).
`design_deployment` minimises the loss with ``optax.adam`` through the differentiable diffrax
solve (reverse mode); `deployment_figures` measures any schedule (the
designed one, Kissel's exponential law and the bang-bang profile at the same bound, `baselines`)
by the plain `ltsf_jax.simulate`.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..core.validation import check_finite, check_int, check_non_negative, check_positive
from ..physics.beads import formation_start
from ..physics.params import FormationParams
from ..physics.reel import Reel, ReelSchedule
from ..solvers.integrate import solve
from ..solvers.record import RunRecord, resolve_diffrax
from .design import (
    DESIGN_SETTINGS,
    DesignedProgram,
    batch_over,
    check_starts,
    coast_runs,
    final_spin,
    minimise,
    slack_penalty,
)


class DeploymentGoal(eqx.Module):
    """The deployment to design (module docstring).

    **Fields:** ``start_fraction``, ``final_fraction``: the rest length at the start and at the
    end over ``L0`` (``0 < start < final``); ``target_spin``: ``w`` wanted at the end (units
    ``Omega``; 0: at rest on the local vertical); ``max_rate_m_s``: the reel's rate bound, m/s;
    ``knots``: intervals of the program (>= 2); ``starts``: the batch of perturbed
    ``(theta0, omega0/Omega)``; ``tension_margin``: the least tension wanted over the gravity
    gradient's pull at rest, ``3 m Omega^2 l`` (>= 0); ``weight_spin``, ``weight_slack``,
    ``weight_rate``: the loss's weights; ``coast_orbits``: orbits after the payout at whose end
    the loss judges ``w`` (and over which `deployment_figures` averages it); ``mother``:
    ``"free"`` or ``"held"``.
    """

    start_fraction: float = 0.05
    final_fraction: float = 1.0
    target_spin: float = 0.0
    max_rate_m_s: float = 5.0
    knots: int = 12
    starts: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.1, 0.05), (-0.1, -0.05))
    tension_margin: float = 0.5
    weight_spin: float = 20.0
    weight_slack: float = 100.0
    weight_rate: float = 100.0
    coast_orbits: float = 0.25
    mother: str = "free"

    def __check_init__(self):
        a = check_positive("start_fraction", self.start_fraction)
        if not a < check_positive("final_fraction", self.final_fraction):
            raise ValueError(
                f"final_fraction must exceed start_fraction = {a:g} (a deployment), "
                f"got {self.final_fraction!r}"
            )
        check_finite("target_spin", self.target_spin)
        check_positive("max_rate_m_s", self.max_rate_m_s)
        check_int("knots", self.knots, 2)
        check_starts(self.starts)
        for name in ("tension_margin", "weight_spin", "weight_slack", "weight_rate"):
            check_non_negative(name, getattr(self, name))
        check_positive("coast_orbits", self.coast_orbits)
        if self.mother not in ("free", "held"):
            raise ValueError(f"mother must be one of 'free', 'held', got {self.mother!r}")


def program(design: Float[Array, " n"], goal: DeploymentGoal) -> tuple[Reel, Array]:
    """``(reel, T)`` of a design vector ``(log T, z_1 .. z_knots)`` (module docstring), in the
    model's units: ``T`` in ``tau``, lengths over ``L0``."""
    T = jnp.exp(design[0])
    a, b = goal.start_fraction, goal.final_fraction
    paid = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jax.nn.softmax(design[1:]))])
    lengths = jnp.concatenate([a + (b - a) * paid, jnp.full(1, b)])
    k = goal.knots
    tau = T * jnp.concatenate([jnp.linspace(0.0, 1.0, k + 1), jnp.full(1, 1.0 + 1.0 / k)])
    return Reel.of(tau, lengths), T


def initial_design(goal: DeploymentGoal, orbits: float = 2.0) -> Array:
    """The S-curve ``(1 - cos(pi t/T))/2`` of `ReelSchedule.smooth` over ``orbits`` at the knots."""
    paid = 0.5 * (1.0 - np.cos(np.pi * np.linspace(0.0, 1.0, goal.knots + 1)))
    return jnp.asarray(np.concatenate([[math.log(2.0 * math.pi * orbits)], np.log(np.diff(paid))]))


def design_record(params: FormationParams, goal: DeploymentGoal) -> RunRecord:
    """The run record of the design's solves (situation 1, `DESIGN_SETTINGS`, static stretch),
    its step budget that of a reel at the start's length held for 6 orbits (beyond which a solve
    fails and the design stops)."""
    held = ReelSchedule((0.0, 1.0), (goal.start_fraction * params.length_unit_m,) * 2)
    settings = dict(DESIGN_SETTINGS, prestretch=True, mother=goal.mother, orbits=6.0, reel=held)
    return resolve_diffrax(params, 1, None, settings, defaults={}, time_varying=True)


def loss_terms(design, record: RunRecord, goal: DeploymentGoal, rate_unit: float, n_save: int = 2048) -> dict:
    """The loss of the module docstring, its terms, and each start's ``w`` at the end
    (``final_spin``); ``rate_unit``: ``L0 Omega`` in m/s (the bound over it is ``L'_max``)."""
    reel, T = program(design, goal)
    model = eqx.tree_at(lambda m: m.reel, record.model, reel)
    config = record.solve
    assert config is not None  # a record of resolve_diffrax
    end = T * (1.0 + 1.0 / goal.knots) + 2.0 * math.pi * goal.coast_orbits

    def one(theta0, omega0):
        y0 = formation_start(model, theta0, omega0, record.start, False)
        sol = solve(model, y0, end, n_save, config, reduced=False)
        assert sol.ys is not None
        rest = reel.length(sol.ts, 0)
        pull = 3.0 * rest / model.kappa  # the static strain at rest on the vertical
        return final_spin(sol.ys[-1]), slack_penalty(sol.ys, rest, goal.tension_margin * pull, 1.0 / pull)

    spins, slack = batch_over(one, goal.starts)
    rate = reel.rate(T * jnp.linspace(0.0, 1.0, 40 * goal.knots + 1), 0)
    over = jnp.maximum(jnp.abs(rate) * rate_unit / goal.max_rate_m_s - 1.0, 0.0)
    terms = dict(
        time=T / (2.0 * math.pi),
        spin=jnp.mean((spins - goal.target_spin) ** 2),
        slack=jnp.mean(slack),
        rate=jnp.mean(over**2),
    )
    terms["loss"] = (
        terms["time"]
        + goal.weight_spin * terms["spin"]
        + goal.weight_slack * terms["slack"]
        + goal.weight_rate * terms["rate"]
    )
    return dict(terms, final_spin=spins)


def design_deployment(
    params: FormationParams,
    goal: DeploymentGoal | None = None,
    *,
    iterations: int = 300,
    learning_rate: float = 0.05,
    initial_orbits: float = 2.0,
    progress: bool = True,
) -> DesignedProgram:
    """Minimise the deployment loss with ``optax.adam`` from `initial_design` over
    ``initial_orbits``; the best iterate's program as a `DesignedProgram`. ``progress``: a tqdm bar."""
    goal = DeploymentGoal() if goal is None else goal
    record = design_record(params, goal)
    unit = params.length_unit_m * params.orbit_rate_rad_s
    loss = lambda x: loss_terms(x, record, goal, unit)["loss"]
    x0 = initial_design(goal, check_positive("initial_orbits", initial_orbits))
    best, history = minimise(
        loss,
        x0,
        iterations=iterations,
        learning_rate=learning_rate,
        desc="deployment design",
        progress=progress,
    )
    return DesignedProgram(schedule_of(best, goal, params), np.asarray(best), history)


def schedule_of(design, goal: DeploymentGoal, params: FormationParams) -> ReelSchedule:
    """The program of ``design`` as an SI `ReelSchedule` (PCHIP; no rate bound attached, since
    the loss bounds the rate by a penalty: `deployment_figures` reports its peak)."""
    reel, _ = program(jnp.asarray(design, dtype=float), goal)
    return ReelSchedule(
        np.asarray(reel.tau) / params.orbit_rate_rad_s, np.asarray(reel.lengths[:, 0]) * params.length_unit_m
    )


def baselines(params: FormationParams, goal: DeploymentGoal | None = None) -> dict:
    """The classical laws at the goal's rate bound ``L'_max``: Kissel's exponential law
    ``L' = c L`` with ``c = L'_max / L_b`` (its fastest within the bound, reached at the end) and
    the bang-bang profile at ``L'_max`` (time-optimal under the bound), both stopping at ``L_b``."""
    goal = DeploymentGoal() if goal is None else goal
    L0, rate = params.length_unit_m, goal.max_rate_m_s
    a, b = goal.start_fraction * L0, goal.final_fraction * L0
    return {
        "Kissel's exponential law": ReelSchedule.exponential(a, b, rate / b),
        "bang-bang": ReelSchedule.bang_bang(a, b, rate),
    }


def deployment_time_s(schedule: ReelSchedule) -> float:
    """The first knot time at which the schedule reaches its final length, s."""
    lengths = np.asarray(schedule.lengths_m)
    return float(schedule.times_s[int(np.flatnonzero(np.all(lengths == lengths[-1], axis=1))[0])])


def deployment_figures(
    params: FormationParams,
    schedule: ReelSchedule,
    goal: DeploymentGoal | None = None,
    n_save_per_orbit: int = 2000,
) -> dict:
    """A schedule's figures over the goal's starts, each run by `ltsf_jax.simulate` (its default
    tolerances, static stretch) to the schedule's end plus ``goal.coast_orbits``:
    ``time_orbits`` (`deployment_time_s`), ``peak_rate_m_s``, ``peak_tension_N``,
    ``least_strain``, ``slack_share`` (the samples with a slack tether, mean over the starts),
    ``final_spins`` (each start's mean ``w`` over the coast), ``spin_error`` (the mean over the
    starts of each one's mean ``|w - target|`` over the coast, units ``Omega``: for a swing about
    the vertical, its amplitude's measure), ``worst_spin_error`` (the largest start's)."""
    goal = DeploymentGoal() if goal is None else goal
    W = params.orbit_rate_rad_s
    rows = []
    for tr, coast in coast_runs(
        params,
        goal.starts,
        goal.mother,
        schedule.duration_s,
        goal.coast_orbits,
        n_save_per_orbit,
        reel=schedule,
    ):
        strain = np.asarray(tr.segment_strains)
        rows.append(
            dict(
                success=bool(tr.success),
                spin=float(np.mean(coast)),
                error=float(np.mean(np.abs(coast - goal.target_spin))),
                tension=float(np.max(np.asarray(tr.segment_tensions_N))),
                strain=float(np.min(strain)),
                slack=float(np.mean(np.any(strain < 0.0, axis=1))),
            )
        )
    errors = [r["error"] for r in rows]
    return dict(
        success=all(r["success"] for r in rows),
        time_orbits=deployment_time_s(schedule) * W / (2.0 * math.pi),
        peak_rate_m_s=schedule.peak_rate_m_s,
        peak_tension_N=max(r["tension"] for r in rows),
        least_strain=min(r["strain"] for r in rows),
        slack_share=float(np.mean([r["slack"] for r in rows])),
        final_spins=tuple(r["spin"] for r in rows),
        spin_error=float(np.mean(errors)),
        worst_spin_error=float(np.max(errors)),
    )
