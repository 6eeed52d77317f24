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
import numpy as np
from jaxtyping import Array, Bool, Float

from ..core.validation import check_finite, check_int, check_positive
from ..physics.dynamics import (
    Model,
    angle_and_rate,
    full_vector_field,
    in_plane,
    jacobi_integral,
    make_model,
    reduced_to_full,
    reduced_vector_field,
)
from ..physics.initial import initial_full, initial_reduced
from ..physics.orbit import mean_of_true, true_anomaly
from ..physics.params import DimensionlessGroups, FormationParams
from ..physics.situations import Situation, get_situation
from .options import RunOptions, run_options

SAVES_PER_ORBIT = 400
DEFAULTS = dict(model="full", solver="tsit5", rtol=1e-8, atol=1e-9)
"""The diffrax path's defaults for the `RunOptions` fields left ``None``."""


PAPER_KAPPA = FormationParams().kappa  # the paper's kappa, ~8417: the step budgets are sized for its tether


def stiffness_factor(model: Model, kappa=None) -> int:
    """How many times the paper's tether frequency the model's fastest tether has, rounded
    up (1 for the paper's formation and softer ones): step budgets grow by it.

    The frequency of tether ``i`` with its sub-satellite goes as ``sqrt(kappa s_i / mu_i)``
    (docs/model.md §9.2; ``sqrt(kappa)`` for equal bodies). ``kappa``: per-run values of a
    batch (default the model's own).
    """
    k = float(np.max(np.asarray(model.kappa if kappa is None else kappa)))
    if model.bodies is not None:
        k *= float(np.max(np.asarray(model.bodies.stiffness) / np.asarray(model.bodies.mass[1:])))
    return max(1, math.ceil(math.sqrt(k / PAPER_KAPPA) * (1.0 - 1e-9)))


def default_max_steps(orbits: float, rtol: float = 1e-8, stiffness: int = 1) -> int:
    """Step budget: about 4 times the ~4,300 Tsit5 steps per orbit at rtol 1e-8.

    Tighter tolerances need more steps, as ``(1e-8/rtol)^(1/5)`` for a fifth-order pair;
    the budget grows by that factor (rounded up) below rtol 1e-8, and by ``stiffness``
    (`stiffness_factor`) for tethers faster than the paper's.
    """
    rtol = check_positive("rtol", rtol)
    return (16384 * math.ceil(orbits) + 4096) * max(1, math.ceil((1e-8 / rtol) ** 0.2)) * int(stiffness)


class Trajectory(eqx.Module):
    """A simulated trajectory in SI.

    **Fields:** ``t_s`` (n,) times in s; ``positions_m`` (n, 3, 3) and
    ``velocities_m_s`` (n, 3, 3), indexed [time, body S0/S1/S2, x/y/z of the orbital
    frame]; ``result`` the diffrax result code; ``success`` (bool) true when the solve
    finished and every state is finite; ``num_steps`` accepted steps; ``orbit_rate_rad_s``,
    ``rest_length_m`` the units used; ``situation``; ``model`` ("full" or "reduced":
    a reduced run fills S0 = 0 and S2 = -S1); ``eccentricity`` and ``true_anomaly0_rad``:
    O's orbit and where on it the run started (docs/model.md §9).
    """

    t_s: Float[Array, " n"]
    positions_m: Float[Array, "n 3 3"]
    velocities_m_s: Float[Array, "n 3 3"]
    result: diffrax.RESULTS
    success: Bool[Array, ""]
    num_steps: Array
    orbit_rate_rad_s: float = eqx.field(static=True)
    rest_length_m: float = eqx.field(static=True)
    situation: Situation = eqx.field(static=True)
    model: str = eqx.field(static=True)
    eccentricity: float = eqx.field(static=True, default=0.0)
    true_anomaly0_rad: float = eqx.field(static=True, default=0.0)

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
        rel = self.positions_m[:, 1:, :] - self.positions_m[:, :1, :]
        return jnp.linalg.norm(rel, axis=-1)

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
        orbit, which has none (§9)."""
        model = make_model(params.rho, params.kappa, self.situation, eccentricity=params.eccentricity, ratios=params.ratios)
        L0, W = params.length_unit_m, params.orbit_rate_rad_s
        y = jnp.stack([self.positions_m / L0, self.velocities_m_s / (L0 * W)], axis=1)
        return jacobi_integral(y, model) * (W * L0) ** 2


@eqx.filter_jit
def solve(
    model: Model,
    y0: Array,
    tau1: Array,
    n_save: int,
    *,
    reduced: bool,
    solver: diffrax.AbstractSolver,
    rtol: float,
    atol: float,
    max_steps: int,
    adjoint: diffrax.AbstractAdjoint = diffrax.RecursiveCheckpointAdjoint(),
) -> diffrax.Solution:
    """Integrate from ``tau = 0`` to ``tau1`` (internal units), saving ``n_save`` even samples.

    ``adjoint=diffrax.ForwardMode()`` for ``jax.jvp``/``jacfwd`` through the solve.
    """
    field = reduced_vector_field if reduced else full_vector_field
    ts = jnp.linspace(0.0, tau1, n_save)
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        solver,
        t0=0.0,
        t1=tau1,
        dt0=None,
        y0=y0,
        args=model,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        adjoint=adjoint,
        throw=False,
    )


def _run(params, situation, theta0, omega_ratio, options: RunOptions, n_save):
    """Validate, solve in the L0 unit and return ``(solution, full states, situation)``."""
    sit = get_situation(situation)
    theta0 = check_finite("theta0", theta0)
    omega_ratio = check_finite("omega_ratio", omega_ratio)
    n_save = int(SAVES_PER_ORBIT * options.orbits) + 1 if n_save is None else check_int("n_save", n_save, 2)
    reduced = options.model == "reduced"
    mdl = options.model_of(params, sit)
    max_steps = default_max_steps(options.orbits, options.rtol, stiffness_factor(mdl)) if options.max_steps is None else options.max_steps
    init = initial_reduced if reduced else initial_full
    y0 = init(mdl, theta0, omega_ratio, options.prestretch)
    sol = solve(
        mdl, y0, jnp.asarray(options.tau1), n_save,
        reduced=reduced, solver=options.diffrax_solver(), rtol=float(options.rtol), atol=float(options.atol), max_steps=max_steps,
    )
    ys = reduced_to_full(sol.ys, sit) if reduced else sol.ys
    return sol, ys, sit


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
    options = run_options(options, settings, **DEFAULTS)
    sol, ys, sit = _run(params, situation, theta0, omega_ratio, options, n_save)
    L0, W = params.length_unit_m, params.orbit_rate_rad_s
    return Trajectory(
        t_s=sol.ts / W,
        positions_m=ys[:, 0] * L0,
        velocities_m_s=ys[:, 1] * (L0 * W),
        result=sol.result,
        success=_success(sol, ys),
        num_steps=sol.stats["num_accepted_steps"],
        orbit_rate_rad_s=W,
        rest_length_m=L0,
        situation=sit,
        model=options.model,
        eccentricity=params.eccentricity,
        true_anomaly0_rad=options.true_anomaly0_rad,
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
    options = run_options(options, settings, **DEFAULTS)
    sol, ys, _ = _run(groups, situation, theta0, omega_ratio, options, n_save)
    return DimensionlessTrajectory(
        tau=sol.ts,
        positions=ys[:, 0] * groups.L0_bar,
        velocities=ys[:, 1] * groups.L0_bar,
        result=sol.result,
        success=_success(sol, ys),
    )
