"""``|lambda|_max`` against ``omega0/Omega``: the paper's stability plot (docs/model.md §6, P23).

At each spin rate of a line ``theta0 = const`` (the paper: ``theta0 = 0``,
``omega0/Omega in [-6, 0]``, situations 1 and 2) the largest multiplier modulus of the
periodic orbit found there (`ltsf_jax.analyses.periodic.periodic_orbit`), or of the
Poincaré map at the pre-stretched start's section point, in one batched call.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from ..core.validation import check_array_finite, check_choice, check_finite
from ..physics.params import FormationParams
from ..physics.situations import get_situation
from ..solvers.options import RunOptions
from .periodic import periodic_orbit

AT = ("periodic", "initial")


class LambdaMaxCurve(eqx.Module):
    """``|lambda|_max`` against ``omega0/Omega`` at fixed ``theta0`` (the paper's plot, docs/model.md §6).

    **Fields:** ``omega_ratios`` (n,); ``lambda_max`` (n,); ``multipliers`` (n, 3);
    ``stability`` (P23); ``converged`` (n,) (always true for ``at="initial"`` where the
    map was evaluated); ``taut`` (n,); ``period_s`` (n,); ``situation`` (1, 2 or 3);
    ``theta0`` (rad); ``at`` (``"periodic"``: at the periodic orbit found by Newton;
    ``"initial"``: ``DP`` at the pre-stretched start's section point, no Newton);
    ``out_of_plane_lambda_max`` (n,) and ``out_of_plane_multipliers`` (n, 2): the
    out-of-plane stability of the same orbits (docs/model.md §6.2; NaN where not computed,
    e.g. outside situation 1).
    """

    omega_ratios: Float[Array, " n"]
    lambda_max: Float[Array, " n"]
    multipliers: Complex[Array, "n 3"]
    stability: Int[Array, " n"]
    converged: Bool[Array, " n"]
    taut: Bool[Array, " n"]
    period_s: Float[Array, " n"]
    out_of_plane_lambda_max: Float[Array, " n"]
    out_of_plane_multipliers: Complex[Array, "n 2"]
    situation: int = eqx.field(static=True)
    theta0: float = eqx.field(static=True)
    at: str = eqx.field(static=True)


def lambda_max_curve(
    params: FormationParams,
    situation,
    omega_ratios: Float[ArrayLike, " n"],
    options: RunOptions | None = None,
    *,
    theta0: float = 0.0,
    at: str = "periodic",
    **kwargs,
) -> LambdaMaxCurve:
    """``|lambda|_max`` over a range of ``omega0/Omega`` in one batched call (docs/model.md §6).

    The paper plots it for ``theta0 = 0``, ``omega0/Omega in [-6, 0]``, situations 1 and 2.
    ``at="periodic"`` solves for the periodic orbit at each ``omega0`` (`periodic_orbit`,
    to which ``options`` and the keyword arguments ``kwargs`` go); ``at="initial"`` evaluates ``DP``
    at the start's section point without Newton (what a single-run study measures).
    ``omega_ratio = 0`` at ``theta0 = 0`` is the static equilibrium and is rejected.
    In situation 1 the out-of-plane multipliers come along (``out_of_plane=False`` in
    ``kwargs`` skips them).
    """
    sit = get_situation(situation)
    check_choice("at", at, AT)
    theta0 = check_finite("theta0", theta0)
    w = check_array_finite("omega_ratios", omega_ratios)
    if w.ndim != 1:
        raise ValueError(f"omega_ratios must be a 1-d array, got shape {w.shape}")
    if at == "initial":
        kwargs = {**kwargs, "max_iterations": 1}
    orb = periodic_orbit(params, sit, jnp.full(w.shape, theta0), w, options, **kwargs)
    converged = orb.converged if at == "periodic" else jnp.isfinite(orb.lambda_max)
    return LambdaMaxCurve(
        omega_ratios=w,
        lambda_max=orb.lambda_max,
        multipliers=orb.multipliers,
        stability=orb.stability,
        converged=converged,
        taut=orb.taut,
        period_s=orb.period_s,
        out_of_plane_lambda_max=orb.out_of_plane_lambda_max,
        out_of_plane_multipliers=orb.out_of_plane_multipliers,
        situation=sit.number,
        theta0=theta0,
        at=at,
    )
