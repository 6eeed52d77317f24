"""A run that keeps only its diagnostics: the batched loop behind `ltsf_jax.sweep`.

Instead of saving a trajectory, the loop steps an embedded Runge–Kutta pair (Tsit5 by
default, unrolled by `ltsf_jax.solvers.stepper.erk_step`) with an integral step-size
controller (the rule of ``diffrax.PIDController`` with its default coefficients: RMS
error norm, safety 0.9, factor in [0.2, 10]), or a fixed-step symplectic splitting
(``solver="blanes_moan4"``: `ltsf_jax.solvers.stepper.splitting_step`, the Coriolis
rotation exact), on the smallest exact state layout (`ltsf_jax.solvers.layouts`), and
folds every accepted state into `Diagnostics`: a few scalars per run.
`run_diagnostics` is the one-sample loop; `run_queue` runs a batch of them on a fixed
number of ``vmap``-ed lanes, each lane taking the next run of the queue when its run
ends; `diagnose` is the one-run entry point.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple, cast

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.validation import check_finite, check_spin
from ..physics.beads import formation_start
from ..physics.dynamics import Model
from ..physics.orbit import wrap_angle
from ..physics.params import FormationParams
from .backend import OwnBuffer
from .diagnostics import Diagnostics, SolveStatus
from .layouts import buffered_field, splitting_parts
from .options import ADAPTIVE_SOLVERS, RunOptions
from .record import LoopSettings, resolve_loop
from .stepper import BLANES_MOAN_6B, erk_step, rms_error_ratio, splitting_step

_SAFETY, _FACTOR_MIN, _FACTOR_MAX = 0.9, 0.2, 10.0
CPU_LANES = 256  # at most this many concurrent lanes of `run_queue` on a CPU by default
CPU_LANES_FIXED_STEP = 1024  # the same for a splitting solver, whose runs all take the same steps
CPU_LANES_CHAIN = 64  # at most this many for tethers of more than 2 beads each (docs/model.md §10)
# name -> (tableau, order used by the controller: that of the error estimate + 1)
TABLEAUS = {
    name: (ADAPTIVE_SOLVERS[name].tableau, order)
    for name, order in (("tsit5", 5), ("dopri5", 5), ("dopri8", 8))
}
# name -> (kick weights, flight weights) of a fixed-step splitting (`ltsf_jax.solvers.stepper`)
SPLITTINGS = {"blanes_moan4": BLANES_MOAN_6B}
ACCUMULATOR = jnp.float64  # the dtype of the loop's time and unwrapped angle, whatever the state's


def lower(model: Model, settings: LoopSettings) -> Model:
    """``model`` with its numbers in the state's dtype (a float64 model is returned as it
    is), but for the tethers' rest lengths: they stay float64, from which
    `ltsf_jax.physics.tether.separation_and_strain` forms the strain of float32 positions
    exactly (a rest length rounded to float32 is off by up to 6e-8 of itself, 1e-3 of a
    strain of 5e-5)."""
    if settings.dtype == "float64":
        return model
    low = jax.tree.map(lambda a: a.astype(settings.dtype) if eqx.is_inexact_array(a) else a, model)
    return low if model.bodies is None else eqx.tree_at(lambda m: m.bodies.rest, low, model.bodies.rest)


def default_lanes(n: int, fixed_step: bool = False, bodies: int = 3) -> int:
    """Concurrent lanes of `run_queue` for ``n`` runs of ``bodies`` bodies when
    `LoopSettings.lanes` is None.

    On a CPU, a quarter of the batch's runs within [64, `CPU_LANES`]: fewer lanes idle
    less at the end of the queue, more lanes spread the loop's fixed cost per step; up to
    `CPU_LANES_FIXED_STEP` for a splitting solver, whose lanes never wait for a longer
    run (`benchmarks/README.md`); at most `CPU_LANES_CHAIN` for more than 7 bodies (tethers
    with mass), whose lanes' states outgrow the caches beyond it (docs/model.md §10).
    Every run of the batch at once on an accelerator.
    """
    if jax.default_backend() != "cpu":
        return n
    cap = CPU_LANES_FIXED_STEP if fixed_step else CPU_LANES
    return min(cap if bodies <= 7 else CPU_LANES_CHAIN, max(64, n // 4))


class _Lane(NamedTuple):
    """The loop's carry for one run: where it is, and what it has folded so far."""

    tau: Float[Array, ""]
    dt: Float[Array, ""]
    y: Array | tuple
    f0: Array | tuple  # the field at (tau, y), as `StateLayout.pack` keeps it
    diag: Diagnostics
    alpha0: Float[Array, ""]
    jacobi0: Float[Array, ""]
    alpha_prev: Float[Array, ""]
    sign_prev: Float[Array, ""]
    tries: Array
    alive: Array


def _start(model: Model, y0, settings: LoopSettings, stacked: bool) -> _Lane:
    layout = settings.layout(model, stacked)
    y = layout.state(y0.astype(settings.dtype))
    alpha0, omega0, d0, tilt0, _ = layout.observe(0.0, y)
    zero = jnp.zeros_like(alpha0)
    wide = lambda u: u.astype(ACCUMULATOR)
    diag = Diagnostics(
        min_distance_01=d0[0],
        min_distance_02=d0[1],
        max_abs_angle=wide(jnp.abs(alpha0)),
        angle_min=wide(alpha0),
        angle_max=wide(alpha0),
        total_rotation=wide(zero),
        spin_sign_changes=jnp.array(0),
        slack_fraction=wide(zero),
        jacobi_drift=wide(zero),
        num_steps=jnp.array(0),
        num_rejected_steps=jnp.array(0),  # set by `_finish`
        status=jnp.array(int(SolveStatus.SUCCESSFUL)),
        max_tilt=zero if isinstance(tilt0, float) else tilt0,  # as the larger |sin| until `_finish`
    )
    dt0 = 0.02 * 2.0 * math.pi / jnp.sqrt(model.kappa)  # 1/50 of the tether period 2 pi/sqrt(kappa)
    if settings.fixed_step:  # carries the kicks' acceleration instead of the field
        g = splitting_parts(
            settings.layout(model, False), model, dt0, SPLITTINGS[settings.solver], OwnBuffer(1.0)
        ).kick_field(zero, tuple(y))
        f0 = jnp.stack(g) if stacked else g
    else:
        f0 = layout.pack(layout.field(zero, y, model))
    return _Lane(
        wide(zero),
        dt0,
        y,
        f0,
        diag,
        alpha0,
        layout.jacobi(0.0, y),
        alpha0,
        jnp.sign(omega0),
        jnp.array(0),
        jnp.array(True),
    )


def decided(diag: Diagnostics, collapse_threshold: float):
    """The run's class can no longer change (docs/model.md §7.3): a tether collapsed below
    ``collapse_threshold`` (neither pendulum-like nor spinning from then on), or the angle
    has passed ``pi/2`` (not pendulum-like) and the spin has reversed (not spinning)."""
    collapsed = jnp.minimum(diag.min_distance_01, diag.min_distance_02) < collapse_threshold
    return collapsed | ((diag.max_abs_angle >= 0.5 * math.pi) & (diag.spin_sign_changes > 0))


def _running(lane: _Lane, tau1, settings: LoopSettings):
    go = lane.alive & (lane.tau < tau1) & (lane.tries < settings.max_steps)
    if settings.early_exit is None:
        return go
    return go & ~decided(lane.diag, settings.early_exit)


def _advance(model: Model, lane: _Lane, tau1, settings: LoopSettings, stacked: bool, active=True) -> _Lane:
    """One try of the loop: a step, accepted or not, and the next dt.

    ``active=False`` leaves the lane as it is (a batched lane whose run has ended). A
    splitting solver's steps are all accepted unless the new state is not finite, which
    ends the run.
    """
    layout = settings.layout(model, stacked)
    tau, y, diag = lane.tau, lane.y, lane.diag
    wide = lambda u: u.astype(ACCUMULATOR)
    tau_state = tau.astype(
        settings.dtype
    )  # the time the field sees (float32: circular orbits only, `check_solver`)
    own = OwnBuffer.from_traced(jnp.asarray(tau1, settings.dtype))
    own_wide = (
        own if settings.dtype == "float64" else OwnBuffer.from_traced(tau1)
    )  # for the float64 accumulators
    if settings.fixed_step:
        scheme = SPLITTINGS[settings.solver]
        n = jnp.maximum(
            jnp.ceil(settings.steps_per_orbit * tau1 / (2.0 * math.pi) * (1.0 - 1e-12)), 1.0
        )  # round-off: no extra step
        dt = (tau1 / n).astype(settings.dtype)
        parts = splitting_parts(settings.layout(model, False), model, dt, scheme, own)
        y1, f1 = splitting_step(*parts, tau_state, tuple(y), tuple(lane.f0), dt, scheme)
        y1, f1 = (jnp.stack(y1), jnp.stack(f1)) if stacked else (y1, f1)
        tau_next = jnp.where(diag.num_steps + 1 >= n, tau1, tau + wide(dt))  # n steps land on tau1
        jacobi1 = own(layout.jacobi(tau_next, y1))  # read by three kernels
        finite = jnp.isfinite(jacobi1)
        accept = own.mask(finite & active)
        dt_next, alive_next = dt, finite
    else:
        tableau, order = TABLEAUS[settings.solver]
        dt = jnp.minimum(lane.dt, (tau1 - tau).astype(settings.dtype))
        y1, y_err, f1 = erk_step(
            buffered_field(layout, own), tau_state, y, layout.unpack(lane.f0, y), dt, model, tableau
        )
        err = rms_error_ratio(
            y, y1, y_err, settings.rtol, settings.atol, layout.count
        )  # NaN if y1 is not finite
        finite = jnp.isfinite(err)
        accept = own.mask(finite & (err <= 1.0) & active)
        factor = jnp.where(err > 0, _SAFETY * err ** (-1.0 / order), _FACTOR_MAX)
        factor = jnp.where(finite, jnp.clip(factor, _FACTOR_MIN, _FACTOR_MAX), _FACTOR_MIN)
        tau_next, f1, dt_next = tau + wide(dt), layout.pack(f1), dt * factor
        alive_next = wide(dt_next) > 1e-12 * tau1
        jacobi1 = layout.jacobi(tau_next, y1)
    alpha1, omega1, d1, tilt1, slack1 = layout.observe(tau_next, y1)
    alpha1 = own(alpha1)  # or each kernel that reads it recomputes it
    rotation = own_wide(
        diag.total_rotation + wide(wrap_angle(alpha1 - lane.alpha_prev))
    )  # a float64 sum of float32 turns
    angle = wide(lane.alpha0) + rotation  # unwrapped alpha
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
        slack_fraction=diag.slack_fraction + jnp.where(slack1, wide(dt), 0.0) / tau1,
        jacobi_drift=jnp.maximum(diag.jacobi_drift, wide(jnp.abs(jacobi1 - lane.jacobi0))),
        num_steps=diag.num_steps + 1,
        num_rejected_steps=diag.num_rejected_steps,
        status=diag.status,
        # a layout that keeps the plane has no tilt to fold: the Python 0.0, and no kernel for it
        max_tilt=diag.max_tilt
        if isinstance(tilt1, float)
        else jnp.maximum(cast(Array, diag.max_tilt), tilt1),
    )
    keep = lambda a, b: jax.tree.map(lambda u, v: jnp.where(accept, u, v), a, b)
    tau, diag, alpha_prev = keep((tau_next, new, alpha1), (tau, diag, lane.alpha_prev))
    if settings.fixed_step:  # no rejected steps; a lane whose run ends is not read again
        y, f0 = y1, f1
    else:
        y, f0 = keep((y1, f1), (y, lane.f0))
    sign_prev = jnp.where(accept & (sign1 != 0), sign1, lane.sign_prev)
    alive = jnp.where(active, alive_next, lane.alive)
    return lane._replace(
        tau=tau,
        dt=jnp.where(active, dt_next, lane.dt),
        y=y,
        f0=f0,
        diag=diag,
        alpha_prev=alpha_prev,
        sign_prev=sign_prev,
        tries=lane.tries + jnp.asarray(active, int),
        alive=alive,
    )


def _finish(model: Model, lane: _Lane, tau1, settings: LoopSettings, stacked: bool) -> Diagnostics:
    """The lane's diagnostics with what is set once, when its run ends: status, rejected
    steps and where it ended (for a splitting whose state turned non-finite, that state)."""
    ended = jnp.where(
        lane.alive, int(SolveStatus.MAX_STEPS_REACHED), int(SolveStatus.STEP_SIZE_UNDERFLOW_OR_NONFINITE)
    )
    if settings.early_exit is not None:
        ended = jnp.where(decided(lane.diag, settings.early_exit), int(SolveStatus.DECIDED), ended)
    status = jnp.where(lane.tau >= tau1, int(SolveStatus.SUCCESSFUL), ended)
    full = settings.layout(model, stacked).full
    assert full is not None  # every layout maps back to the full state
    y = full(lane.y)
    max_sin = lane.diag.max_tilt
    assert max_sin is not None  # set by `_start`
    return dataclasses.replace(
        lane.diag,
        num_rejected_steps=lane.tries - lane.diag.num_steps,
        status=status,
        max_tilt=jnp.arcsin(jnp.minimum(max_sin, 1.0)),
        final_position=y[0],
        final_velocity=y[1],
        final_time=lane.tau,
    )


def run_diagnostics(
    model: Model, y0: Float[Array, "2 n 3"], tau1: Float[Array, ""], settings: LoopSettings
) -> Diagnostics:
    """Integrate from the full state ``y0`` (``(2, 3, 3)``, or ``(2, n, 3)`` of a graph of
    tethers with mass) over ``[0, tau1]`` and return its diagnostics.

    One sample, pure; ``jax.vmap`` it over ``y0`` (and ``model``/``tau1`` if batched), or
    run many through `run_queue`, which keeps its lanes busy.
    """
    model = lower(model, settings)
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
    report: Callable[[Array], None] | None = None,
) -> Diagnostics:
    """`run_diagnostics` for ``n`` runs on ``settings.lanes`` concurrent lanes fed from a queue.

    A plain ``vmap`` of the one-sample loop steps every lane until the slowest run of the
    batch ends (about a third of the lane-steps idle on a domain map). Here a lane that
    ends writes its diagnostics out and takes the next run of the queue, so lanes idle
    only at the end. Every run takes the steps of `run_diagnostics`; the compiled kernels
    differ, so results agree to round-off (which slack bounces then amplify, as between
    any two builds). Runs are taken in input order; ``rho``, ``kappa``: per run.
    ``report``: called on the host (``jax.debug.callback``) with the number of runs that
    finished since its last call, in steps of about ``n/32`` (a progress bar's feed; the
    last few runs are not reported); ``None``: no call.
    """
    n = y0.shape[0]
    model, rho, kappa = lower(model, settings), rho.astype(settings.dtype), kappa.astype(settings.dtype)
    bodies = 3 if model.graph is None else model.graph.bodies
    lanes = min(settings.lanes or default_lanes(n, settings.fixed_step, bodies), n)
    lane_model = lambda r, k: eqx.tree_at(lambda m: (m.rho, m.kappa), model, (r, k))
    start = jax.vmap(lambda i: _start(lane_model(rho[i], kappa[i]), y0[i], settings, stacked=False))
    advance = jax.vmap(
        lambda r, k, lane, active: _advance(
            lane_model(r, k), lane, tau1, settings, stacked=False, active=active
        )
    )
    finish = jax.vmap(lambda lane: _finish(model, lane, tau1, settings, stacked=False))
    running = jax.vmap(lambda lane: _running(lane, tau1, settings))

    ids0 = jnp.arange(lanes)
    out0 = jax.tree.map(lambda u: jnp.zeros((n,) + u.shape[1:], u.dtype), finish(start(ids0)))

    per_refill = max(1, lanes // 16)  # ended lanes written out and restarted per refill (in lane order)
    step = max(1, n // 32)  # runs per progress report
    ended = lambda ids, lane: (ids < n) & ~running(lane)

    def refill(state):
        ids, lane, out, next_id = state
        slots = jnp.nonzero(ended(ids, lane), size=per_refill, fill_value=lanes)[0]
        valid = slots < lanes
        at = jnp.minimum(slots, lanes - 1)
        out = jax.tree.map(
            lambda o, v: o.at[jnp.where(valid, ids[at], n)].set(v, mode="drop"),
            out,
            finish(jax.tree.map(lambda u: u[at], lane)),
        )
        new_ids = next_id + jnp.arange(per_refill)
        take = valid & (new_ids < n)
        ids = ids.at[jnp.where(valid, slots, lanes)].set(jnp.where(take, new_ids, n), mode="drop")
        lane = jax.tree.map(
            lambda u, v: u.at[jnp.where(take, slots, lanes)].set(v, mode="drop"),
            lane,
            start(jnp.minimum(new_ids, n - 1)),
        )
        finished = next_id + jnp.sum(valid)  # (next_id - lanes runs have finished)
        if report is not None:
            crossed = finished // step - next_id // step
            on_host = report
            jax.lax.cond(
                crossed > 0, lambda c: jax.debug.callback(on_host, c * step), lambda c: None, crossed
            )
        return ids, lane, out, finished

    def body(state):
        ids, lane, out, next_id = state
        k = jnp.minimum(ids, n - 1)
        lane = advance(rho[k], kappa[k], lane, (ids < n) & running(lane))
        # Refills as a loop of up to `per_refill` lanes each, not a `cond` over all lanes:
        # XLA copied 15-27 lane arrays through the `cond`'s idle branch on every trip (a
        # loop of no trips copies 5), and a refill's scatters cost per lane it covers
        # (`benchmarks/README.md`: the final state's cost, 3-5 % with the `cond`, is gone).
        return jax.lax.while_loop(due, refill, (ids, lane, out, next_id))

    def due(state):
        # Refill once `per_refill` lanes have ended, or when no lane runs any more: lanes that
        # end at scattered trips (adaptive steps, early exit) then wait a few trips instead of
        # paying a refill's fixed cost on nearly every trip.
        ids, lane = state[0], state[1]
        live = ids < n
        go = running(lane)
        waiting = jnp.sum(live & ~go)
        return (waiting >= per_refill) | ((waiting > 0) & ~jnp.any(live & go))

    state = ids0, start(ids0), out0, jnp.asarray(lanes)
    _, _, out, _ = jax.lax.while_loop(lambda s: jnp.any(s[0] < n), body, state)
    return out


@eqx.filter_jit
def _diagnose_one(model, theta0, omega_ratio, tau1, start, settings):
    return run_diagnostics(model, formation_start(model, theta0, omega_ratio, start), tau1, settings)


def diagnose(
    params: FormationParams,
    situation,
    theta0: float,
    omega_ratio: float,
    options: RunOptions | None = None,
    **settings,
) -> Diagnostics:
    """Diagnostics of one run: the one-sample function that `ltsf_jax.sweep` batches.

    ``options`` (`RunOptions`) and ``**settings`` as in `ltsf_jax.sweep`; defaults: Tsit5
    at rtol 1e-8, atol 1e-9.
    """
    record = resolve_loop(params, situation, options, settings)
    theta0, omega_ratio = check_finite("theta0", theta0), check_spin("omega_ratio", omega_ratio)
    return _diagnose_one(
        record.model,
        jnp.asarray(theta0),
        jnp.asarray(omega_ratio),
        jnp.asarray(record.tau1),
        record.start,
        record.loop,
    )
