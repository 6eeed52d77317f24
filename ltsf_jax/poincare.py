"""Poincaré sections and the exact Jacobian of the Poincaré map (SPEC §6, P20–P22, P26, P30).

Section and coordinates
-----------------------
In every situation the section is ``a = 0`` with ``b > 0`` for S1 relative to S0
(`ltsf_jax.situations`): situation 1 ``x = 0, z > 0``; 2 ``y = 0, z > 0``;
3 ``x = 0, y < 0``. A crossing has a *direction*: ``-1`` when ``a`` decreases through
zero (``alpha' < 0``: in situation 1 the formation turns the way the orbit does),
``+1`` when it increases, ``0`` for both. A point of the section is given by three
*section coordinates* in SI (issue 4):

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
the flow Jacobian ``Phi = d phi(tau, xi0)/d xi0`` at the return time ``tau_s``, corrected
for the change of the return time (``n = e_a`` is the section normal, ``f`` the vector
field at the return point)::

    DP = C (I - f n^T / (n . f)) Phi(tau_s) E

with ``E`` the embedding of the section coordinates (``a = 0``) and ``C`` the selection of
them. ``Phi E`` is obtained either from the variational equations
``(Phi E)' = Df(xi) (Phi E)`` integrated with the state (``tangent="variational"``; the
tangent is under error control), or by ``jax.jacfwd`` through a fixed-duration
``diffrax.diffeqsolve`` with ``adjoint=diffrax.ForwardMode()`` (``tangent="jacfwd"``; it
differentiates the discrete solver with frozen step sizes). The Jacobian is returned in
the SI section coordinates above (a similarity transform: the multipliers do not change).

The slack/taut kink
-------------------
The tension ``kappa max(d - 1, 0)`` is continuous at ``d = L0`` but its derivative jumps.
The flow stays ``C^1`` across a transversal switch (the saltation matrix is the identity,
because the field is continuous), so ``DP`` is well defined; but an adaptive step that
straddles the switch loses order: the state carries an ``O(dt^2)`` error of the jump, and
the tangent, whose field itself jumps, an ``O(dt)`` one (measured: proportional to dt).
Two remedies are offered:

- ``kink="events"``: every switch ``d = 1`` is located as an event and the solve is
  restarted there, so only the step that reaches it straddles it; ``Phi`` is the product
  of the segment Jacobians (no correction term, since the field is continuous). Exact
  law, exact DP.
- ``smoothing=delta > 0``: the model's softplus law (`ltsf_jax.tether.positive_part`)
  makes the field smooth; DP is then the exact derivative of a *smoothed* model, whose
  map differs from the exact law's by ``O(kappa delta)`` in the tension.

With the exact law (events, or ``kink="step"`` below) the step that reaches a switch is
under error control, and a straddling step's tangent error, in units of the tolerance,
is of order ``kappa dt / rtol``: the controller creeps up to the switch in shrinking
steps. Each segment therefore has a step floor of 16 ulps of its horizon (~9e-14 over 4
orbits), taken as it is (its tangent error is then ~1e2 tolerances, once per switch, at
rtol 1e-11): without it the steps could shrink to a few ulps of ``tau`` and be rejected
until ``max_steps`` (measured: 557,056 tries, 18 s, for one Newton iterate of
`ltsf_jax.periodic.periodic_orbit`).

``kink="step"`` integrates straight through the switches. Measured (tests): on a return
with slack bounces, with the tangent under error control (Dopri8, rtol 1e-11), ``events``
and ``step`` agree to 3e-9, because the controller rejects steps across a switch until
they are small; both agree with central differences of the map to 2.3e-5 (h = 1e-7 L0;
the FD error itself is 2e-3 at h = 1e-6: the map is strongly curved near grazing bounces).
At rtol 1e-8 both are within 7e-6 of the tight result. Smoothing changes the map itself:
with ``delta = 1e-5`` (the static strain is ~4e-4) DP differs from the exact law's by 40 %
on that return, and by 350 % at ``delta = 1e-4``; use it only where the smoothed model is
the model of interest. At a start exactly on ``d = L0`` with zero radial rate (the
unstretched start of SPEC §4 is such a grazing point) the map is barely smooth along
``b``: FD there is off by 0.76 at h = 1e-5 and reaches 2e-5 only at h <= 1e-7.

Locating crossings
------------------
A diffrax ``Event`` ends the solve, so two schemes are offered: ``method="restart"``
(an event per crossing, restart from the located state, until the horizon) and
``method="refine"`` (one solve sampled on a fine grid, sign changes detected between
samples, each refined by a short event-terminated solve from the sample before it). In
both the crossing time is the root of the solver's dense interpolant found by bisection
to ``1e-12`` (in units of ``1/Omega``), i.e. the crossing is located to the precision of
the solver, not of the sample grid. ``refine`` assumes that two crossings of ``a = 0``
are more than one sample interval apart (default 256 samples per orbit: spin rates up
to about 100 Omega).

Restarted solves pass, through ``args``, the sign each event function will have just
after the start (from the function and its first two time derivatives), so that a
restart on an event surface does not re-trigger the event it stopped at.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .dynamics import Model, full_vector_field, in_plane, make_model, reduced_vector_field
from .initial import initial_full, initial_reduced
from .integrate import check_finite, check_orbits, default_max_steps
from .params import FormationParams
from .situations import get_situation

DIRECTIONS = (-1, 0, 1)
MODELS = ("reduced", "full")
METHODS = ("refine", "restart")
KINKS = ("events", "step")
TANGENTS = ("variational", "jacfwd")

# Section coordinates per situation: (index into xi = (a, a', b, b'), sign), see table.
_SECTION = {
    1: ((1, 1.0), (2, 1.0), (3, 1.0)),
    2: ((2, 1.0), (3, 1.0), (1, 1.0)),
    3: ((1, 1.0), (2, -1.0), (3, -1.0)),
}
_VELOCITY_INDEX = (1, 3)

# Root finder of every event: the event functions below are arranged to go from > 0 to
# <= 0 at the event (diffrax `direction=False`), so bisection needs no sign detection.
_ROOT_FINDER = optx.Bisection(rtol=1e-14, atol=1e-12, flip=True)
_DT_FLOOR_ULPS = 16  # smallest step of an event-ended segment, in ulps of its horizon


# ----------------------------------------------------------------------------------------
# validation helpers (outside jit)
# ----------------------------------------------------------------------------------------
def _check_choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def _check_tolerance(name, value):
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0 (allowed range (0, inf)), got {value!r}")
    return v


def _check_smoothing(smoothing):
    v = check_finite("smoothing", smoothing)
    if v < 0.0:
        raise ValueError(f"smoothing must be a strain >= 0 (allowed range [0, inf)), got {smoothing!r}")
    return v


def _check_positive_int(name, value, minimum=1):
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_array_finite(name, value):
    """Check concrete values; tracers (under a user's vmap/jit) pass through."""
    if isinstance(value, jax.core.Tracer):
        return jnp.asarray(value, dtype=float)
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (allowed range (-inf, inf)), got {value!r}")
    return jnp.asarray(arr)


def _check_direction(direction, allow_both=True):
    allowed = DIRECTIONS if allow_both else (-1, 1)
    if isinstance(direction, bool) or direction not in allowed:
        raise ValueError(f"direction must be one of {allowed} (-1: a decreasing, +1: increasing, 0: both), got {direction!r}")
    return int(direction)


def _default_steps(orbits: float, rtol: float) -> int:
    """Step budget: twice `default_max_steps` (which already scales with ``rtol``)."""
    return 2 * default_max_steps(orbits, rtol)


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
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    M = np.zeros((3, 4))
    for row, (idx, sign) in enumerate(_SECTION[sit.number]):
        M[row, idx] = sign * (L0 * W if idx in _VELOCITY_INDEX else L0)
    return M


def _internal_section_matrix(situation) -> np.ndarray:
    """``section_matrix`` with unit scales (L0 unit): a signed permutation of rows 1..3."""
    sit = get_situation(situation)
    M = np.zeros((3, 4))
    for row, (idx, sign) in enumerate(_SECTION[sit.number]):
        M[row, idx] = sign
    return M


# ----------------------------------------------------------------------------------------
# internal system description (one sample; batch with vmap)
# ----------------------------------------------------------------------------------------
class _System(eqx.Module):
    """A model, which state it integrates, and how many tangent vectors ride along."""

    model: Model
    reduced: bool = eqx.field(static=True)
    n_tangent: int = eqx.field(static=True)  # 0: primal only
    kink_events: bool = eqx.field(static=True)

    def field_primal(self, tau, y):
        return (reduced_vector_field if self.reduced else full_vector_field)(tau, y, self.model)

    def primal(self, state):
        return state[0] if self.n_tangent else state

    def xi(self, state):
        """In-plane state ``(a, a', b, b')`` of S1 relative to S0."""
        y = self.primal(state)
        return y if self.reduced else in_plane(y, self.model.situation)

    def field(self, tau, state, args):
        if not self.n_tangent:
            return self.field_primal(tau, state)
        y, V = state
        f, lin = jax.linearize(lambda u: self.field_primal(tau, u), y)
        return f, jax.vmap(lin, in_axes=1, out_axes=1)(V)


def _section_value(system: _System, state):
    return system.xi(state)[0]


def _strain(system: _System, state):
    xi = system.xi(state)
    return jnp.sqrt(xi[0] ** 2 + xi[2] ** 2) - 1.0


def _sign_after(system: _System, g, state, at_root):
    """Sign of ``g(state(t))`` just after ``t`` (first nonzero of ``g``, ``g'``, ``g''``).

    ``at_root``: the state sits on ``g = 0`` (a restart at an event) so ``g`` itself is
    rounding noise and the derivatives decide.
    """
    y = system.primal(state)
    f = lambda u: system.field_primal(0.0, u)
    gp = lambda u: g(system, (u, None) if system.n_tangent else u)
    g0, g1 = jax.jvp(gp, (y,), (f(y),))
    g2 = jax.jvp(lambda u: jax.jvp(gp, (u,), (f(u),))[1], (y,), (f(y),))[1]
    s_der = jnp.where(g1 != 0, jnp.sign(g1), jnp.sign(g2))
    s = jnp.where(at_root | (g0 == 0), s_der, jnp.sign(g0))
    return jnp.where(s == 0, 1.0, s)


def _segment(system: _System, tau0, state0, tau1, args, *, solver, rtol, atol, max_steps):
    """One solve from ``tau0`` to ``tau1`` ending at the first event (section, kink).

    ``args = (section_sign, section_start, kink_sign)``: the section event function is
    ``section_sign * a`` (``section_start`` at ``tau0``), the kink one ``kink_sign *
    (d - 1)`` (``+1`` at ``tau0``); both trigger on a down-crossing.
    """

    def cond(t, y, args, **kw):
        value = args[0] * _section_value(system, y)
        start = args[1]
        if system.kink_events:  # first of the two surfaces: one scalar for bisection
            value = jnp.minimum(value, args[2] * _strain(system, y))
            start = jnp.minimum(start, 1.0)
        return jnp.where(t == kw["t0"], start, value)

    # Step floor (module docstring, "The slack/taut kink"): an event fires only on an
    # accepted step, and at rtol 1e-11 steps of 3 ulps of tau across a kink were still
    # rejected, until max_steps.
    dtmin = _DT_FLOOR_ULPS * jnp.finfo(jnp.result_type(float)).eps * jnp.maximum(jnp.maximum(jnp.abs(tau0), jnp.abs(tau1)), 1.0)
    return diffrax.diffeqsolve(
        diffrax.ODETerm(system.field),
        solver,
        t0=tau0,
        t1=tau1,
        dt0=None,
        y0=state0,
        args=args,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, dtmin=dtmin),
        event=diffrax.Event(cond, root_finder=_ROOT_FINDER, direction=False),
        max_steps=max_steps,
        throw=False,
    )


def _ok(result):
    return (result == diffrax.RESULTS.successful) | (result == diffrax.RESULTS.event_occurred)


def _one_at_a_time() -> bool:
    """Whether `_over_starts` may run the starts in sequence: on a CPU (see there)."""
    return jax.default_backend() == "cpu"


def _over_starts(fn, *args, sequential: bool):
    """``fn`` over the leading axis of ``args``: ``vmap``, or ``lax.map`` if ``sequential``.

    Under ``vmap`` every solve and every segment loop runs as long as the batch's slowest
    start, on all lanes; it pays where the lanes' work is alike and cheap (XLA vectorizes
    across them), and costs where it differs. Measured on this 2-core CPU, vmap -> one
    start after the other: 48 `ltsf_jax.periodic.periodic_orbit` searches with two
    slack starts 34-46 -> 4-5 s; 128 map Jacobians by the variational equations 4.8 ->
    2.1-3.0 s; 64 section-crossing runs by restarts 4.7 -> 3.2-4.2 s; but 128 primal maps 0.17
    -> 0.56 s, Jacobians by ``jacfwd`` 0.68 -> 1.45 s, crossings by ``refine`` 4.2 ->
    7.0 s. So those three keep ``vmap``, as every path does on an accelerator.
    """
    if sequential:
        return jax.lax.map(lambda a: fn(*a), args)
    return jax.vmap(fn)(*args)


class _LoopState(eqx.Module):
    tau: Array
    state: object
    sec_root: Array
    kink_root: Array
    count: Array
    n_segments: Array
    running: Array
    failed: Array
    reached_end: Array
    t_buf: Array
    state_buf: object
    dir_buf: Array


def _restart_loop(system: _System, tau0, state0, tau_end, *, direction, both, max_points, max_segments, solver, rtol, atol, max_steps, skip_start=False):
    """Crossings of ``a = 0, b > 0`` in ``(tau0, tau_end]`` by restarting at each event.

    ``direction`` (traced, ``+-1``) is used when ``both`` is false. Returns the loop state
    (buffers of crossing times, states and directions; ``count``; failure flags).
    ``skip_start``: the start is on the section and is not itself a crossing.
    """

    def body(c: _LoopState) -> _LoopState:
        s_sec = _sign_after(system, _section_value, c.state, c.sec_root)
        armed = jnp.asarray(True)  # a section event of this segment is a crossing to record
        if both:
            sec_sign, sec_start = s_sec, jnp.asarray(1.0)
        elif system.kink_events:
            # The segment's event function is min(section, kink): a section function that
            # starts negative (``a`` moving the recorded way, as from a crossing) would mask
            # every kink until the opposite crossing. There the opposite crossing ends the
            # segment instead (not recorded), and the next segment starts armed.
            armed = -direction * s_sec > 0
            sec_sign, sec_start = jnp.where(armed, -direction, direction), jnp.asarray(1.0)
        else:
            sec_sign, sec_start = -direction, -direction * s_sec
        if system.kink_events:
            k_sign = _sign_after(system, _strain, c.state, c.kink_root)
        else:
            k_sign = jnp.asarray(1.0)
        # under vmap the body also runs for finished lanes: give them an empty interval
        t1 = jnp.where(c.running, tau_end, c.tau)
        sol = _segment(system, c.tau, c.state, t1, (sec_sign, sec_start, k_sign), solver=solver, rtol=rtol, atol=atol, max_steps=max_steps)
        ok = _ok(sol.result) & c.running
        tf = sol.ts[-1]
        yf = jax.tree_util.tree_map(lambda u: u[-1], sol.ys)
        any_event = sol.event_mask
        if system.kink_events:  # which surface ended the segment: the one at zero
            on_sec = jnp.abs(_section_value(system, yf)) <= jnp.abs(_strain(system, yf))
            ev_sec, ev_kink = any_event & on_sec, any_event & ~on_sec
        else:
            ev_sec, ev_kink = any_event, jnp.asarray(False)
        xif = system.xi(yf)
        record = ok & ev_sec & armed & (xif[2] > 0) & (c.count < max_points)
        i = jnp.minimum(c.count, max_points - 1)
        put = lambda buf, val: jnp.where(record, buf.at[i].set(val), buf)
        t_buf = put(c.t_buf, tf)
        state_buf = jax.tree_util.tree_map(put, c.state_buf, yf)
        dir_buf = put(c.dir_buf, jnp.sign(xif[1]).astype(c.dir_buf.dtype))
        count = c.count + record.astype(c.count.dtype)
        n_seg = c.n_segments + 1
        reached_end = ok & ~any_event
        running = ok & any_event & (count < max_points) & (n_seg < max_segments)
        keep = lambda new, old: jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new, old)
        return _LoopState(
            tau=jnp.where(ok, tf, c.tau), state=keep(yf, c.state),
            sec_root=ev_sec, kink_root=ev_kink, count=count, n_segments=n_seg,
            running=running, failed=c.failed | ~ok, reached_end=c.reached_end | reached_end,
            t_buf=t_buf, state_buf=state_buf, dir_buf=dir_buf,
        )

    init = _LoopState(
        tau=jnp.asarray(tau0, float), state=state0,
        sec_root=jnp.asarray(skip_start), kink_root=jnp.asarray(False),
        count=jnp.asarray(0), n_segments=jnp.asarray(0), running=jnp.asarray(True),
        failed=jnp.asarray(False), reached_end=jnp.asarray(False),
        t_buf=jnp.full((max_points,), jnp.nan),
        state_buf=jax.tree_util.tree_map(lambda u: jnp.full((max_points,) + u.shape, jnp.nan), state0),
        dir_buf=jnp.zeros((max_points,), int),
    )
    return jax.lax.while_loop(lambda c: c.running, body, init)


# ----------------------------------------------------------------------------------------
# section crossings (issue 4, item 1)
# ----------------------------------------------------------------------------------------
class SectionCrossings(eqx.Module):
    """Crossings of the Poincaré section of SPEC §6 within a horizon, fixed size plus count.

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


def _refine_crossings(system: _System, tau_end, y0, *, direction, both, max_points, n_samples, solver, rtol, atol, max_steps):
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
        seg = _segment(system, t_lo, start, t_hi, (s, s * a[k], jnp.asarray(1.0)), solver=solver, rtol=rtol, atol=atol, max_steps=max_steps)
        yf = jax.tree_util.tree_map(lambda u: u[-1], seg.ys)
        return seg.ts[-1], yf, _ok(seg.result) & seg.event_mask

    t_c, y_c, found = jax.vmap(refine)(idx)
    xi_c = jax.vmap(system.xi)(y_c)
    good = valid & found & (xi_c[:, 2] > 0)
    # crossings that failed to refine are dropped; compact the good ones to the front
    order = jnp.argsort(~good, stable=True)
    t_c, xi_c, good_sorted = t_c[order], xi_c[order], good[order]
    count = jnp.sum(good)
    solve_ok = _ok(sol.result) & jnp.all(found | ~valid)
    return t_c, xi_c, good_sorted, count, n_cross <= max_points, solve_ok


@eqx.filter_jit
def _points_impl(rho, kappa, theta0, omega_ratio, tau_end, *, situation, reduced, mother, control, gains, prestretch, smoothing,
                 direction, method, max_points, n_samples, solver, rtol, atol, max_steps, max_segments, sequential):
    model = make_model(rho, kappa, situation, mother="held" if reduced else mother, control=control, gains=gains, smoothing=smoothing)
    system = _System(model, reduced, 0, False)
    both = direction == 0
    d = jnp.asarray(-1.0 if direction == 0 else float(direction))

    def one(th, w):
        y0 = _start_state(model, th, w, prestretch, reduced)
        if method == "restart":
            xi0 = system.xi(y0)
            c = _restart_loop(system, 0.0, y0, tau_end, direction=d, both=both, max_points=max_points,
                              max_segments=max_segments, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                              skip_start=(xi0[0] == 0.0))
            xi_c = jax.vmap(system.xi)(c.state_buf)
            good = jnp.arange(max_points) < c.count
            return c.t_buf, xi_c, good, c.count, c.reached_end, ~c.failed
        return _refine_crossings(system, tau_end, y0, direction=d, both=both, max_points=max_points, n_samples=n_samples,
                                 solver=solver, rtol=rtol, atol=atol, max_steps=max_steps)

    return _over_starts(one, theta0, omega_ratio, sequential=sequential)


def poincare_points(
    params: FormationParams,
    situation,
    theta0: Float[ArrayLike, "*batch"],
    omega_ratio: Float[ArrayLike, "*batch"],
    *,
    orbits: float = 10.0,
    direction: int = -1,
    max_points: int = 64,
    model: str = "reduced",
    method: str = "refine",
    mother: str | None = None,
    control: str = "ideal",
    gains: tuple[float, float] = (100.0, 20.0),
    prestretch: bool = False,
    smoothing: float = 0.0,
    samples_per_orbit: int = 256,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int | None = None,
) -> SectionCrossings:
    """Every crossing of the situation's Poincaré section (SPEC §6) within the horizon.

    Starts from the initial condition of SPEC §4 (``theta0`` rad, ``omega_ratio =
    omega0/Omega``; arrays broadcast to a batch) and returns the crossings with ``tau`` in
    ``(0, 2 pi orbits]`` (a start on the section is not itself counted), located to solver
    precision, in SI section coordinates.

    **Arguments:**
    - ``direction``: ``-1`` (``a`` decreasing, default), ``+1`` or ``0`` (both).
    - ``max_points``: size of the outputs; ``complete`` says whether all crossings fitted.
    - ``model``: ``"reduced"`` (4 states, mother held, SPEC §5) or ``"full"`` (18 states;
      ``mother``, ``control``, ``gains`` as in `ltsf_jax.simulate`).
    - ``method``: ``"refine"`` (detect on ``samples_per_orbit`` samples, refine each) or
      ``"restart"`` (an event-terminated solve per crossing); see the module docstring.
    - ``prestretch``, ``smoothing``: initial stretch and tension law (SPEC §4, P3–P4).
    - ``solver``, ``rtol``, ``atol``, ``max_steps``: diffrax settings (Tsit5 by default;
      tolerances on the state in units of ``L0`` and ``Omega L0``).

    Returns a `SectionCrossings`; failures come back as ``success = False``, never raised.
    """
    sit = get_situation(situation)
    orbits = check_orbits(orbits)
    direction = _check_direction(direction)
    max_points = _check_positive_int("max_points", max_points)
    _check_choice("model", model, MODELS)
    _check_choice("method", method, METHODS)
    smoothing = _check_smoothing(smoothing)
    rtol, atol = _check_tolerance("rtol", rtol), _check_tolerance("atol", atol)
    samples_per_orbit = _check_positive_int("samples_per_orbit", samples_per_orbit, 8)
    reduced = model == "reduced"
    if reduced and mother == "free":
        raise ValueError("model='reduced' assumes the mother held at the origin (SPEC §5); use mother='held' or None")
    mother = sit.default_mother if mother is None else mother
    theta0 = _check_array_finite("theta0", theta0)
    omega_ratio = _check_array_finite("omega_ratio", omega_ratio)
    theta0, omega_ratio = jnp.broadcast_arrays(theta0, omega_ratio)
    shape = theta0.shape
    max_steps = _default_steps(orbits, rtol) if max_steps is None else _check_positive_int("max_steps", max_steps)
    t_c, xi_c, good, count, complete, ok = _points_impl(
        params.rho, params.kappa, theta0.reshape(-1), omega_ratio.reshape(-1), jnp.asarray(2.0 * math.pi * orbits),
        situation=sit, reduced=reduced, mother=mother, control=control, gains=tuple(gains), prestretch=bool(prestretch),
        smoothing=smoothing, direction=direction, method=method, max_points=max_points,
        n_samples=int(math.ceil(samples_per_orbit * orbits)) + 1, solver=solver or diffrax.Tsit5(),
        rtol=rtol, atol=atol, max_steps=max_steps, max_segments=4 * max_points + 8,
        sequential=_one_at_a_time() and method == "restart",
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
# the map and its exact Jacobian (issue 4, item 2)
# ----------------------------------------------------------------------------------------
def _embed(x):
    """Internal section coordinates ``(a', b, b')`` -> ``xi = (0, a', b, b')``."""
    return jnp.concatenate([jnp.zeros((1,), x.dtype), x])


_E = np.eye(4)[:, 1:]  # (4, 3) embedding of (a', b, b')


def _map_internal(model: Model, x, direction, *, tangent, kink_events, solver, rtol, atol, max_steps, horizon, with_jacobian=True):
    """Poincaré map in internal section coordinates ``x = (a', b, b')`` (L0 unit).

    Returns ``(P(x), DP (3, 3) or None, return time tau, ok)``. ``DP`` by P20–P22:
    ``DP = [(I - f n^T/(n.f)) Phi E]_{rows 1..3}``.
    """
    xi0 = _embed(x)
    use_var = with_jacobian and tangent == "variational"
    system = _System(model, True, 3 if use_var else 0, kink_events)
    state0 = (xi0, jnp.asarray(_E)) if use_var else xi0
    c = _restart_loop(system, 0.0, state0, horizon, direction=direction, both=False, max_points=1, max_segments=100000,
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
                t1=tau_fixed, dt0=None, y0=_embed(u), saveat=diffrax.SaveAt(t1=True),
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
    """One application of the Poincaré map ``P`` (SPEC §6, P20–P22), SI.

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
def _map_impl(rho, kappa, x, *, situation, smoothing, direction, tangent, kink_events, with_jacobian, solver, rtol, atol, max_steps, horizon,
              sequential):
    model = make_model(rho, kappa, situation, mother="held", smoothing=smoothing)
    d = jnp.asarray(float(direction))

    def one(u):
        Px, DP, tau, ok = _map_internal(model, u, d, tangent=tangent, kink_events=kink_events, solver=solver, rtol=rtol,
                                        atol=atol, max_steps=max_steps, horizon=horizon, with_jacobian=with_jacobian)
        if DP is None:
            DP = jnp.full((3, 3), jnp.nan)
        return Px, DP, tau, ok

    return _over_starts(one, x, sequential=sequential)


def _map_call(params, situation, point, *, direction, kink, smoothing, tangent, with_jacobian, solver, rtol, atol, max_steps, horizon_orbits):
    sit = get_situation(situation)
    direction = _check_direction(direction, allow_both=False)
    _check_choice("kink", kink, KINKS)
    _check_choice("tangent", tangent, TANGENTS)
    if tangent == "jacfwd" and kink == "events":
        raise ValueError("tangent='jacfwd' differentiates one fixed-duration solve and cannot restart at kinks; use kink='step' (or tangent='variational')")
    smoothing = _check_smoothing(smoothing)
    rtol, atol = _check_tolerance("rtol", rtol), _check_tolerance("atol", atol)
    horizon_orbits = check_orbits(horizon_orbits)
    point = _check_array_finite("point", point)
    if point.ndim < 1 or point.shape[-1] != 3:
        raise ValueError(f"point must have shape (..., 3) (section coordinates {sit.section_coordinates}), got shape {point.shape}")
    M = section_matrix(params, sit)
    Minv = np.linalg.pinv(M)  # (4, 3), row 0 zero
    x = jnp.asarray(point).reshape(-1, 3) @ jnp.asarray(Minv[1:, :]).T  # internal (a', b, b')
    max_steps = _default_steps(horizon_orbits, rtol) if max_steps is None else _check_positive_int("max_steps", max_steps)
    Px, DP, tau, ok = _map_impl(
        params.rho, params.kappa, x, situation=sit, smoothing=smoothing, direction=direction, tangent=tangent,
        kink_events=(kink == "events"), with_jacobian=with_jacobian, solver=solver or diffrax.Dopri8(), rtol=rtol, atol=atol,
        max_steps=max_steps, horizon=jnp.asarray(2.0 * math.pi * horizon_orbits),
        sequential=_one_at_a_time() and with_jacobian and tangent == "variational",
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


def poincare_map(
    params: FormationParams,
    situation,
    point: Float[ArrayLike, "*batch 3"],
    *,
    direction: int = -1,
    jacobian: bool = True,
    kink: str = "events",
    smoothing: float = 0.0,
    tangent: str = "variational",
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-11,
    max_steps: int | None = None,
    horizon_orbits: float = 20.0,
) -> PoincareMap:
    """Apply the reduced model's Poincaré map ``P`` (SPEC §6) to section point(s), SI.

    ``point`` (..., 3) holds section coordinates in SI (module table; situation 1
    ``(x', z, z')``, 2 ``(z, z', y')``, 3 ``(x', y, y')``) of S1 on ``a = 0``; the image is
    the next crossing in ``direction`` (``-1`` or ``+1``) with ``b > 0``, searched up to
    ``horizon_orbits``. With ``jacobian=True`` also returns the exact ``DP`` of P20–P22
    (``tangent``, ``kink`` and ``smoothing``: see the module docstring). The default
    solver is Dopri8: at these tolerances it takes about a fifth of Tsit5's steps, and
    with the tangent under error control about a fifth of its time.
    """
    return _map_call(params, situation, point, direction=direction, kink=kink, smoothing=smoothing, tangent=tangent,
                     with_jacobian=bool(jacobian), solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                     horizon_orbits=horizon_orbits)


def poincare_jacobian(
    params: FormationParams,
    situation,
    point: Float[ArrayLike, "*batch 3"],
    *,
    direction: int = -1,
    kink: str = "events",
    smoothing: float = 0.0,
    tangent: str = "variational",
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-11,
    max_steps: int | None = None,
    horizon_orbits: float = 20.0,
) -> Float[Array, "*batch 3 3"]:
    """Exact Jacobian ``DP`` (SPEC §6, P20–P22) of the reduced model's Poincaré map, SI.

    ``DP = C (I - f n^T/(n.f)) Phi E`` at the next crossing in ``direction``; returned as
    the (..., 3, 3) matrix in the SI section coordinates of ``point`` (row: output,
    column: input), NaN where the next crossing was not found. See `poincare_map`.
    """
    return poincare_map(params, situation, point, direction=direction, jacobian=True, kink=kink, smoothing=smoothing,
                        tangent=tangent, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                        horizon_orbits=horizon_orbits).jacobian
