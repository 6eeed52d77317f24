"""Poincaré sections and the exact Jacobian of the Poincaré map (docs/model.md §6, P20–P22, P26, P30).

Section and coordinates
-----------------------
In every situation the section is ``a = 0`` with ``b > 0`` for S1 relative to S0
(`ltsf_jax.physics.situations`): situation 1 ``x = 0, z > 0``; 2 ``y = 0, z > 0``;
3 ``x = 0, y < 0``. A crossing has a *direction*: ``-1`` when ``a`` decreases through
zero (``alpha' < 0``: in situation 1 the formation turns the way the orbit does),
``+1`` when it increases, ``0`` for both. A point of the section is given by three
*section coordinates* in SI:

=========  =====================  ==========================  ===================
situation  section coordinates    in terms of ``(a, a', b, b')``  units
=========  =====================  ==========================  ===================
1          ``(x', z, z')``        ``(a', b, b')``             m/s, m, m/s
2          ``(z, z', y')``        ``(b, b', a')``             m, m/s, m/s
3          ``(x', y, y')``        ``(a', -b, -b')``           m/s, m, m/s
=========  =====================  ==========================  ===================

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

Locating crossings: ``method="restart"`` (an event-ended segment per crossing, restarted
from the located state, until the horizon) or ``method="refine"`` (one solve sampled on a
fine grid; each sign change refined by a short event-ended solve from the sample before
it). Either way a crossing is the root of the solver's dense interpolant, located to the
solver's precision. ``refine`` assumes that two crossings of ``a = 0`` are more than one
sample interval apart (default 256 samples per orbit: spin rates up to about 100 Omega).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ..core.validation import check_array_finite, check_choice, check_int, check_positive
from ..physics.dynamics import Model, reduced_vector_field, require_symmetric
from ..physics.initial import initial_full, initial_reduced
from ..physics.orbit import require_circular
from ..physics.params import FormationParams
from ..physics.situations import get_situation
from ..solvers.events import EventSystem, event_ok, over_starts, restart_loop, segment, sequential_on_cpu
from ..solvers.integrate import default_max_steps
from ..solvers.options import RunOptions, run_options

DIRECTIONS = (-1, 0, 1)
METHODS = ("refine", "restart")
KINKS = ("events", "step")
TANGENTS = ("variational", "jacfwd")
POINTS_DEFAULTS = dict(model="reduced", solver="tsit5", rtol=1e-10, atol=1e-10)
"""`poincare_points`' defaults for the `RunOptions` fields left ``None``."""
MAP_DEFAULTS = dict(model="reduced", solver="dopri8", rtol=1e-11, atol=1e-11)
"""`poincare_map`'s defaults (also `ltsf_jax.analyses.periodic`): Dopri8 takes about a
fifth of Tsit5's steps at these tolerances."""

# Section coordinates per situation: (index into xi = (a, a', b, b'), sign), see table.
_SECTION = {
    1: ((1, 1.0), (2, 1.0), (3, 1.0)),
    2: ((2, 1.0), (3, 1.0), (1, 1.0)),
    3: ((1, 1.0), (2, -1.0), (3, -1.0)),
}
_VELOCITY_INDEX = (1, 3)


def check_direction(direction, allow_both: bool = True) -> int:
    """A crossing direction: ``-1`` (``a`` decreasing), ``+1``, or ``0`` (both)."""
    allowed = DIRECTIONS if allow_both else (-1, 1)
    if isinstance(direction, bool) or direction not in allowed:
        raise ValueError(f"direction must be one of {allowed} (-1: a decreasing, +1: increasing, 0: both), got {direction!r}")
    return int(direction)


def map_max_steps(orbits: float, rtol: float) -> int:
    """Step budget of one return-map or crossing search: twice
    `ltsf_jax.solvers.integrate.default_max_steps` (which already scales with ``rtol``)."""
    return 2 * default_max_steps(orbits, rtol)


def reduced_map_options(options: RunOptions, entry: str) -> RunOptions:
    """``options`` checked for a map of the reduced model (mother held, ideal constraint)."""
    if options.model not in (None, "reduced"):
        raise ValueError(f"{entry} maps the reduced model (docs/model.md §5, §6); got model={options.model!r}")
    if options.mother not in (None, "held"):
        raise ValueError(f"{entry} maps the reduced model, whose mother is held; got mother={options.mother!r}")
    return options


# ----------------------------------------------------------------------------------------
# section coordinates
# ----------------------------------------------------------------------------------------
def section_matrix(params: FormationParams, situation) -> np.ndarray:
    """``(3, 4)`` matrix ``M`` with ``section point (SI) = M @ xi`` (``xi`` in the L0 unit).

    Rows follow the table of the module docstring; positions scale by ``L0`` and
    velocities by ``L0 Omega``. ``numpy.linalg.pinv(M)`` embeds a section point with
    ``a = 0``.
    """
    sit = get_situation(situation)
    L0, W = params.length_unit_m, params.orbit_rate_rad_s
    M = np.zeros((3, 4))
    for row, (idx, sign) in enumerate(_SECTION[sit.number]):
        M[row, idx] = sign * (L0 * W if idx in _VELOCITY_INDEX else L0)
    return M


# ----------------------------------------------------------------------------------------
# section crossings
# ----------------------------------------------------------------------------------------
class SectionCrossings(eqx.Module):
    """Crossings of the Poincaré section of docs/model.md §6 within a horizon, fixed size plus count.

    **Fields** (leading batch dimensions ``...`` as the inputs broadcast):

    - ``t_s`` (..., max_points): crossing times, s (NaN past ``count``).
    - ``points`` (..., max_points, 3): section coordinates in SI (module table), NaN past
      ``count``.
    - ``directions`` (..., max_points): ``-1`` (``a`` decreasing) or ``+1``; 0 past ``count``.
    - ``count`` (...): number of crossings found (at most ``max_points``).
    - ``complete`` (...): the horizon was reached (not cut short by ``max_points``).
    - ``success`` (...): every solve succeeded (no step budget exhausted, no failed root).
    """

    t_s: Float[Array, "... p"]
    points: Float[Array, "... p 3"]
    directions: Int[Array, "... p"]
    count: Int[Array, "..."]
    complete: Bool[Array, "..."]
    success: Bool[Array, "..."]


def _start_state(model: Model, theta0, omega_ratio, prestretch, reduced):
    return (initial_reduced if reduced else initial_full)(model, theta0, omega_ratio, prestretch)


def _refine_crossings(system: EventSystem, tau_end, y0, *, direction, both, max_points, n_samples, solver, rtol, atol, max_steps):
    """Detect-then-refine: sign changes on a sample grid, each refined by a short solve."""
    ts = jnp.linspace(0.0, tau_end, n_samples)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(system.field), solver, t0=0.0, t1=tau_end, dt0=None, y0=y0, args=None,
        saveat=diffrax.SaveAt(ts=ts), stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps, throw=False,
    )
    xis = jax.vmap(system.xi)(sol.ys)
    a, b = xis[:, 0], xis[:, 2]
    a0, a1 = a[:-1], a[1:]
    down = (a0 > 0) & (a1 <= 0)
    up = (a0 < 0) & (a1 >= 0)
    cross = (down | up) if both else jnp.where(direction < 0, down, up)
    cross = cross & ((b[:-1] > 0) | (b[1:] > 0))
    n_cross = jnp.sum(cross)
    (idx,) = jnp.nonzero(cross, size=max_points, fill_value=0)
    valid = jnp.arange(max_points) < jnp.minimum(n_cross, max_points)

    def refine(k):
        start = jax.tree_util.tree_map(lambda u: u[k], sol.ys)
        t_lo = ts[k]
        t_hi = ts[jnp.minimum(k + 2, n_samples - 1)]
        s = jnp.sign(a[k])
        seg = segment(system, t_lo, start, t_hi, (s, s * a[k], jnp.asarray(1.0)), solver=solver, rtol=rtol, atol=atol, max_steps=max_steps)
        yf = jax.tree_util.tree_map(lambda u: u[-1], seg.ys)
        return seg.ts[-1], yf, event_ok(seg.result) & seg.event_mask

    t_c, y_c, found = jax.vmap(refine)(idx)
    xi_c = jax.vmap(system.xi)(y_c)
    good = valid & found & (xi_c[:, 2] > 0)
    # crossings that failed to refine are dropped; compact the good ones to the front
    order = jnp.argsort(~good, stable=True)
    t_c, xi_c, good_sorted = t_c[order], xi_c[order], good[order]
    count = jnp.sum(good)
    solve_ok = event_ok(sol.result) & jnp.all(found | ~valid)
    return t_c, xi_c, good_sorted, count, n_cross <= max_points, solve_ok


@eqx.filter_jit
def _points_impl(rho, kappa, theta0, omega_ratio, tau_end, *, situation, options, direction, method, max_points, n_samples, max_steps,
                 max_segments, sequential):
    model = options.model_for(rho, kappa, situation)
    reduced = options.model == "reduced"
    system = EventSystem(model, reduced, 0, False)
    both = direction == 0
    d = jnp.asarray(-1.0 if direction == 0 else float(direction))
    solver, rtol, atol = options.diffrax_solver(), options.rtol, options.atol

    def one(th, w):
        y0 = _start_state(model, th, w, options.prestretch, reduced)
        if method == "restart":
            xi0 = system.xi(y0)
            c = restart_loop(system, 0.0, y0, tau_end, direction=d, both=both, max_points=max_points,
                             max_segments=max_segments, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                             skip_start=(xi0[0] == 0.0))
            xi_c = jax.vmap(system.xi)(c.state_buf)
            good = jnp.arange(max_points) < c.count
            return c.t_buf, xi_c, good, c.count, c.reached_end, ~c.failed
        return _refine_crossings(system, tau_end, y0, direction=d, both=both, max_points=max_points, n_samples=n_samples,
                                 solver=solver, rtol=rtol, atol=atol, max_steps=max_steps)

    return over_starts(one, theta0, omega_ratio, sequential=sequential)


def poincare_points(
    params: FormationParams,
    situation,
    theta0: Float[ArrayLike, "*batch"],
    omega_ratio: Float[ArrayLike, "*batch"],
    options: RunOptions | None = None,
    *,
    direction: int = -1,
    max_points: int = 64,
    method: str = "refine",
    samples_per_orbit: int = 256,
    **settings,
) -> SectionCrossings:
    """Every crossing of the situation's Poincaré section (docs/model.md §6) within the horizon.

    Starts from the initial condition of docs/model.md §4 (``theta0`` rad,
    ``omega_ratio = omega0/Omega``; arrays broadcast to a batch) and returns the crossings
    with ``tau`` in ``(0, 2 pi orbits]`` (a start on the section is not itself counted),
    located to solver precision, in SI section coordinates.

    **Arguments:**
    - ``options`` (`RunOptions`) and ``**settings``: horizon, model (default
      ``"reduced"``: 4 states, mother held; ``"full"``: 18 states with ``mother``,
      ``control``, ``gains``), start, tension law, solver (default Tsit5 at rtol and atol
      1e-10) and step budget (default `map_max_steps`).
    - ``direction``: ``-1`` (``a`` decreasing, default), ``+1`` or ``0`` (both).
    - ``max_points``: size of the outputs; ``complete`` says whether all crossings fitted.
    - ``method``: ``"refine"`` (detect on ``samples_per_orbit`` samples, refine each) or
      ``"restart"`` (an event-ended solve per crossing); see the module docstring.

    Returns a `SectionCrossings`; failures come back as ``success = False``, never raised.
    """
    require_circular(params, "poincare_points")
    require_symmetric(params, "poincare_points", "the reduced 4-state model: S1's motion, with S2 its mirror image")
    options = run_options(options, settings, **POINTS_DEFAULTS)
    sit = get_situation(situation)
    direction = check_direction(direction)
    max_points = check_int("max_points", max_points)
    check_choice("method", method, METHODS)
    samples_per_orbit = check_int("samples_per_orbit", samples_per_orbit, 8)
    theta0 = check_array_finite("theta0", theta0)
    omega_ratio = check_array_finite("omega_ratio", omega_ratio)
    theta0, omega_ratio = jnp.broadcast_arrays(theta0, omega_ratio)
    shape = theta0.shape
    max_steps = map_max_steps(options.orbits, options.rtol) if options.max_steps is None else options.max_steps
    t_c, xi_c, good, count, complete, ok = _points_impl(
        params.rho, params.kappa, theta0.reshape(-1), omega_ratio.reshape(-1), jnp.asarray(options.tau1), situation=sit, options=options,
        direction=direction, method=method, max_points=max_points,
        n_samples=int(math.ceil(samples_per_orbit * options.orbits)) + 1, max_steps=max_steps,
        max_segments=4 * max_points + 8, sequential=sequential_on_cpu() and method == "restart",
    )
    M = jnp.asarray(section_matrix(params, sit))
    pts = jnp.where(good[..., None], xi_c @ M.T, jnp.nan)
    W = params.orbit_rate_rad_s
    dirs = jnp.where(good, jnp.sign(xi_c[..., 1]), 0).astype(int)
    return SectionCrossings(
        t_s=jnp.where(good, t_c / W, jnp.nan).reshape(shape + (max_points,)),
        points=pts.reshape(shape + (max_points, 3)),
        directions=dirs.reshape(shape + (max_points,)),
        count=count.reshape(shape),
        complete=complete.reshape(shape),
        success=ok.reshape(shape),
    )


# ----------------------------------------------------------------------------------------
# the map and its exact Jacobian
# ----------------------------------------------------------------------------------------
def embed_section_point(x):
    """Internal section coordinates ``(a', b, b')`` -> ``xi = (0, a', b, b')``."""
    return jnp.concatenate([jnp.zeros((1,), x.dtype), x])


SECTION_EMBEDDING = np.eye(4)[:, 1:]
"""``(4, 3)`` embedding ``E`` of the internal section coordinates ``(a', b, b')``."""


def return_map(model: Model, x, direction, *, tangent, kink_events, solver, rtol, atol, max_steps, horizon, with_jacobian=True):
    """Poincaré map in internal section coordinates ``x = (a', b, b')`` (L0 unit), one sample.

    Returns ``(P(x), DP (3, 3) or None, return time tau, ok)``. ``DP`` by P20–P22:
    ``DP = [(I - f n^T/(n.f)) Phi E]_{rows 1..3}``.
    """
    xi0 = embed_section_point(x)
    use_var = with_jacobian and tangent == "variational"
    system = EventSystem(model, True, 3 if use_var else 0, kink_events)
    state0 = (xi0, jnp.asarray(SECTION_EMBEDDING)) if use_var else xi0
    c = restart_loop(system, 0.0, state0, horizon, direction=direction, both=False, max_points=1, max_segments=100000,
                     solver=solver, rtol=rtol, atol=atol, max_steps=max_steps, skip_start=True)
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
            sol = diffrax.diffeqsolve(
                diffrax.ODETerm(lambda t, y, args: reduced_vector_field(t, y, model)), solver, t0=0.0,
                t1=tau_fixed, dt0=None, y0=embed_section_point(u), saveat=diffrax.SaveAt(t1=True),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol), max_steps=max_steps,
                adjoint=diffrax.ForwardMode(), throw=False,
            )
            return sol.ys[-1]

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
    ``success`` (...): the crossing was found.
    """

    image: Float[Array, "... 3"]
    jacobian: Float[Array, "... 3 3"]
    return_time_s: Float[Array, "..."]
    success: Bool[Array, "..."]


@eqx.filter_jit
def _map_impl(rho, kappa, x, *, situation, options, direction, tangent, kink_events, with_jacobian, max_steps, horizon, sequential):
    model = options.model_for(rho, kappa, situation)
    d = jnp.asarray(float(direction))
    solver = options.diffrax_solver()

    def one(u):
        Px, DP, tau, ok = return_map(model, u, d, tangent=tangent, kink_events=kink_events, solver=solver, rtol=options.rtol,
                                     atol=options.atol, max_steps=max_steps, horizon=horizon, with_jacobian=with_jacobian)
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
    atol 1e-11) and step budget (default `map_max_steps` of the horizon); the model is
    the reduced one (mother held).
    """
    require_circular(params, "poincare_map")
    require_symmetric(params, "poincare_map", "the reduced 4-state model: S1's motion, with S2 its mirror image")
    options = reduced_map_options(run_options(options, settings, **MAP_DEFAULTS), "poincare_map")
    sit = get_situation(situation)
    direction = check_direction(direction, allow_both=False)
    check_choice("kink", kink, KINKS)
    check_choice("tangent", tangent, TANGENTS)
    if tangent == "jacfwd" and kink == "events":
        raise ValueError("tangent='jacfwd' differentiates one fixed-duration solve and cannot restart at kinks; use kink='step' (or tangent='variational')")
    horizon_orbits = check_positive("horizon_orbits", horizon_orbits)
    point = check_array_finite("point", point)
    if point.ndim < 1 or point.shape[-1] != 3:
        raise ValueError(f"point must have shape (..., 3) (section coordinates {sit.section_coordinates}), got shape {point.shape}")
    M = section_matrix(params, sit)
    Minv = np.linalg.pinv(M)  # (4, 3), row 0 zero
    x = jnp.asarray(point).reshape(-1, 3) @ jnp.asarray(Minv[1:, :]).T  # internal (a', b, b')
    max_steps = map_max_steps(horizon_orbits, options.rtol) if options.max_steps is None else options.max_steps
    Px, DP, tau, ok = _map_impl(
        params.rho, params.kappa, x, situation=sit, options=options, direction=direction, tangent=tangent,
        kink_events=(kink == "events"), with_jacobian=bool(jacobian), max_steps=max_steps, horizon=jnp.asarray(2.0 * math.pi * horizon_orbits),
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
