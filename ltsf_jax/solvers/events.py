"""The event/restart engine behind the Poincaré analyses: solves that end at a section
crossing or a tether's slack/taut switch, and restart there.

A diffrax ``Event`` ends the solve, so crossings are found by a loop of event-ended
segments (`restart_loop`): each `segment` runs from the last event to the first zero of
the section function ``a`` (S1 relative to S0, docs/model.md §6) or, with kink events,
of the strain ``d/L0 - 1``; its time is the root of the solver's dense interpolant
(`ROOT_FINDER`, bisection to 1e-12 in ``tau``). A restart on an event surface passes,
through ``args``, the sign its event function will have just after the start
(`sign_after`), so that it does not re-trigger the event it stopped at.

Kink events (docs/model.md §6): a switch ``d = L0`` makes the field's derivative jump,
and a step straddling it loses order; ending the segment there lets only the step that
reaches it straddle it. Each segment has a step floor of `DT_FLOOR_ULPS` ulps of its
horizon: the controller creeps up to a switch in shrinking steps and, without a floor,
could reject steps of a few ulps until ``max_steps``.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, PyTree

from ..physics.dynamics import Model, full_vector_field, in_plane, reduced_vector_field
from .solve import SolveConfig, saved

# Root finder of every event: the event functions below are arranged to go from > 0 to
# <= 0 at the event (diffrax `direction=False`), so bisection needs no sign detection.
ROOT_FINDER = optx.Bisection(rtol=1e-14, atol=1e-12, flip=True)
DT_FLOOR_ULPS = 16  # smallest step of an event-ended segment, in ulps of its horizon


class EventSystem(eqx.Module):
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


def section_value(system: EventSystem, state):
    """The section function ``a`` of S1 relative to S0 (units of ``L0``)."""
    return system.xi(state)[0]


def tether_strain(system: EventSystem, state):
    """S1's tether strain ``d/L0 - 1``, zero at the slack/taut switch."""
    xi = system.xi(state)
    return jnp.sqrt(xi[0] ** 2 + xi[2] ** 2) - 1.0


def sign_after(system: EventSystem, g, state, at_root):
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


def segment(system: EventSystem, tau0, state0, tau1, args, config: SolveConfig):
    """One solve from ``tau0`` to ``tau1`` ending at the first event (section, kink).

    ``args = (section_sign, section_start, kink_sign)``: the section event function is
    ``section_sign * a`` (``section_start`` at ``tau0``), the kink one ``kink_sign *
    (d - 1)`` (``+1`` at ``tau0``); both trigger on a down-crossing.
    """

    def cond(t, y, args, **kw):
        value = args[0] * section_value(system, y)
        start = args[1]
        if system.kink_events:  # first of the two surfaces: one scalar for bisection
            value = jnp.minimum(value, args[2] * tether_strain(system, y))
            start = jnp.minimum(start, 1.0)
        return jnp.where(t == kw["t0"], start, value)

    # Step floor (module docstring): an event fires only on an accepted step.
    dtmin = (
        DT_FLOOR_ULPS
        * jnp.finfo(jnp.result_type(float)).eps
        * jnp.maximum(jnp.maximum(jnp.abs(tau0), jnp.abs(tau1)), 1.0)
    )
    return config.diffeqsolve(
        system.field,
        state0,
        tau0,
        tau1,
        args=args,
        saveat=diffrax.SaveAt(t1=True),
        dtmin=dtmin,
        event=diffrax.Event(cond, root_finder=ROOT_FINDER, direction=False),
    )


def event_ok(result):
    """The segment ended at its horizon or at an event (not by a failure)."""
    return (result == diffrax.RESULTS.successful) | (result == diffrax.RESULTS.event_occurred)


def sequential_on_cpu() -> bool:
    """Whether `over_starts` may run the starts in sequence: on a CPU (see there)."""
    return jax.default_backend() == "cpu"


def over_starts(fn, *args, sequential: bool):
    """``fn`` over the leading axis of ``args``: ``vmap``, or ``lax.map`` if ``sequential``.

    Under ``vmap`` every solve and every segment loop runs as long as the batch's slowest
    start, on all lanes; it pays where the lanes' work is alike and cheap (XLA vectorizes
    across them), and costs where it differs. On a CPU the callers run in sequence the
    searches whose starts differ most (periodic orbits, variational map Jacobians,
    restart crossings) and keep ``vmap`` for the rest, as on an accelerator
    (`benchmarks/README.md`, "Sequential or vmapped starts").
    """
    if sequential:
        return jax.lax.map(lambda a: fn(*a), args)
    return jax.vmap(fn)(*args)


class RestartState(eqx.Module):
    """The carry of `restart_loop`: where the run is, and the crossings recorded so far."""

    tau: Array
    state: PyTree
    sec_root: Array
    kink_root: Array
    count: Array
    n_segments: Array
    running: Array
    failed: Array
    reached_end: Array
    t_buf: Array
    state_buf: PyTree
    dir_buf: Array


def restart_loop(
    system: EventSystem,
    tau0,
    state0,
    tau_end,
    config: SolveConfig,
    *,
    direction,
    both,
    max_points,
    max_segments,
    skip_start: bool | Array = False,
):
    """Crossings of ``a = 0, b > 0`` in ``(tau0, tau_end]`` by restarting at each event.

    ``direction`` (traced, ``+-1``) is used when ``both`` is false. Returns the loop state
    (buffers of crossing times, states and directions; ``count``; failure flags).
    ``skip_start``: the start is on the section and is not itself a crossing.
    """

    def body(c: RestartState) -> RestartState:
        s_sec = sign_after(system, section_value, c.state, c.sec_root)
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
            k_sign = sign_after(system, tether_strain, c.state, c.kink_root)
        else:
            k_sign = jnp.asarray(1.0)
        # under vmap the body also runs for finished lanes: give them an empty interval
        t1 = jnp.where(c.running, tau_end, c.tau)
        sol = segment(system, c.tau, c.state, t1, (sec_sign, sec_start, k_sign), config)
        ok = event_ok(sol.result) & c.running
        ts, ys = saved(sol)
        tf = ts[-1]
        yf = jax.tree_util.tree_map(lambda u: u[-1], ys)
        any_event = sol.event_mask
        assert any_event is not None  # the segment's solve has an event
        if system.kink_events:  # which surface ended the segment: the one at zero
            on_sec = jnp.abs(section_value(system, yf)) <= jnp.abs(tether_strain(system, yf))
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
        return RestartState(
            tau=jnp.where(ok, tf, c.tau),
            state=keep(yf, c.state),
            sec_root=ev_sec,
            kink_root=ev_kink,
            count=count,
            n_segments=n_seg,
            running=running,
            failed=c.failed | ~ok,
            reached_end=c.reached_end | reached_end,
            t_buf=t_buf,
            state_buf=state_buf,
            dir_buf=dir_buf,
        )

    init = RestartState(
        tau=jnp.asarray(tau0, float),
        state=state0,
        sec_root=jnp.asarray(skip_start),
        kink_root=jnp.asarray(False),
        count=jnp.asarray(0),
        n_segments=jnp.asarray(0),
        running=jnp.asarray(True),
        failed=jnp.asarray(False),
        reached_end=jnp.asarray(False),
        t_buf=jnp.full((max_points,), jnp.nan),
        state_buf=jax.tree_util.tree_map(lambda u: jnp.full((max_points,) + u.shape, jnp.nan), state0),
        dir_buf=jnp.zeros((max_points,), int),
    )
    return jax.lax.while_loop(lambda c: c.running, body, init)
