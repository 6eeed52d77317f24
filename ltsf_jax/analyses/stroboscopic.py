"""The stroboscopic map over one orbital period, its exact Jacobian and its fixed points.

docs/model.md §9. On an eccentric orbit the flow depends on time (the frame's rate and
radius follow O's true anomaly), so a section point no longer fixes its image and the
Poincaré map of docs/model.md §6 does not exist. What does is the stroboscopic map: the
reduced model's state ``xi = (a, a', b, b')`` of S1 (mother held, ideal constraint,
docs/model.md §5) taken from the start's anomaly ``nu0`` round ``periods`` orbits, back
to ``nu0``::

    S(xi) = flow over [0, 2 pi periods] of xi,      DS = d S / d xi   (4 x 4)

``DS`` is the variational flow ``Phi' = Df Phi``, integrated with the state under the
same step-size control (differentiating the solve with ``jax.jacfwd`` instead leaves the
tangent out of the error norm: near an equilibrium the steps grow and ``DS`` comes out
wrong). It is exact to solver precision while the tether stays taut; a slack interval
puts the tension's kink inside steps (`StroboscopicOrbit.taut` says whether it
happened). A fixed point of ``S`` is a motion whose period is ``periods`` orbits: the
forced libration that replaces the circular orbit's equilibrium, or a spin locked to the
orbit. The flow is Hamiltonian, so ``det DS = 1`` and its multipliers come in pairs
``lambda, 1/lambda``; stability follows P23 from ``|lambda|_max``. On a circular orbit the
map exists as well (the flow is autonomous, and a fixed point is then a motion whose period
divides ``periods`` orbits).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from ..core.validation import check_array_finite, check_int, check_positive
from ..physics.dynamics import Model
from ..physics.initial import initial_reduced
from ..physics.orbit import mean_of_true
from ..physics.params import FormationParams
from ..solvers.events import EventSystem
from ..solvers.options import RunOptions
from ..solvers.record import RunRecord
from ..solvers.solve import SolveConfig, saved
from .periodic import verdict
from .poincare import reduced_map_record

SAMPLES_PER_ORBIT = 512
"""Samples per orbit on which a fixed point's smallest strain is judged."""


def _scales(params) -> Float[Array, 4]:
    """SI units of ``(a, a', b, b')``: ``(L0, L0 Omega, L0, L0 Omega)``."""
    L0, W = params.length_unit_m, params.orbit_rate_rad_s
    return jnp.array([L0, L0 * W, L0, L0 * W])


def _map_and_jacobian(model: Model, xi, tau1, n_save, config: SolveConfig):
    """``(S(xi), DS, states, ok)`` in the L0 unit: the flow from ``tau = 0`` with its
    variational equation (so that the step-size control watches the tangent too), states
    at ``n_save`` even times up to ``tau1``."""
    system = EventSystem(
        model, reduced=True, n_tangent=4, kink_events=False
    )  # its field carries the tangents
    sol = config.diffeqsolve(
        system.field, (xi, jnp.eye(4)), 0.0, tau1, saveat=diffrax.SaveAt(ts=jnp.linspace(0.0, tau1, n_save))
    )
    ys, Phi = saved(sol)[1]
    return ys[-1], Phi[-1], ys, sol.result == diffrax.RESULTS.successful


class StroboscopicMap(eqx.Module):
    """Images of the stroboscopic map (module docstring), SI state ``(a, a', b, b')`` of S1
    relative to S0 in the situation's plane (m, m/s).

    **Fields:** ``image`` (..., 4); ``jacobian`` (..., 4, 4), ``DS`` in the same units
    (row: output, column: input); ``success`` (...); NaN where the solve failed;
    ``options``: the `RunOptions` of the map, every setting resolved.
    """

    image: Float[Array, "... 4"]
    jacobian: Float[Array, "... 4 4"]
    success: Bool[Array, ...]
    options: RunOptions | None = eqx.field(static=True, default=None)


def _prepare(params, situation, options, settings, periods, entry) -> tuple[RunRecord, float]:
    if not isinstance(params, FormationParams):
        raise ValueError(f"params must be a FormationParams, got {type(params).__name__}")
    periods = check_int("periods", periods)
    return reduced_map_record(params, situation, options, settings, entry, periods), 2.0 * math.pi * periods


@eqx.filter_jit
def _map_batch(model, xi, tau1, config):
    return jax.vmap(lambda x: _map_and_jacobian(model, x, tau1, 2, config))(xi)


def stroboscopic_map(
    params: FormationParams,
    situation,
    state: Float[ArrayLike, "*batch 4"],
    options: RunOptions | None = None,
    *,
    periods: int = 1,
    **settings,
) -> StroboscopicMap:
    """``S`` and ``DS`` of the module docstring at SI state(s) ``(a, a', b, b')`` (m, m/s).

    ``options`` (`RunOptions`) and ``**settings``: the start's anomaly
    (``true_anomaly0_rad``), the tension law, solver (default Dopri8 at rtol and atol
    1e-11) and step budget; the model is the reduced one (mother held).
    """
    record, tau1 = _prepare(params, situation, options, settings, periods, "stroboscopic_map")
    x = check_array_finite("state", state)
    if x.ndim < 1 or x.shape[-1] != 4:
        raise ValueError(f"state must have shape (..., 4) (a, a', b, b' of S1 in SI), got shape {x.shape}")
    s = _scales(params)
    img, DS, _, ok = _map_batch(record.model, (x.reshape(-1, 4) / s), jnp.asarray(tau1), record.solve)
    ok = ok & jnp.all(jnp.isfinite(img), -1)
    shape = x.shape[:-1]
    return StroboscopicMap(
        image=jnp.where(ok[:, None], img * s, jnp.nan).reshape(shape + (4,)),
        jacobian=jnp.where(ok[:, None, None], s[:, None] * DS / s[None, :], jnp.nan).reshape(shape + (4, 4)),
        success=ok.reshape(shape),
        options=record.options,
    )


class StroboscopicOrbit(eqx.Module):
    """A fixed point of the stroboscopic map and its multipliers (module docstring).

    **Fields** (batch shape ``...`` of the broadcast seeds): ``state`` (..., 4) SI;
    ``jacobian`` (..., 4, 4) SI; ``multipliers`` (..., 4) by decreasing modulus;
    ``lambda_max``; ``stability`` (`ltsf_jax.analyses.periodic.Stability` code of P23);
    ``converged`` (``|S(x) - x| < tolerance`` in the L0 unit); ``residual``;
    ``determinant_error`` ``|det DS - 1|`` (zero for the Hamiltonian flow);
    ``min_strain`` over the period and ``taut`` (it is positive); ``periods``; ``options``:
    the `RunOptions` of the maps, every setting resolved.
    """

    state: Float[Array, "... 4"]
    jacobian: Float[Array, "... 4 4"]
    multipliers: Complex[Array, "... 4"]
    lambda_max: Float[Array, ...]
    stability: Int[Array, ...]
    converged: Bool[Array, ...]
    residual: Float[Array, ...]
    determinant_error: Float[Array, ...]
    min_strain: Float[Array, ...]
    taut: Bool[Array, ...]
    periods: int = eqx.field(static=True)
    options: RunOptions | None = eqx.field(static=True, default=None)


@eqx.filter_jit
def _newton_batch(model, xi0, tau1, n_save, iterations, tolerance, stages, nu0, config):
    def newton(m, x0):
        def body(carry):
            x, k, _ = carry
            img, DS, _, ok = _map_and_jacobian(m, x, tau1, 2, config)
            step = jnp.linalg.solve(DS - jnp.eye(4), img - x)
            x_new = jnp.where(ok & jnp.all(jnp.isfinite(step)), x - step, jnp.nan * x)
            return x_new, k + 1, jnp.max(jnp.abs(img - x))

        carry = (x0, jnp.array(0), jnp.array(jnp.inf))
        return jax.lax.while_loop(
            lambda c: (c[1] < iterations) & (c[2] > tolerance) & jnp.all(jnp.isfinite(c[0])), body, carry
        )[0]

    def at_stage(k):  # the orbit of eccentricity e k / stages, started at the same true anomaly
        e = model.eccentricity * k / stages
        return eqx.tree_at(lambda m: (m.eccentricity, m.mean_anomaly0), model, (e, mean_of_true(nu0, e)))

    def one(x0):
        x = jax.lax.fori_loop(1, stages + 1, lambda k, x: newton(at_stage(k), x), x0)
        img, DS, ys, ok = _map_and_jacobian(model, x, tau1, n_save, config)
        strain = jnp.sqrt(ys[:, 0] ** 2 + ys[:, 2] ** 2) - 1.0
        return x, DS, jnp.max(jnp.abs(img - x)), ok, jnp.min(strain)

    return jax.vmap(one)(xi0)


def stroboscopic_orbit(
    params: FormationParams,
    situation,
    theta0: Float[ArrayLike, "*batch"],
    omega_ratio: Float[ArrayLike, "*batch"],
    options: RunOptions | None = None,
    *,
    periods: int = 1,
    max_iterations: int = 8,
    tolerance: float = 1e-10,
    unit_tolerance: float = 1e-6,
    eccentricity_step: float = 0.01,
    **settings,
) -> StroboscopicOrbit:
    """Fixed point of the stroboscopic map near the start ``(theta0, omega0/Omega)`` of
    docs/model.md §4 (pre-stretched), by Newton on ``S(x) - x`` with the exact ``DS``.

    ``theta0`` (rad) and ``omega_ratio`` broadcast to a batch. The Newton iterations
    follow the orbit from near-circular to the given eccentricity in steps of at most
    ``eccentricity_step`` (up to ``max_iterations`` at each), so that the circular
    orbit's motion from the seed (the equilibrium from ``(0, 0)``) is carried over: a
    direct Newton from the seed at ``e = 0.1`` starts on a slack orbit and diverges.
    ``options`` and ``**settings`` as in `stroboscopic_map`; ``tolerance`` on
    ``|S(x) - x|`` in the L0 unit, ``unit_tolerance`` for P23's verdict.
    """
    record, tau1 = _prepare(params, situation, options, settings, periods, "stroboscopic_orbit")
    model = record.model
    max_iterations = check_int("max_iterations", max_iterations)
    tolerance, unit_tolerance = (
        check_positive("tolerance", tolerance),
        check_positive("unit_tolerance", unit_tolerance),
    )
    theta0, omega_ratio = jnp.broadcast_arrays(
        check_array_finite("theta0", theta0), check_array_finite("omega_ratio", omega_ratio)
    )
    shape = theta0.shape
    xi0 = jax.vmap(lambda t, w: initial_reduced(model, t, w, True))(
        theta0.reshape(-1), omega_ratio.reshape(-1)
    )
    stages = max(
        1, math.ceil(params.eccentricity / check_positive("eccentricity_step", eccentricity_step) - 1e-9)
    )
    x, DS, res, ok, strain = _newton_batch(
        model,
        xi0,
        jnp.asarray(tau1),
        SAMPLES_PER_ORBIT * periods + 1,
        max_iterations,
        tolerance,
        stages,
        jnp.asarray(record.options.true_anomaly0_rad),
        record.solve,
    )
    lam = jnp.linalg.eigvals(DS)
    lam = jnp.take_along_axis(lam, jnp.argsort(-jnp.abs(lam), axis=-1), -1)
    lmax = jnp.abs(lam[:, 0])
    s = _scales(params)
    r = lambda a, tail=(): a.reshape(shape + tail)
    return StroboscopicOrbit(
        state=r(x * s, (4,)),
        jacobian=r(s[:, None] * DS / s[None, :], (4, 4)),
        multipliers=r(lam, (4,)),
        lambda_max=r(lmax),
        stability=r(verdict(lmax, unit_tolerance)),
        converged=r(ok & (res < tolerance)),
        residual=r(res),
        determinant_error=r(jnp.abs(jnp.linalg.det(DS) - 1.0)),
        min_strain=r(strain),
        taut=r(strain > 0.0),
        periods=periods,
        options=record.options,
    )
