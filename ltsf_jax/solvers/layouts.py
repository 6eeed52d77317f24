"""State layouts of the batched loop: the same model on fewer or differently arranged components.

A layout (`StateLayout`) is a vector field on a tuple of component arrays (structure of
arrays: under ``vmap`` each component is one contiguous array over the lanes) with its
observables, Jacobi integral and the maps to and from the full ``(2, 3, 3)`` state:

- `full_layout`: the 18 components of the full model (docs/model.md §1, §3);
- `in_plane_layout`: the 12 in-plane components, exact wherever the motion stays in the
  situation's plane (situation 1, or the ideal constraint);
- `held_pair_layout`: with the mother held and the ideal constraint, S1 and S2 as two
  independent reduced problems (docs/model.md §5), exact;
- `graph_layout`: tethers with mass, every body of the formation's graph (docs/model.md §10);
- `orbiting_layout`: under J2 or drag, the full model's 18 components and O's inertial
  position and velocity, integrated with them (docs/model.md §13).

`layout_for` picks the smallest exact one. `splitting_parts` builds the kicks and exact
Coriolis flights of `ltsf_jax.solvers.stepper.splitting_step` for a layout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from ..physics.beads import graph_acceleration, graph_jacobi_components, slack_segments
from ..physics.dynamics import (
    Model,
    angle_rate_components,
    component_along,
    full_components,
    full_field_components,
    plane_to_3d,
    reduced_field_components,
    rest_lengths,
    stack_full,
)
from ..physics.jacobi import jacobi_components, reduced_jacobi_components
from ..physics.local_frame import orbiting_field_components
from ..physics.tether import in_dtype_of
from .backend import OwnBuffer
from .elementary import arctan2


class StateLayout(NamedTuple):
    """A state layout for the loop: vector field, observables and Jacobi integral.

    States are tuples of component arrays (structure of arrays): under ``vmap`` every
    component is contiguous over the lanes, and each step is a few elementwise kernels.
    ``accelerations``: the positions in the field's output that are accelerations;
    ``copies``: ``{output position: state position}`` for the others, which are the
    state's velocities as they are. ``count``: the element count of the error
    norm (that of the full 18-state model for the in-plane layout, whose dropped
    components are exactly zero, so both take the same steps). ``coriolis``: pairs
    ``(i, k)`` of state positions of the velocities that the Coriolis term turns,
    ``(v_i, v_k)' = (2 v_k, -2 v_i)`` (P7: ``v_i`` along x, ``v_k`` along z); the rest of
    the acceleration depends on the positions only (for `splitting_step`). ``full``: the
    loop's state as the satellites' full ``(2, 3, 3)`` state (the inverse of ``state``, but
    for a graph's beads).
    """

    field: Callable
    # (tau, y) -> (alpha, alpha', (d01/L1, d02/L2), tilt, slack): rad, Omega, each tether's rest length
    # at tau (a reel's, docs/model.md §11), the larger |sin| of the tethers' angles out of the plane (the
    # Python 0.0 for a layout that keeps the plane), and whether a tether is slack (massless: d < L; with
    # beads: any of its segments)
    observe: Callable
    jacobi: Callable  # (tau, y) -> the Jacobi integral, each tether at its rest length at tau
    state: Callable  # full (2, 3, 3) state (a graph's (2, n, 3)) -> the loop's component tuple
    accelerations: tuple
    copies: dict
    count: int | None = None
    coriolis: tuple = ()
    full: Callable | None = None

    def pack(self, f):
        """The part of a field value ``f`` that the loop carries: of a component tuple,
        its accelerations (a stacked array is carried whole)."""
        return tuple(f[i] for i in self.accelerations) if isinstance(f, tuple) else f

    def unpack(self, carried, y):
        """The field value at ``y`` from what `pack` kept (the velocities are ``y``'s own)."""
        if not isinstance(y, tuple):
            return carried
        acc = dict(zip(self.accelerations, carried))
        return tuple(acc[i] if i in acc else y[self.copies[i]] for i in range(len(y)))


def over_rest(dist: list, model: Model, tau) -> list:
    """Each tether's distance over its rest length at ``tau`` (a Python 1.0 for the paper's
    formation: ``dist`` as it is), in ``dist``'s dtype."""
    if model.bodies is None and model.reel is None:
        return dist
    return [d / in_dtype_of(ell, d) for d, ell in zip(dist, rest_lengths(model, tau))]


def full_layout(model: Model) -> StateLayout:
    """The 18 components of the full model, in the order of `full_components`."""
    sit = model.situation
    normal = next(k for k in range(3) if not (sit.e_a[k] or sit.e_b[k]))

    def observe(tau, c):
        rel = [[c[9 * p + 3 + k] - c[9 * p + k] for k in range(3)] for p in range(2)]  # S1 - S0, pos/vel
        alpha, omega = angle_rate_components(
            *(component_along(rel[p], e) for e in (sit.e_a, sit.e_b) for p in range(2)), arctan2=arctan2
        )
        dist = [jnp.sqrt(sum((c[3 * b + k] - c[k]) ** 2 for k in range(3))) for b in (1, 2)]
        tilt = jnp.maximum(*(jnp.abs(c[3 * b + normal] - c[normal]) / d for b, d in zip((1, 2), dist)))
        ratio = over_rest(dist, model, tau)
        return alpha, omega, ratio, tilt, (ratio[0] < 1.0) | (ratio[1] < 1.0)

    jacobi = lambda tau, c: jacobi_components(c, model, tau)
    # with the ideal constraint on x or z, the constrained velocity stays 0 and so does its turn
    turns = model.control == "none" or sit.suppressed_axis is None
    coriolis = tuple((9 + 3 * b, 11 + 3 * b) for b in range(3)) if turns else ()
    return StateLayout(
        full_field_components,
        observe,
        jacobi,
        full_components,
        tuple(range(9, 18)),
        {i: i + 9 for i in range(9)},
        coriolis=coriolis,
        full=stack_full,
    )


def in_plane_layout(model: Model) -> StateLayout:
    """The full model on the 12 in-plane components (positions and velocities of S0, S1, S2).

    Exact for in-plane starts (every start of `ltsf_jax.physics.initial.initial_full`) when the
    out-of-plane acceleration of an in-plane state is zero: in situation 1 (tidal,
    Coriolis and tether forces all lie in the orbital plane) and under the ideal
    constraint. The dropped components enter the full-model functions as the Python
    constant 0.0, so XLA removes the arithmetic on them.
    """
    full = full_layout(model)
    normal = next(k for k in range(3) if not (model.situation.e_a[k] or model.situation.e_b[k]))
    kept = tuple(i for i in range(18) if i % 3 != normal)
    where = {i: j for j, i in enumerate(kept)}
    expand = lambda c: tuple(c[where[i]] if i in where else 0.0 for i in range(18))
    compress = lambda c: tuple(c[i] for i in kept)
    return StateLayout(
        lambda tau, c, model: compress(full.field(tau, expand(c), model)),
        lambda tau, c: tuple(
            0.0 if i == 3 else u for i, u in enumerate(full.observe(tau, expand(c)))
        ),  # no tilt
        lambda tau, c: full.jacobi(tau, expand(c)),
        lambda y0: compress(full.state(y0)),
        tuple(where[i] for i in full.accelerations if i in where),
        {where[i]: where[j] for i, j in full.copies.items() if i in where},
        18,
        tuple((where[i], where[k]) for i, k in full.coriolis if i in where and k in where),
        lambda c: stack_full(tuple(jnp.zeros_like(c[0]) if isinstance(u, float) else u for u in expand(c))),
    )


def held_pair_layout(model: Model) -> StateLayout:
    """Mother held with the ideal constraint: S1 and S2 are two independent reduced problems.

    Exact (docs/model.md §5): with S0 fixed, each sub-satellite feels only its own tether, the
    tidal field and Coriolis; the state is S1's ``(a, a', b, b')`` then S2's, each started
    from its own (mirrored) initial condition.
    """
    sit = model.situation

    def state(y):
        rel = y[:, 1:, :] - y[:, :1, :]  # (pos/vel, S1/S2, xyz)
        return tuple(
            component_along(rel[p, i], e) for i in range(2) for e in (sit.e_a, sit.e_b) for p in range(2)
        )

    def field(tau, xi, model):
        return reduced_field_components(tau, xi[:4], model) + reduced_field_components(
            tau, xi[4:], model, tether=1
        )

    def observe(tau, xi):
        alpha, omega = angle_rate_components(*xi[:4], arctan2=arctan2)
        ratio = over_rest([jnp.hypot(xi[4 * i], xi[4 * i + 2]) for i in range(2)], model, tau)
        return alpha, omega, ratio, 0.0, (ratio[0] < 1.0) | (ratio[1] < 1.0)  # in the plane: no tilt

    def full(xi):  # S0 at rest at the origin (`ltsf_jax.physics.initial`), as in `reduced_to_full`
        r = [plane_to_3d(xi[4 * i], xi[4 * i + 2], sit) for i in range(2)]
        v = [plane_to_3d(xi[4 * i + 1], xi[4 * i + 3], sit) for i in range(2)]
        at_rest = jnp.zeros_like(r[0])
        return jnp.stack([jnp.stack([at_rest, *r]), jnp.stack([at_rest, *v])])

    jacobi = lambda tau, xi: (
        reduced_jacobi_components(xi[:4], model, tau=tau) + reduced_jacobi_components(xi[4:], model, 1, tau)
    )
    coriolis = (
        ((1, 3), (5, 7)) if (sit.e_a, sit.e_b) == ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)) else ()
    )  # the x-z plane
    return StateLayout(
        field, observe, jacobi, state, (1, 3, 5, 7), {0: 1, 2: 3, 4: 5, 6: 7}, coriolis=coriolis, full=full
    )


def graph_layout(model: Model, in_plane: bool) -> StateLayout:
    """Tethers with mass (docs/model.md §10): every body of the formation's graph, as six
    components (positions x, y, z, then velocities), each an array over the bodies; with
    ``in_plane`` (exact where `in_plane_layout` is) the four in the situation's plane.

    Observed on the satellites as the massless layouts are (S1's angle about S0, each
    satellite's distance from S0 over its tether's rest length), but for the slack: a
    tether is slack where any of its segments is (`ltsf_jax.physics.beads.slack_segments`).
    ``full`` gives the satellites' ``(2, 3, 3)`` state (the beads' is not kept).
    """
    sit, graph = model.situation, model.graph
    assert graph is not None  # `layout_for` picks this layout for a model with a graph
    normal = next(k for k in range(3) if not (sit.e_a[k] or sit.e_b[k]))
    axes = tuple(k for k in range(3) if not (in_plane and k == normal))
    m = len(axes)

    def expand(c):  # -> (r, v) as three components each, a dropped one the Python 0.0
        r, v = [0.0] * 3, [0.0] * 3
        for j, k in enumerate(axes):
            r[k], v[k] = c[j], c[m + j]
        return r, v

    def field(tau, c, model):
        r, v = expand(c)
        acc = graph_acceleration(tau, r, v, model)
        return tuple(c[m:]) + tuple(acc[k] for k in axes)

    rest = [graph.tether_rest(i) for i in range(2)]

    def observe(tau, c):  # tethers with mass have no reel (docs/model.md §11)
        r, v = expand(c)
        about_s0 = lambda w, b: [0.0 if isinstance(u, float) else u[b] - u[0] for u in w]  # body b - S0
        rel = [about_s0(r, 1), about_s0(v, 1)]
        alpha, omega = angle_rate_components(
            *(component_along(rel[p], e) for e in (sit.e_a, sit.e_b) for p in range(2)), arctan2=arctan2
        )
        sep = [about_s0(r, b) for b in (1, 2)]
        dist = [jnp.sqrt(sum(x * x for x in d)) for d in sep]
        tilt = 0.0 if in_plane else jnp.maximum(*(jnp.abs(d[normal]) / u for d, u in zip(sep, dist)))
        ratio = [d / in_dtype_of(ell, d) for d, ell in zip(dist, rest)]
        return alpha, omega, ratio, tilt, slack_segments(r, graph)

    def full(c):
        r, v = expand(c)
        zero = jnp.zeros_like(c[0][:3])
        body = lambda w: jnp.stack([zero if isinstance(u, float) else u[:3] for u in w], -1)  # S0, S1, S2
        return jnp.stack([body(r), body(v)])

    turns = model.control == "none" or sit.suppressed_axis is None  # as in `full_layout`
    coriolis = ((m + axes.index(0), m + axes.index(2)),) if turns and 0 in axes and 2 in axes else ()
    return StateLayout(
        field,
        observe,
        lambda tau, c: graph_jacobi_components(*expand(c), model),
        lambda y0: tuple(y0[0][:, k] for k in axes) + tuple(y0[1][:, k] for k in axes),
        tuple(range(m, 2 * m)),
        {j: m + j for j in range(m)},
        6 * graph.bodies,  # the full graph state's count, as `in_plane_layout` takes the full one's
        coriolis,
        full,
    )


def orbiting_layout(model: Model) -> StateLayout:
    """The full model's 18 components then O's inertial ``R``, ``V`` (docs/model.md §13,
    `ltsf_jax.physics.local_frame`): no reduction is exact once the frame turns out of the plane."""
    env = model.environment
    assert env is not None, "orbiting_layout needs a model with an environment"
    full = full_layout(model)
    start = tuple(env.orbit0.reshape(-1))

    def state(y0):
        c = full_components(y0)
        return c + tuple(jnp.zeros_like(c[0]) + u for u in start)

    return StateLayout(
        orbiting_field_components,
        lambda tau, c: full.observe(tau, c[:18]),
        lambda tau, c: full.jacobi(tau, c[:18]),  # NaN: nothing is conserved (§13.4)
        state,
        tuple(range(9, 18)) + (21, 22, 23),
        {i: i + 9 for i in range(9)} | {18: 21, 19: 22, 20: 23},
        full=lambda c: stack_full(c[:18]),
    )


def layout_for(model: Model, *, reduce_held: bool, reduce_plane: bool, stacked: bool) -> StateLayout:
    """The layout for ``model``; ``stacked``: one ``(n_state,)`` array instead of a tuple.

    Batched (`run_queue`), the tuple gives each component its own contiguous lane array;
    for one unbatched run the stacked array keeps the kernels few (`benchmarks/README.md`).
    """
    ideal = model.control == "ideal" or model.situation.suppressed_axis is None
    if model.environment is not None:
        layout = orbiting_layout(model)
    elif model.graph is not None:
        layout = graph_layout(model, in_plane=reduce_plane and ideal)
    elif reduce_held and model.mother_held and ideal:
        layout = held_pair_layout(model)
    elif reduce_plane and ideal:
        layout = in_plane_layout(model)
    else:
        layout = full_layout(model)
    if not stacked:
        return layout
    full = layout.full
    assert full is not None  # every layout above maps back to the full state
    return layout._replace(
        field=lambda tau, y, model: jnp.stack(layout.field(tau, tuple(y), model)),
        observe=lambda tau, y: layout.observe(tau, tuple(y)),
        jacobi=lambda tau, y: layout.jacobi(tau, tuple(y)),
        state=lambda y0: jnp.stack(layout.state(y0)),
        full=lambda y: full(tuple(y)),
    )


def buffered_field(layout: StateLayout, own: OwnBuffer) -> Callable:
    """The layout's field with each acceleration in its own buffer (`OwnBuffer`), so
    that a Runge–Kutta stage reads the earlier stages' accelerations instead of
    recomputing them."""

    def field(tau, y, model):
        k = layout.field(tau, y, model)
        if not isinstance(k, tuple):
            return k
        return tuple(own(u) if i in layout.accelerations else u for i, u in enumerate(k))

    return field


class SplittingParts(NamedTuple):
    """The three parts `ltsf_jax.solvers.stepper.splitting_step` takes, for a tuple layout."""

    kick_field: Callable
    kick: Callable
    flight: Callable


def splitting_parts(layout: StateLayout, model: Model, dt, scheme, own: OwnBuffer) -> SplittingParts:
    """Kicks by the velocity-free acceleration (the field at zero velocity: tidal, tether and
    ideal-constraint terms, docs/model.md §1, §3) and exact Coriolis flights of ``a_k dt``: turned
    velocities rotate by ``2 a_k dt``, their positions advance by the integral of that.

    For XLA's CPU kernels (one per lane array, `OwnBuffer`): a flight's new velocities get
    their own buffers, and its positions are written with them as
    ``x + (sin 2u / 2) v' - sin^2 u J v'`` (``u = a_k dt``, ``J (v_x, v_z) = (v_z, -v_x)``),
    the same integral as ``x + (sin 2u / 2) v + sin^2 u J v`` with the kicked velocities
    ``v = (cos 2u - sin 2u J) v'``. So a position's kernel reads three arrays instead of
    five, and only the next velocities' kernels read the kick field, which XLA then
    computes inside them (`benchmarks/README.md`)."""
    velocities = set(layout.accelerations)
    position_of = {j: i for i, j in layout.copies.items()}
    turned = {j: (p, q) for p, q in layout.coriolis for j in (p, q)}
    h = [a * dt for a in scheme[1]]
    cos2, sin2 = [jnp.cos(2.0 * u) for u in h], [jnp.sin(2.0 * u) for u in h]
    half_sin2, sin_sq = [0.5 * u for u in sin2], [jnp.sin(u) ** 2 for u in h]  # int_0^u of cos 2s, sin 2s

    def kick_field(tau, y):
        g = layout.field(tau, tuple(0.0 if i in velocities else u for i, u in enumerate(y)), model)
        return tuple(
            g[i] for i in layout.accelerations
        )  # unbuffered: only the next kick's velocities read them

    def kick(y, g, w):
        acc = dict(zip(layout.accelerations, g))
        return tuple(u + w * acc[i] if i in acc else u for i, u in enumerate(y))

    def flight(y, k):
        out = list(y)
        for j in position_of:  # the new velocities, each in its own buffer
            p, q = turned.get(j, (j, None))
            out[j] = own(
                y[j]
                if q is None
                else y[p] * cos2[k] + y[q] * sin2[k]
                if j == p
                else -y[p] * sin2[k] + y[q] * cos2[k]
            )
        for j, i in position_of.items():  # the positions, from the new velocities
            p, q = turned.get(j, (j, None))
            if q is None:
                out[i] = y[i] + h[k] * out[j]
            else:
                out[i] = y[i] + (
                    out[p] * half_sin2[k] - out[q] * sin_sq[k]
                    if j == p
                    else out[q] * half_sin2[k] + out[p] * sin_sq[k]
                )
        return tuple(out)

    return SplittingParts(kick_field, kick, flight)
