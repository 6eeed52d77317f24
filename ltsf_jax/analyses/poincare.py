"""The exact Jacobian of the Poincaré map (docs/model.md §6, P20–P22, P26, P30).

The section, its coordinates and the crossings of a run: `ltsf_jax.analyses.section`.

Map and Jacobian (P20–P22)
--------------------------
``P`` takes a section point to the next crossing of the same direction. Its Jacobian is
the flow Jacobian ``Phi`` at the return time, corrected for the change of the return
time (``n = e_a`` the section normal, ``f`` the vector field at the return point)::

    DP = C (I - f n^T / (n . f)) Phi(tau_s) E

with ``E`` the embedding of the section coordinates (``a = 0``) and ``C`` the selection of
them. ``Phi E`` comes from the variational equations integrated with the state under
error control (``tangent="variational"``), or from ``jax.jacfwd`` through one
fixed-duration ``diffrax.diffeqsolve`` with ``adjoint=diffrax.ForwardMode()``
(``tangent="jacfwd"``, which differentiates the discrete solver with frozen steps). The
Jacobian is returned in the SI section coordinates (a similarity transform: the
multipliers do not change).

The slack/taut kink (docs/model.md §6): ``kink="events"`` ends a segment at every switch
``d = L0`` and restarts there (`ltsf_jax.solvers.events`), so ``Phi`` is the product of
smooth segments' Jacobians (the field is continuous: no saltation term); ``kink="step"``
integrates through the switches; ``smoothing > 0`` makes the field itself smooth, which
changes the map (`benchmarks/README.md`, "Poincaré Jacobians at the kink", for how far
each is from finite differences).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ..core.validation import check_array_finite, check_choice, check_positive
from ..physics.dynamics import Model, reduced_vector_field, require_symmetric
from ..physics.orbit import require_circular
from ..physics.params import FormationParams
from ..solvers.events import EventSystem, over_starts, restart_loop, sequential_on_cpu
from ..solvers.options import RunOptions
from ..solvers.record import RunRecord, resolve_diffrax
from ..solvers.solve import SolveConfig, saved
from .section import SECTION_EMBEDDING, check_direction, embed_section_point, section_matrix

KINKS = ("events", "step")
TANGENTS = ("variational", "jacfwd")
MAP_DEFAULTS = dict(model="reduced", solver="dopri8", rtol=1e-11, atol=1e-11)
"""`poincare_map`'s defaults (also `ltsf_jax.analyses.periodic`): Dopri8 takes about a
fifth of Tsit5's steps at these tolerances."""


def reduced_map_record(
    params, situation, options, settings, entry: str, horizon_orbits: float | None = None
) -> RunRecord:
    """The `RunRecord` of a map of the reduced model (mother held, ideal constraint):
    `MAP_DEFAULTS`, a step budget of twice `ltsf_jax.solvers.budget.default_max_steps` of
    ``horizon_orbits`` (default the run's horizon)."""
    record = resolve_diffrax(
        params, situation, options, settings, defaults=MAP_DEFAULTS, horizon_orbits=horizon_orbits, budget=2
    )
    if record.options.model != "reduced":
        raise ValueError(
            f"{entry} maps the reduced model (docs/model.md §5, §6); got model={record.options.model!r}"
        )
    return record


# ----------------------------------------------------------------------------------------
# the map and its exact Jacobian
# ----------------------------------------------------------------------------------------
def return_map(
    model: Model, x, direction, config: SolveConfig, *, tangent, kink_events, horizon, with_jacobian=True
):
    """Poincaré map in internal section coordinates ``x = (a', b, b')`` (L0 unit), one sample.

    Returns ``(P(x), DP (3, 3) or None, return time tau, ok)``. ``DP`` by P20–P22:
    ``DP = [(I - f n^T/(n.f)) Phi E]_{rows 1..3}``.
    """
    xi0 = embed_section_point(x)
    use_var = with_jacobian and tangent == "variational"
    system = EventSystem(model, True, 3 if use_var else 0, kink_events)
    state0 = (xi0, jnp.asarray(SECTION_EMBEDDING)) if use_var else xi0
    c = restart_loop(
        system,
        0.0,
        state0,
        horizon,
        config,
        direction=direction,
        both=False,
        max_points=1,
        max_segments=100000,
        skip_start=True,
    )
    ok = (~c.failed) & (c.count == 1)
    tau_s = c.t_buf[0]
    yf = jax.tree_util.tree_map(lambda u: u[0], c.state_buf)
    xif = system.primal(yf)
    if not with_jacobian:
        return xif[1:], None, tau_s, ok
    if use_var:
        PhiE = yf[1]
    else:
        tau_fixed = jax.lax.stop_gradient(tau_s)

        def flow(u):
            sol = config.diffeqsolve(
                reduced_vector_field,
                embed_section_point(u),
                0.0,
                tau_fixed,
                args=model,
                saveat=diffrax.SaveAt(t1=True),
                adjoint=diffrax.ForwardMode(),
            )
            return saved(sol)[1][-1]

        PhiE = jax.jacfwd(flow)(x)
    f = reduced_vector_field(tau_s, xif, model)
    proj = jnp.eye(4) - jnp.outer(f, jnp.eye(4)[0]) / f[0]
    DP = (proj @ PhiE)[1:, :]
    return xif[1:], DP, tau_s, ok


class PoincareMap(eqx.Module):
    """One application of the Poincaré map ``P`` (docs/model.md §6, P20–P22), SI.

    **Fields:** ``image`` (..., 3): ``P(point)`` in SI section coordinates;
    ``jacobian`` (..., 3, 3): ``DP`` in the same coordinates (row: output, column: input;
    NaN where the map failed); ``return_time_s`` (...): time to the next crossing, s;
    ``success`` (...): the crossing was found; ``options``: the `RunOptions` of the map,
    every setting resolved.
    """

    image: Float[Array, "... 3"]
    jacobian: Float[Array, "... 3 3"]
    return_time_s: Float[Array, ...]
    success: Bool[Array, ...]
    options: RunOptions | None = eqx.field(static=True, default=None)


@eqx.filter_jit
def _map_impl(model, x, config, *, direction, tangent, kink_events, with_jacobian, horizon, sequential):
    d = jnp.asarray(float(direction))

    def one(u):
        Px, DP, tau, ok = return_map(
            model,
            u,
            d,
            config,
            tangent=tangent,
            kink_events=kink_events,
            horizon=horizon,
            with_jacobian=with_jacobian,
        )
        if DP is None:
            DP = jnp.full((3, 3), jnp.nan)
        return Px, DP, tau, ok

    return over_starts(one, x, sequential=sequential)


def poincare_map(
    params: FormationParams,
    situation,
    point: Float[ArrayLike, "*batch 3"],
    options: RunOptions | None = None,
    *,
    direction: int = -1,
    jacobian: bool = True,
    kink: str = "events",
    tangent: str = "variational",
    horizon_orbits: float = 20.0,
    **settings,
) -> PoincareMap:
    """Apply the reduced model's Poincaré map ``P`` (docs/model.md §6) to section point(s), SI.

    ``point`` (..., 3) holds section coordinates in SI (module table; situation 1
    ``(x', z, z')``, 2 ``(z, z', y')``, 3 ``(x', y, y')``) of S1 on ``a = 0``; the image is
    the next crossing in ``direction`` (``-1`` or ``+1``) with ``b > 0``, searched up to
    ``horizon_orbits``. With ``jacobian=True`` also returns the exact ``DP`` of P20–P22
    (``tangent``, ``kink``: see the module docstring). ``options`` (`RunOptions`) and
    ``**settings``: the tension law (``smoothing``), solver (default Dopri8 at rtol and
    atol 1e-11) and step budget (default: twice
    `ltsf_jax.solvers.budget.default_max_steps` of the horizon); the model is the reduced
    one (mother held).
    """
    require_circular(params, "poincare_map")
    require_symmetric(
        params, "poincare_map", "the reduced 4-state model: S1's motion, with S2 its mirror image"
    )
    horizon_orbits = check_positive("horizon_orbits", horizon_orbits)
    record = reduced_map_record(params, situation, options, settings, "poincare_map", horizon_orbits)
    sit = record.situation
    direction = check_direction(direction, allow_both=False)
    check_choice("kink", kink, KINKS)
    check_choice("tangent", tangent, TANGENTS)
    if tangent == "jacfwd" and kink == "events":
        raise ValueError(
            "tangent='jacfwd' differentiates one fixed-duration solve and cannot restart at kinks; use "
            "kink='step' (or tangent='variational')"
        )
    point = check_array_finite("point", point)
    if point.ndim < 1 or point.shape[-1] != 3:
        raise ValueError(
            f"point must have shape (..., 3) (section coordinates {sit.section_coordinates}), got shape "
            f"{point.shape}"
        )
    M = section_matrix(params, sit)
    Minv = np.linalg.pinv(M)  # (4, 3), row 0 zero
    x = jnp.asarray(point).reshape(-1, 3) @ jnp.asarray(Minv[1:, :]).T  # internal (a', b, b')
    Px, DP, tau, ok = _map_impl(
        record.model,
        x,
        record.solve,
        direction=direction,
        tangent=tangent,
        kink_events=(kink == "events"),
        with_jacobian=bool(jacobian),
        horizon=jnp.asarray(2.0 * math.pi * horizon_orbits),
        sequential=sequential_on_cpu() and bool(jacobian) and tangent == "variational",
    )
    Ms, Mi = jnp.asarray(M[:, 1:]), jnp.asarray(Minv[1:, :])
    image = Px @ Ms.T
    DP_si = Ms @ DP @ Mi
    nan = jnp.nan
    shape = point.shape[:-1]
    return PoincareMap(
        image=jnp.where(ok[:, None], image, nan).reshape(shape + (3,)),
        jacobian=jnp.where(ok[:, None, None], DP_si, nan).reshape(shape + (3, 3)),
        return_time_s=jnp.where(ok, tau / params.orbit_rate_rad_s, nan).reshape(shape),
        success=ok.reshape(shape),
        options=record.options,
    )


def poincare_jacobian(
    params: FormationParams,
    situation,
    point: Float[ArrayLike, "*batch 3"],
    options: RunOptions | None = None,
    **kwargs,
) -> Float[Array, "*batch 3 3"]:
    """Exact Jacobian ``DP`` (docs/model.md §6, P20–P22) of the reduced model's Poincaré map, SI.

    ``DP = C (I - f n^T/(n.f)) Phi E`` at the next crossing in ``direction``; returned as
    the (..., 3, 3) matrix in the SI section coordinates of ``point`` (row: output,
    column: input), NaN where the next crossing was not found. Arguments as in
    `poincare_map`.
    """
    return poincare_map(params, situation, point, options, jacobian=True, **kwargs).jacobian
