"""A run that keeps only its diagnostics: the loop behind `ltsf_jax.sweep`.

Instead of saving a trajectory, the loop steps an embedded Runge–Kutta pair (Tsit5 by
default, unrolled by `ltsf_jax.stepper.erk_step`) with an integral step-size controller
(the same rule as ``diffrax.PIDController`` with its default coefficients: RMS error
norm, safety 0.9, factor in [0.2, 10]), or a fixed-step symplectic splitting
(``solver="blanes_moan4"``: `ltsf_jax.stepper.splitting_step`, the Coriolis rotation
exact), and folds every accepted state into `ltsf_jax.classify.Diagnostics`. Memory per
run is a few scalars. `run_diagnostics` is
the one-sample loop; `run_queue` runs a batch of them on a fixed number of ``vmap``-ed
lanes, each lane taking the next run of the queue when its run ends.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .classify import SOLVE_MAX_STEPS, SOLVE_OK, SOLVE_STEP_UNDERFLOW, Diagnostics
from .dynamics import (
    Model,
    angle_rate_components,
    component_along,
    full_components,
    full_field_components,
    jacobi_components,
    make_model,
    plane_to_3d,
    reduced_field_components,
    reduced_jacobi_components,
    stack_full,
)
from .elementary import arctan2
from .initial import initial_full
from .integrate import check_finite, check_orbits, default_max_steps
from .params import FormationParams
from .stepper import BLANES_MOAN_6B, erk_step, rms_error_ratio, splitting_step

_SAFETY, _FACTOR_MIN, _FACTOR_MAX = 0.9, 0.2, 10.0
CPU_LANES = 256  # at most this many concurrent lanes of `run_queue` on a CPU by default
CPU_LANES_FIXED_STEP = 1024  # the same for a splitting solver, whose runs all take the same steps
# name -> (tableau, order used by the controller: that of the error estimate + 1)
TABLEAUS = {
    "tsit5": (diffrax.Tsit5.tableau, 5),
    "dopri5": (diffrax.Dopri5.tableau, 5),
    "dopri8": (diffrax.Dopri8.tableau, 8),
}
# name -> (kick weights, flight weights) of a fixed-step splitting (`ltsf_jax.stepper`)
SPLITTINGS = {"blanes_moan4": BLANES_MOAN_6B}
SOLVERS = tuple(TABLEAUS) + tuple(SPLITTINGS)


class LoopSettings(eqx.Module):
    """Static settings of the diagnostic loop (tolerances on the L0-unit state).

    ``reduce_held``: with the mother held and the ideal constraint, integrate S1 and S2 as
    two independent 4-state problems (exact, about 2x cheaper) instead of 18 states.
    ``reduce_plane``: otherwise, where the motion stays in the situation's plane exactly
    (situation 1, or the ideal constraint), integrate the 12 in-plane components.
    ``solver``: an adaptive pair of `TABLEAUS` (``rtol``, ``atol`` set its steps) or a
    fixed-step splitting of `SPLITTINGS`, which takes ``steps_per_orbit`` steps per
    ``2 pi`` of ``tau`` (the horizon's count rounded up; it needs ``control`` "ideal" or
    "none": its kicks must not depend on the velocities).
    ``lanes``: concurrent lanes of a batched run (`run_queue`); it sets the speed, not the
    arithmetic of a run. Default ``None``: on a CPU, a quarter of the batch's runs within
    [64, `CPU_LANES`] (fewer lanes idle less at the end of the queue, more lanes spread the
    loop's fixed cost per step; measured best on 512 to 4096 runs, `benchmarks/README.md`;
    `CPU_LANES_FIXED_STEP` for a splitting, see `default_lanes`);
    every run of the batch at once on an accelerator.
    """

    rtol: float = eqx.field(static=True, default=1e-8)
    atol: float = eqx.field(static=True, default=1e-9)
    max_steps: int = eqx.field(static=True, default=167936)
    solver: str = eqx.field(static=True, default="tsit5")
    steps_per_orbit: int = eqx.field(static=True, default=1024)
    reduce_held: bool = eqx.field(static=True, default=True)
    reduce_plane: bool = eqx.field(static=True, default=True)
    lanes: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        for name in ("rtol", "atol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be an integer >= 1, got {self.max_steps!r}")
        if not (self.steps_per_orbit >= 1 and self.steps_per_orbit == int(self.steps_per_orbit)):
            raise ValueError(f"steps_per_orbit must be an integer >= 1, got {self.steps_per_orbit!r}")
        if self.lanes is not None and self.lanes < 1:
            raise ValueError(f"lanes must be None or an integer >= 1, got {self.lanes!r}")


def loop_settings(orbits: float, *, rtol: float = 1e-8, atol: float = 1e-9, max_steps: int | None = None,
                  solver: str = "tsit5", steps_per_orbit: int = 1024) -> LoopSettings:
    """`LoopSettings` from the keywords of the entry points (`diagnose`, `ltsf_jax.sweep`, ...).

    ``max_steps=None``: `ltsf_jax.integrate.default_max_steps` for an adaptive solver, the
    horizon's step count (and a margin of 2) for a splitting.
    """
    if max_steps is None:
        fixed = solver in SPLITTINGS and steps_per_orbit >= 1
        max_steps = math.ceil(orbits * steps_per_orbit) + 2 if fixed else default_max_steps(orbits, rtol)
    return LoopSettings(rtol=float(rtol), atol=float(atol), max_steps=int(max_steps), solver=solver, steps_per_orbit=steps_per_orbit)


def default_lanes(n: int, fixed_step: bool = False) -> int:
    """Concurrent lanes of `run_queue` for ``n`` runs when `LoopSettings.lanes` is None.

    ``fixed_step``: for a splitting solver, up to `CPU_LANES_FIXED_STEP` (no lane waits for
    a longer run there; measured 1.05x / 1.08x faster with 512 / 1024 lanes than with 256,
    2048 no better, `benchmarks/README.md`).
    """
    if jax.default_backend() != "cpu":
        return n
    return min(CPU_LANES_FIXED_STEP if fixed_step else CPU_LANES, max(64, n // 4))


class _System(NamedTuple):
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
    inverse of ``state``, the loop's state as a full ``(2, 3, 3)`` state.
    """

    field: Callable
    observe: Callable  # y -> (alpha, alpha', (d01, d02)) in rad, Omega, L0
    jacobi: Callable
    state: Callable  # full (2, 3, 3) state -> the loop's component tuple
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


def _full_system(model: Model):
    sit = model.situation

    def observe(c):
        rel = [[c[9 * p + 3 + k] - c[9 * p + k] for k in range(3)] for p in range(2)]  # S1 - S0, pos/vel
        alpha, omega = angle_rate_components(*(component_along(rel[p], e) for e in (sit.e_a, sit.e_b) for p in range(2)), arctan2=arctan2)
        dist = [jnp.sqrt(sum((c[3 * b + k] - c[k]) ** 2 for k in range(3))) for b in (1, 2)]
        return alpha, omega, dist

    jacobi = lambda c: jacobi_components(c, model)
    # with the ideal constraint on x or z, the constrained velocity stays 0 and so does its turn
    turns = model.control == "none" or sit.suppressed_axis is None
    coriolis = tuple((9 + 3 * b, 11 + 3 * b) for b in range(3)) if turns else ()
    return _System(full_field_components, observe, jacobi, full_components, tuple(range(9, 18)), {i: i + 9 for i in range(9)},
                   coriolis=coriolis, full=stack_full)


def _in_plane_system(model: Model):
    """The full model on the 12 in-plane components (positions and velocities of S0, S1, S2).

    Exact for in-plane starts (every start of `ltsf_jax.initial.initial_full`) when the
    out-of-plane acceleration of an in-plane state is zero: in situation 1 (tidal,
    Coriolis and tether forces all lie in the orbital plane) and under the ideal
    constraint. The dropped components enter the full-model functions as the Python
    constant 0.0, so XLA removes the arithmetic on them.
    """
    full = _full_system(model)
    normal = next(k for k in range(3) if not (model.situation.e_a[k] or model.situation.e_b[k]))
    kept = tuple(i for i in range(18) if i % 3 != normal)
    where = {i: j for j, i in enumerate(kept)}
    expand = lambda c: tuple(c[where[i]] if i in where else 0.0 for i in range(18))
    compress = lambda c: tuple(c[i] for i in kept)
    return _System(
        lambda tau, c, model: compress(full.field(tau, expand(c), model)),
        lambda c: full.observe(expand(c)),
        lambda c: full.jacobi(expand(c)),
        lambda y0: compress(full.state(y0)),
        tuple(where[i] for i in full.accelerations if i in where),
        {where[i]: where[j] for i, j in full.copies.items() if i in where},
        18,
        tuple((where[i], where[k]) for i, k in full.coriolis if i in where and k in where),
        lambda c: stack_full(tuple(jnp.zeros_like(c[0]) if isinstance(u, float) else u for u in expand(c))),
    )


def _held_pair_system(model: Model):
    """Mother held with the ideal constraint: S1 and S2 are two independent reduced problems.

    Exact (SPEC §5): with S0 fixed, each sub-satellite feels only its own tether, the
    tidal field and Coriolis; the state is S1's ``(a, a', b, b')`` then S2's, each started
    from its own (mirrored) initial condition.
    """
    sit = model.situation

    def state(y):
        rel = y[:, 1:, :] - y[:, :1, :]  # (pos/vel, S1/S2, xyz)
        return tuple(component_along(rel[p, i], e) for i in range(2) for e in (sit.e_a, sit.e_b) for p in range(2))

    def field(tau, xi, model):
        return reduced_field_components(tau, xi[:4], model) + reduced_field_components(tau, xi[4:], model)

    def observe(xi):
        alpha, omega = angle_rate_components(*xi[:4], arctan2=arctan2)
        return alpha, omega, [jnp.hypot(xi[4 * i], xi[4 * i + 2]) for i in range(2)]

    def full(xi):  # S0 at rest at the origin (`ltsf_jax.initial`), as in `reduced_to_full`
        r = [plane_to_3d(xi[4 * i], xi[4 * i + 2], sit) for i in range(2)]
        v = [plane_to_3d(xi[4 * i + 1], xi[4 * i + 3], sit) for i in range(2)]
        at_rest = jnp.zeros_like(r[0])
        return jnp.stack([jnp.stack([at_rest, *r]), jnp.stack([at_rest, *v])])

    jacobi = lambda xi: reduced_jacobi_components(xi[:4], model) + reduced_jacobi_components(xi[4:], model)
    coriolis = ((1, 3), (5, 7)) if (sit.e_a, sit.e_b) == ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)) else ()  # the x-z plane
    return _System(field, observe, jacobi, state, (1, 3, 5, 7), {0: 1, 2: 3, 4: 5, 6: 7}, coriolis=coriolis, full=full)


def _system(model: Model, settings: LoopSettings, stacked: bool) -> _System:
    """The layout for ``model``; ``stacked``: one ``(n_state,)`` array instead of a tuple.

    Batched (`run_queue`), the tuple gives each component its own contiguous lane array;
    for one unbatched run the stacked array keeps the kernels few (measured 4x faster).
    """
    ideal = model.control == "ideal" or model.situation.suppressed_axis is None
    if settings.reduce_held and model.mother_held and ideal:
        system = _held_pair_system(model)
    elif settings.reduce_plane and ideal:
        system = _in_plane_system(model)
    else:
        system = _full_system(model)
    if not stacked:
        return system
    return system._replace(
        field=lambda tau, y, model: jnp.stack(system.field(tau, tuple(y), model)),
        observe=lambda y: system.observe(tuple(y)),
        jacobi=lambda y: system.jacobi(tuple(y)),
        state=lambda y0: jnp.stack(system.state(y0)),
        full=lambda y: system.full(tuple(y)),
    )


def _buffered(system: _System, one) -> Callable:
    """The system's field with each acceleration divided by ``one`` (a traced exact 1.0).

    XLA's CPU fusion recomputes cheap expressions inside every kernel that uses them; a
    division is "expensive", so it is kept in its own buffer. Without it every later
    stage recomputes the earlier stages' accelerations (measured on a CPU: 1.6x the
    arithmetic and 1.8x the time of a batched step). ``x / 1.0`` is exact.
    """
    def field(tau, y, model):
        k = system.field(tau, y, model)
        if not isinstance(k, tuple):
            return k
        return tuple(u / one if i in system.accelerations else u for i, u in enumerate(k))

    return field


def check_solver(model: Model, settings: LoopSettings) -> None:
    """Refuse a splitting solver where the acceleration depends on velocities beyond Coriolis."""
    if settings.solver in SPLITTINGS and model.control == "pd" and model.situation.suppressed_axis is not None:
        raise ValueError(f"solver {settings.solver!r} needs control 'ideal' or 'none' in situation "
                         f"{model.situation.number} (its kicks must not depend on velocities), got control 'pd'")


class _Splitting(NamedTuple):
    """The three parts `ltsf_jax.stepper.splitting_step` takes, for a tuple layout."""

    kick_field: Callable
    kick: Callable
    flight: Callable


def _splitting(system: _System, model: Model, dt, scheme, one) -> _Splitting:
    """Kicks by the velocity-free acceleration (the field at zero velocity: tidal, tether and
    ideal-constraint terms, SPEC §1, §3) and exact Coriolis flights of ``a_k dt``: turned
    velocities rotate by ``2 a_k dt``, their positions advance by the integral of that.

    For XLA's CPU kernels (one per lane array, `_buffered`): a flight's new velocities get
    their own buffers, and its positions are written with them as
    ``x + (sin 2u / 2) v' - sin^2 u J v'`` (``u = a_k dt``, ``J (v_x, v_z) = (v_z, -v_x)``),
    the same integral as ``x + (sin 2u / 2) v + sin^2 u J v`` with the kicked velocities
    ``v = (cos 2u - sin 2u J) v'``. So a position's kernel reads three arrays instead of
    five, and only the next velocities' kernels read the kick field, which XLA then
    computes inside them (both measured together: 1.065x, `benchmarks/README.md`)."""
    velocities = set(system.accelerations)
    position_of = {j: i for i, j in system.copies.items()}
    turned = {j: (p, q) for p, q in system.coriolis for j in (p, q)}
    h = [a * dt for a in scheme[1]]
    cos2, sin2 = [jnp.cos(2.0 * u) for u in h], [jnp.sin(2.0 * u) for u in h]
    half_sin2, sin_sq = [0.5 * u for u in sin2], [jnp.sin(u) ** 2 for u in h]  # int_0^u of cos 2s, sin 2s

    def kick_field(tau, y):
        g = system.field(tau, tuple(0.0 if i in velocities else u for i, u in enumerate(y)), model)
        return tuple(g[i] for i in system.accelerations)  # unbuffered: only the next kick's velocities read them

    def kick(y, g, w):
        acc = dict(zip(system.accelerations, g))
        return tuple(u + w * acc[i] if i in acc else u for i, u in enumerate(y))

    def flight(y, k):
        out = list(y)
        for j in position_of:  # the new velocities, each in its own buffer
            p, q = turned.get(j, (j, None))
            out[j] = (y[j] if q is None else y[p] * cos2[k] + y[q] * sin2[k] if j == p else -y[p] * sin2[k] + y[q] * cos2[k]) / one
        for j, i in position_of.items():  # the positions, from the new velocities
            p, q = turned.get(j, (j, None))
            if q is None:
                out[i] = y[i] + h[k] * out[j]
            else:
                out[i] = y[i] + (out[p] * half_sin2[k] - out[q] * sin_sq[k] if j == p else out[q] * half_sin2[k] + out[p] * sin_sq[k])
        return tuple(out)

    return _Splitting(kick_field, kick, flight)


def _buffered_mask(mask, one):
    """``mask`` in its own buffer (as 0/1 divided by ``one``, a traced exact 1.0; see
    `_buffered`), so that each of the ~50 select kernels that use it reads it instead of
    recomputing it."""
    return jnp.where(mask, 1.0, 0.0) / one > 0.5


def _wrap(angle):
    """Angle difference brought into [-pi, pi] (steps turn far less than pi)."""
    return angle - 2.0 * math.pi * jnp.round(angle / (2.0 * math.pi))


class _Lane(NamedTuple):
    """The loop's carry for one run: where it is, and what it has folded so far."""

    tau: Float[Array, ""]
    dt: Float[Array, ""]
    y: Array | tuple
    f0: Array | tuple  # the field at (tau, y), as `_System.pack` keeps it
    diag: Diagnostics
    alpha0: Float[Array, ""]
    jacobi0: Float[Array, ""]
    alpha_prev: Float[Array, ""]
    sign_prev: Float[Array, ""]
    tries: Array
    alive: Array


def _start(model: Model, y0, settings: LoopSettings, stacked: bool) -> _Lane:
    system = _system(model, settings, stacked)
    y = system.state(y0)
    alpha0, omega0, d0 = system.observe(y)
    zero = jnp.zeros_like(alpha0)
    diag = Diagnostics(
        min_distance_01=d0[0],
        min_distance_02=d0[1],
        max_abs_angle=jnp.abs(alpha0),
        angle_min=alpha0,
        angle_max=alpha0,
        total_rotation=zero,
        spin_sign_changes=jnp.array(0),
        slack_fraction=zero,
        jacobi_drift=zero,
        num_steps=jnp.array(0),
        num_rejected_steps=jnp.array(0),  # set by `_finish`
        status=jnp.array(SOLVE_OK),
    )
    dt0 = 0.02 * 2.0 * math.pi / jnp.sqrt(model.kappa)  # 1/50 of the tether period 2 pi/sqrt(kappa)
    if settings.solver in SPLITTINGS:  # carries the kicks' acceleration instead of the field
        g = _splitting(_system(model, settings, False), model, dt0, SPLITTINGS[settings.solver], 1.0).kick_field(zero, tuple(y))
        f0 = jnp.stack(g) if stacked else g
    else:
        f0 = system.pack(system.field(zero, y, model))
    return _Lane(zero, dt0, y, f0, diag, alpha0, system.jacobi(y), alpha0, jnp.sign(omega0), jnp.array(0), jnp.array(True))


def _running(lane: _Lane, tau1, settings: LoopSettings):
    return lane.alive & (lane.tau < tau1) & (lane.tries < settings.max_steps)


def _advance(model: Model, lane: _Lane, tau1, settings: LoopSettings, stacked: bool, active=True) -> _Lane:
    """One try of the loop: a step, accepted or not, and the next dt.

    ``active=False`` leaves the lane as it is (a batched lane whose run has ended). A
    splitting solver's steps are all accepted unless the new state is not finite, which
    ends the run.
    """
    system = _system(model, settings, stacked)
    tau, y, diag = lane.tau, lane.y, lane.diag
    one = tau1 / tau1
    if settings.solver in SPLITTINGS:
        scheme = SPLITTINGS[settings.solver]
        n = jnp.maximum(jnp.ceil(settings.steps_per_orbit * tau1 / (2.0 * math.pi) * (1.0 - 1e-12)), 1.0)  # round-off: no extra step
        dt = tau1 / n
        parts = _splitting(_system(model, settings, False), model, dt, scheme, one)
        y1, f1 = splitting_step(*parts, tau, tuple(y), tuple(lane.f0), dt, scheme)
        y1, f1 = (jnp.stack(y1), jnp.stack(f1)) if stacked else (y1, f1)
        jacobi1 = system.jacobi(y1) / one  # own buffer (`_buffered`): read by three kernels
        finite = jnp.isfinite(jacobi1)
        accept = _buffered_mask(finite & active, one)
        tau_next = jnp.where(diag.num_steps + 1 >= n, tau1, tau + dt)  # n steps land on tau1
        dt_next, alive_next = dt, finite
    else:
        tableau, order = TABLEAUS[settings.solver]
        dt = jnp.minimum(lane.dt, tau1 - tau)
        y1, y_err, f1 = erk_step(_buffered(system, one), tau, y, system.unpack(lane.f0, y), dt, model, tableau)
        err = rms_error_ratio(y, y1, y_err, settings.rtol, settings.atol, system.count)  # NaN if y1 is not finite
        finite = jnp.isfinite(err)
        accept = _buffered_mask(finite & (err <= 1.0) & active, one)
        factor = jnp.where(err > 0, _SAFETY * err ** (-1.0 / order), _FACTOR_MAX)
        factor = jnp.where(finite, jnp.clip(factor, _FACTOR_MIN, _FACTOR_MAX), _FACTOR_MIN)
        tau_next, f1, dt_next = tau + dt, system.pack(f1), dt * factor
        alive_next = dt_next > 1e-12 * tau1
        jacobi1 = system.jacobi(y1)
    alpha1, omega1, d1 = system.observe(y1)
    alpha1 = alpha1 / one  # own buffers (`_buffered`), or each kernel that reads them recomputes them
    rotation = (diag.total_rotation + _wrap(alpha1 - lane.alpha_prev)) / one
    angle = lane.alpha0 + rotation  # unwrapped alpha
    sign1 = jnp.sign(omega1)
    flip = (sign1 != 0) & (lane.sign_prev != 0) & (sign1 != lane.sign_prev)
    new = Diagnostics(
        min_distance_01=jnp.minimum(diag.min_distance_01, d1[0]),
        min_distance_02=jnp.minimum(diag.min_distance_02, d1[1]),
        max_abs_angle=jnp.maximum(diag.max_abs_angle, jnp.abs(angle)),
        angle_min=jnp.minimum(diag.angle_min, angle),
        angle_max=jnp.maximum(diag.angle_max, angle),
        total_rotation=rotation,
        spin_sign_changes=diag.spin_sign_changes + flip.astype(int),
        slack_fraction=diag.slack_fraction + jnp.where((d1[0] < 1.0) | (d1[1] < 1.0), dt, 0.0) / tau1,
        jacobi_drift=jnp.maximum(diag.jacobi_drift, jnp.abs(jacobi1 - lane.jacobi0)),
        num_steps=diag.num_steps + 1,
        num_rejected_steps=diag.num_rejected_steps,
        status=diag.status,
    )
    keep = lambda a, b: jax.tree.map(lambda u, v: jnp.where(accept, u, v), a, b)
    tau, diag, alpha_prev = keep((tau_next, new, alpha1), (tau, diag, lane.alpha_prev))
    if settings.solver in SPLITTINGS:  # no rejected steps; a lane whose run ends is not read again
        y, f0 = y1, f1
    else:
        y, f0 = keep((y1, f1), (y, lane.f0))
    sign_prev = jnp.where(accept & (sign1 != 0), sign1, lane.sign_prev)
    alive = jnp.where(active, alive_next, lane.alive)
    return lane._replace(tau=tau, dt=jnp.where(active, dt_next, lane.dt), y=y, f0=f0, diag=diag, alpha_prev=alpha_prev,
                         sign_prev=sign_prev, tries=lane.tries + jnp.asarray(active, int), alive=alive)


def _finish(model: Model, lane: _Lane, tau1, settings: LoopSettings, stacked: bool) -> Diagnostics:
    """The lane's diagnostics with what is set once, when its run ends: status, rejected
    steps and where it ended (for a splitting whose state turned non-finite, that state)."""
    status = jnp.where(lane.tau >= tau1, SOLVE_OK, jnp.where(lane.alive, SOLVE_MAX_STEPS, SOLVE_STEP_UNDERFLOW))
    y = _system(model, settings, stacked).full(lane.y)
    return dataclasses.replace(lane.diag, num_rejected_steps=lane.tries - lane.diag.num_steps, status=status,
                               final_position=y[0], final_velocity=y[1], final_time=lane.tau)


def run_diagnostics(model: Model, y0: Float[Array, "2 3 3"], tau1: Float[Array, ""], settings: LoopSettings) -> Diagnostics:
    """Integrate from the full state ``y0`` over ``[0, tau1]`` and return its diagnostics.

    One sample, pure; ``jax.vmap`` it over ``y0`` (and ``model``/``tau1`` if batched), or
    run many through `run_queue`, which keeps its lanes busy.
    """
    lane = jax.lax.while_loop(
        lambda lane: _running(lane, tau1, settings),
        lambda lane: _advance(model, lane, tau1, settings, stacked=True),
        _start(model, y0, settings, stacked=True),
    )
    return _finish(model, lane, tau1, settings, stacked=True)


def run_queue(
    model: Model,
    y0: Float[Array, "n 2 3 3"],
    rho: Float[Array, " n"],
    kappa: Float[Array, " n"],
    tau1: Float[Array, ""],
    settings: LoopSettings,
) -> Diagnostics:
    """`run_diagnostics` for ``n`` runs on ``settings.lanes`` concurrent lanes fed from a queue.

    A plain ``vmap`` of the one-sample loop steps every lane until the slowest run of the
    batch ends (about a third of the lane-steps idle on a domain map). Here a lane that
    ends writes its diagnostics out and takes the next run of the queue, so lanes idle
    only at the end. Every run takes the steps of `run_diagnostics`; the compiled kernels
    differ, so results agree to round-off (which slack bounces then amplify, as between
    any two builds). Runs are taken in input order; ``rho``, ``kappa``: per run.
    """
    n = y0.shape[0]
    lanes = min(settings.lanes or default_lanes(n, settings.solver in SPLITTINGS), n)
    lane_model = lambda r, k: eqx.tree_at(lambda m: (m.rho, m.kappa), model, (r, k))
    start = jax.vmap(lambda i: _start(lane_model(rho[i], kappa[i]), y0[i], settings, stacked=False))
    advance = jax.vmap(lambda r, k, lane, active: _advance(lane_model(r, k), lane, tau1, settings, stacked=False, active=active))
    finish = jax.vmap(lambda lane: _finish(model, lane, tau1, settings, stacked=False))
    running = jax.vmap(lambda lane: _running(lane, tau1, settings))

    ids0 = jnp.arange(lanes)
    out0 = jax.tree.map(lambda u: jnp.zeros((n,) + u.shape[1:], u.dtype), finish(start(ids0)))

    per_refill = max(1, lanes // 16)  # ended lanes written out and restarted per refill (in lane order)
    ended = lambda ids, lane: (ids < n) & ~running(lane)

    def refill(state):
        ids, lane, out, next_id = state
        slots = jnp.nonzero(ended(ids, lane), size=per_refill, fill_value=lanes)[0]
        valid = slots < lanes
        at = jnp.minimum(slots, lanes - 1)
        out = jax.tree.map(lambda o, v: o.at[jnp.where(valid, ids[at], n)].set(v, mode="drop"), out,
                           finish(jax.tree.map(lambda u: u[at], lane)))
        new_ids = next_id + jnp.arange(per_refill)
        take = valid & (new_ids < n)
        ids = ids.at[jnp.where(valid, slots, lanes)].set(jnp.where(take, new_ids, n), mode="drop")
        lane = jax.tree.map(lambda u, v: u.at[jnp.where(take, slots, lanes)].set(v, mode="drop"), lane,
                            start(jnp.minimum(new_ids, n - 1)))
        return ids, lane, out, next_id + jnp.sum(valid)

    def body(state):
        ids, lane, out, next_id = state
        k = jnp.minimum(ids, n - 1)
        lane = advance(rho[k], kappa[k], lane, (ids < n) & running(lane))
        # Refills as a loop of up to `per_refill` lanes each, not a `cond` over all lanes:
        # XLA copied 15-27 lane arrays through the `cond`'s idle branch on every trip (a
        # loop of no trips copies 5), and a refill's scatters cost per lane it covers
        # (`benchmarks/README.md`: the final state's cost, 3-5 % with the `cond`, is gone).
        return jax.lax.while_loop(lambda s: jnp.any(ended(s[0], s[1])), refill, (ids, lane, out, next_id))

    state = ids0, start(ids0), out0, jnp.asarray(lanes)
    _, _, out, _ = jax.lax.while_loop(lambda s: jnp.any(s[0] < n), body, state)
    return out


@eqx.filter_jit
def _diagnose_one(model, theta0, omega_ratio, tau1, prestretch, settings):
    return run_diagnostics(model, initial_full(model, theta0, omega_ratio, prestretch), tau1, settings)


def diagnose(
    params: FormationParams,
    situation,
    theta0: float,
    omega_ratio: float,
    *,
    orbits: float = 10.0,
    mother: str | None = None,
    control: str = "ideal",
    prestretch: bool = False,
    rtol: float = 1e-8,
    atol: float = 1e-9,
    max_steps: int | None = None,
    solver: str = "tsit5",
    steps_per_orbit: int = 1024,
) -> Diagnostics:
    """Diagnostics of one run (the one-sample function that `ltsf_jax.sweep` batches).

    ``solver``, ``steps_per_orbit``: as in `LoopSettings`; the rest as in `ltsf_jax.sweep`.
    """
    model = make_model(params.rho, params.kappa, situation, mother=mother, control=control)
    theta0, omega_ratio = check_finite("theta0", theta0), check_finite("omega_ratio", omega_ratio)
    orbits = check_orbits(orbits)
    settings = loop_settings(orbits, rtol=rtol, atol=atol, max_steps=max_steps, solver=solver, steps_per_orbit=steps_per_orbit)
    check_solver(model, settings)
    return _diagnose_one(model, jnp.asarray(theta0), jnp.asarray(omega_ratio), jnp.asarray(2 * math.pi * orbits), prestretch, settings)
