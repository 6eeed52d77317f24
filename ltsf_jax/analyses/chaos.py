"""Chaos indicators from the tangent flow: finite-time Lyapunov exponent and MEGNO.

Beyond the paper: "irregular" motion (docs/model.md §7) can be judged by the
dynamics rather than by a distance threshold. Along the trajectory ``y(tau)`` a tangent
vector ``delta`` obeys ``delta' = Df(y) delta`` (one ``jax.jvp`` per step). We integrate
its direction ``e = delta/|delta|`` and ``l = log|delta|`` instead of ``delta`` itself,
so that nothing overflows however chaotic the run::

    e' = A e - (e.A e) e,      l' = e.A e,       (A e = Df(y) e)

- FTLE ``= l(T)/T`` (units of ``Omega``; ``ftle_per_s`` multiplies by ``Omega``).
- MEGNO (Cincotta & Simó 2000): ``Y(T) = (2/T) int_0^T s l'(s) ds`` and its mean
  ``<Y>(T) = (1/T) int_0^T Y(s) ds``; ``<Y> -> 2`` on quasi-periodic (regular) motion,
  ``-> 0`` on stable periodic orbits and grows like ``lambda T / 2`` on chaotic motion.

Both are finite-time, so a weakly chaotic run looks regular over a short horizon; the
horizon (``orbits``) is part of the result. The slack/taut kink is integrated through
(its effect on a growth rate is a local error, not a bias). The tangent's initial
direction is fixed (all components equal), so runs are reproducible. On an eccentric
orbit (docs/model.md §9) the flow is time-periodic; both indicators keep their meaning.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from ..core.validation import check_angles, check_array_finite
from ..physics.dynamics import full_vector_field, reduced_vector_field, require_symmetric
from ..physics.initial import initial_state
from ..physics.params import FormationParams
from ..solvers.options import RunOptions
from ..solvers.record import resolve_diffrax

DEFAULTS = dict(model="reduced", solver="dopri8", rtol=1e-9, atol=1e-9)
"""`chaos_indicators`' defaults for the `RunOptions` fields left ``None`` (the tangent is
under error control, so a high-order pair)."""


class ChaosIndicators(eqx.Module):
    """Finite-time chaos indicators per initial condition (see the module docstring).

    **Fields** (batch shape of the broadcast inputs): ``ftle`` (in units of ``Omega``),
    ``ftle_per_s`` (1/s), ``megno`` (mean MEGNO ``<Y>(T)``, dimensionless),
    ``megno_final`` (``Y(T)``), ``success`` (the solve finished with finite values),
    ``orbits`` (the horizon, orbital periods); ``options``: the `RunOptions` of the runs,
    every setting resolved.
    """

    ftle: Float[Array, ...]
    ftle_per_s: Float[Array, ...]
    megno: Float[Array, ...]
    megno_final: Float[Array, ...]
    success: Bool[Array, ...]
    orbits: float = eqx.field(static=True)
    options: RunOptions | None = eqx.field(static=True, default=None)


@eqx.filter_jit
def _chaos_impl(model, theta0, omega_ratio, tau_end, config, *, reduced, start):
    vector_field = reduced_vector_field if reduced else full_vector_field

    def field(t, s, args):
        y, e, _, u, _ = s
        f, Ae = jax.jvp(lambda y: vector_field(t, y, model), (y,), (e,))
        q = jnp.vdot(e, Ae) / jnp.vdot(e, e)
        return f, Ae - q * e, q, t * q, jnp.where(t > 0, 2.0 * u / jnp.where(t > 0, t, 1.0), 0.0)

    def one(th, w):
        y0 = initial_state(model, th, w, start, reduced)
        e0 = jnp.ones_like(y0) / math.sqrt(y0.size)
        z = jnp.zeros(())
        sol = config.diffeqsolve(field, (y0, e0, z, z, z), 0.0, tau_end, saveat=diffrax.SaveAt(t1=True))
        _, _, log_norm, u, v = jax.tree_util.tree_map(lambda a: a[-1], sol.ys)
        ok = (sol.result == diffrax.RESULTS.successful) & jnp.isfinite(log_norm) & jnp.isfinite(v)
        return log_norm / tau_end, v / tau_end, 2.0 * u / tau_end, ok

    return jax.vmap(one)(theta0, omega_ratio)


def chaos_indicators(
    params: FormationParams,
    situation,
    theta0: Float[ArrayLike, "*batch"],
    omega_ratio: Float[ArrayLike, "*batch"],
    options: RunOptions | None = None,
    **settings,
) -> ChaosIndicators:
    """FTLE and MEGNO of the run from ``(theta0, omega0/Omega)`` (docs/model.md §4) over the horizon.

    ``theta0`` and ``omega_ratio`` broadcast, so a domain map of docs/model.md §7 is
    ``chaos_indicators(p, s, theta0s[:, None], omega_ratios[None, :])``. ``options``
    (`RunOptions`) and ``**settings`` as in `ltsf_jax.simulate`, with the reduced model
    and Dopri8 at rtol and atol 1e-9 by default (the tangent is under error control).
    Failures come back as ``success = False``.
    """
    require_symmetric(
        params, "chaos_indicators", "its variational solve carries the formation's rho, kappa and orbit only"
    )
    record = resolve_diffrax(params, situation, options, settings, defaults=DEFAULTS, budget=4)
    theta0, omega_ratio = jnp.broadcast_arrays(
        check_array_finite("theta0", theta0), check_array_finite("omega_ratio", omega_ratio)
    )
    shape = theta0.shape
    ftle, megno, y_final, ok = _chaos_impl(
        record.model,
        theta0.reshape(-1),
        omega_ratio.reshape(-1),
        jnp.asarray(record.tau1),
        record.solve,
        reduced=record.reduced,
        start=record.start,
    )
    return ChaosIndicators(
        ftle=ftle.reshape(shape),
        ftle_per_s=(ftle * params.orbit_rate_rad_s).reshape(shape),
        megno=megno.reshape(shape),
        megno_final=y_final.reshape(shape),
        success=ok.reshape(shape),
        orbits=record.options.orbits,
        options=record.options,
    )


def chaos_map(
    params: FormationParams,
    situation,
    theta0s: Float[ArrayLike, " n"],
    omega_ratios: Float[ArrayLike, " m"],
    options: RunOptions | None = None,
    **settings,
) -> ChaosIndicators:
    """`chaos_indicators` over the ``(theta0, omega0/Omega)`` grid of docs/model.md §7: fields (n, m)."""
    th = check_angles("theta0s", theta0s)
    w = check_array_finite("omega_ratios", omega_ratios)
    if th.ndim != 1 or w.ndim != 1:
        raise ValueError(f"theta0s and omega_ratios must be 1-d arrays, got shapes {th.shape} and {w.shape}")
    return chaos_indicators(params, situation, th[:, None], w[None, :], options, **settings)
