"""The Poincaré section of docs/model.md §6: its coordinates, and every crossing of a run.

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

Locating crossings: ``method="restart"`` (an event-ended segment per crossing, restarted
from the located state, until the horizon) or ``method="refine"`` (one solve sampled on a
fine grid; each sign change refined by a short event-ended solve from the sample before
it). Either way a crossing is the root of the solver's dense interpolant, located to the
solver's precision. ``refine`` assumes that two crossings of ``a = 0`` are more than one
sample interval apart (default 256 samples per orbit: spin rates up to about 100 Omega).

The map of a section point to the next crossing and its exact Jacobian:
`ltsf_jax.analyses.poincare`.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ..core.validation import check_array_finite, check_choice, check_int
from ..physics.dynamics import require_symmetric
from ..physics.initial import initial_state
from ..physics.orbit import require_circular
from ..physics.params import FormationParams
from ..physics.situations import get_situation
from ..solvers.events import EventSystem, event_ok, over_starts, restart_loop, segment, sequential_on_cpu
from ..solvers.options import RunOptions
from ..solvers.record import resolve_diffrax
from ..solvers.solve import SolveConfig, saved

DIRECTIONS = (-1, 0, 1)
METHODS = ("refine", "restart")
POINTS_DEFAULTS = dict(model="reduced", solver="tsit5", rtol=1e-10, atol=1e-10)
"""`poincare_points`' defaults for the `RunOptions` fields left ``None``."""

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
        raise ValueError(
            f"direction must be one of {allowed} (-1: a decreasing, +1: increasing, 0: both), got "
            f"{direction!r}"
        )
    return int(direction)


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
    - ``options``: the runs' `RunOptions`, every setting resolved.
    """

    t_s: Float[Array, "... p"]
    points: Float[Array, "... p 3"]
    directions: Int[Array, "... p"]
    count: Int[Array, ...]
    complete: Bool[Array, ...]
    success: Bool[Array, ...]
    options: RunOptions | None = eqx.field(static=True, default=None)


def _refine_crossings(
    system: EventSystem, tau_end, y0, config: SolveConfig, *, direction, both, max_points, n_samples
):
    """Detect-then-refine: sign changes on a sample grid, each refined by a short solve."""
    ts = jnp.linspace(0.0, tau_end, n_samples)
    sol = config.diffeqsolve(system.field, y0, 0.0, tau_end, saveat=diffrax.SaveAt(ts=ts))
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
        seg = segment(system, t_lo, start, t_hi, (s, s * a[k], jnp.asarray(1.0)), config)
        ts_seg, ys_seg = saved(seg)
        yf = jax.tree_util.tree_map(lambda u: u[-1], ys_seg)
        assert seg.event_mask is not None  # the segment's solve has an event
        return ts_seg[-1], yf, event_ok(seg.result) & seg.event_mask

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
def _points_impl(
    model,
    theta0,
    omega_ratio,
    tau_end,
    config,
    *,
    reduced,
    start,
    direction,
    method,
    max_points,
    n_samples,
    max_segments,
    sequential,
):
    system = EventSystem(model, reduced, 0, False)
    both = direction == 0
    d = jnp.asarray(-1.0 if direction == 0 else float(direction))

    def one(th, w):
        y0 = initial_state(model, th, w, start, reduced)
        if method == "restart":
            xi0 = system.xi(y0)
            c = restart_loop(
                system,
                0.0,
                y0,
                tau_end,
                config,
                direction=d,
                both=both,
                max_points=max_points,
                max_segments=max_segments,
                skip_start=(xi0[0] == 0.0),
            )
            xi_c = jax.vmap(system.xi)(c.state_buf)
            good = jnp.arange(max_points) < c.count
            return c.t_buf, xi_c, good, c.count, c.reached_end, ~c.failed
        return _refine_crossings(
            system, tau_end, y0, config, direction=d, both=both, max_points=max_points, n_samples=n_samples
        )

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
      1e-10) and step budget (default: twice
      `ltsf_jax.solvers.budget.default_max_steps` of the horizon).
    - ``direction``: ``-1`` (``a`` decreasing, default), ``+1`` or ``0`` (both).
    - ``max_points``: size of the outputs; ``complete`` says whether all crossings fitted.
    - ``method``: ``"refine"`` (detect on ``samples_per_orbit`` samples, refine each) or
      ``"restart"`` (an event-ended solve per crossing); see the module docstring.

    Returns a `SectionCrossings`; failures come back as ``success = False``, never raised.
    """
    require_circular(params, "poincare_points")
    require_symmetric(
        params, "poincare_points", "the reduced 4-state model: S1's motion, with S2 its mirror image"
    )
    record = resolve_diffrax(params, situation, options, settings, defaults=POINTS_DEFAULTS, budget=2)
    sit, orbits = record.situation, record.options.orbits
    direction = check_direction(direction)
    max_points = check_int("max_points", max_points)
    check_choice("method", method, METHODS)
    samples_per_orbit = check_int("samples_per_orbit", samples_per_orbit, 8)
    theta0 = check_array_finite("theta0", theta0)
    omega_ratio = check_array_finite("omega_ratio", omega_ratio)
    theta0, omega_ratio = jnp.broadcast_arrays(theta0, omega_ratio)
    shape = theta0.shape
    t_c, xi_c, good, count, complete, ok = _points_impl(
        record.model,
        theta0.reshape(-1),
        omega_ratio.reshape(-1),
        jnp.asarray(record.tau1),
        record.solve,
        reduced=record.reduced,
        start=record.start,
        direction=direction,
        method=method,
        max_points=max_points,
        n_samples=int(math.ceil(samples_per_orbit * orbits)) + 1,
        max_segments=4 * max_points + 8,
        sequential=sequential_on_cpu() and method == "restart",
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
        options=record.options,
    )


def embed_section_point(x):
    """Internal section coordinates ``(a', b, b')`` -> ``xi = (0, a', b, b')``."""
    return jnp.concatenate([jnp.zeros((1,), x.dtype), x])


SECTION_EMBEDDING = np.eye(4)[:, 1:]
"""``(4, 3)`` embedding ``E`` of the internal section coordinates ``(a', b, b')``."""
