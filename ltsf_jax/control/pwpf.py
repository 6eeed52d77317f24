"""Pulse-width pulse-frequency (PWPF) modulator: hard, and a differentiable surrogate (docs/model.md §8).

An on/off valve cannot follow a continuous force command; the PWPF modulator turns the
normalised command ``r = F/F_on`` into pulses ``u in {-1, 0, 1}`` (thrust ``F_on u``)
with a first-order filter in a feedback loop around a Schmitt trigger::

    tau_m f' = K_m (r - u) - f                               (filter)
    u -> sign(f)  when |f| >= U_on;   u -> 0  when |f| <= U_off   (trigger, U_on > U_off >= 0)

Symbols: ``gain`` = ``K_m``; ``time_constant_s`` = ``tau_m`` (s); ``u_on``, ``u_off`` =
``U_on``, ``U_off`` (units of the filter signal, i.e. of ``K_m r``); ``min_pulse_s`` the
valve's minimum on-time (s).

**Discrete step** (``dt_s`` a sample time). `PWPF.step` first updates the trigger from the
filter value ``f_k`` and the latch ``u_{k-1}``, emits ``u_k`` (held over
``[t_k, t_k + dt]``), then advances the filter *exactly* over that interval with ``r_k``
and ``u_k`` held: ``f_{k+1} = c + (f_k - c) exp(-dt/tau_m)``, ``c = K_m (r_k - u_k)``.
Switching instants are quantised to the sample grid; the filter has no discretisation
error. `static_characteristics` gives the closed-form on-time, off-time, frequency and
duty cycle of docs/model.md §8, against which the discrete modulator is tested.

**Trigger logic.** The hard latch, per side (``p`` positive, ``n`` negative valve)::

    p_keep = p_prev and not (f <= U_off and g)        (hold, unless reset)
    p      = p_keep or (f >= U_on and not n_keep)     (set)

(``n`` mirrors with ``-f``; ``g`` is the minimum-pulse gate ``t_pulse >= min_pulse_s``,
always true without a minimum pulse; a held pulse blocks the opposite valve.) The
surrogate (``temperature T > 0``, `PWPF.smooth`) replaces the steps by sigmoids of width
``T`` and the Boolean algebra by its product form (``a or b -> a + (1-a) b``,
``not a -> 1 - a``); as ``T -> 0`` it is the hard modulator (tested). It pulses only while
``T`` is small against the filter's change per step; a larger ``T`` slides into
continuous modulation. ``straight_through=True`` keeps the hard values and takes the
surrogate's gradients along them (used by `ltsf_jax.testbed.tune_pwpf`).

Reference: B. Wie, *Space Vehicle Dynamics and Control*, 2nd ed., AIAA 2008, §7.3;
T. D. Krøvel, MSc thesis, NTNU 2005 (static characteristics).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float


class PWPFState(NamedTuple):
    """Explicit state of the modulator, one entry per nozzle axis (shape ``axes``).

    - ``filter``: filter value ``f`` (units of ``K_m r``);
    - ``latch``: trigger output of the previous step, in {-1, 0, 1} (hard) or [-1, 1]
      (surrogate);
    - ``pulse_time_s``: how long the current pulse has been on (0 when off), s; used only
      for the minimum pulse.
    """

    filter: Float[Array, "*axes"]
    latch: Float[Array, "*axes"]
    pulse_time_s: Float[Array, "*axes"]


class PWPFCharacteristics(NamedTuple):
    """Static characteristics for a constant command (``inf``/0 in dead zone and saturation)."""

    on_time_s: Float[Array, "*n"]
    off_time_s: Float[Array, "*n"]
    frequency_hz: Float[Array, "*n"]
    duty_cycle: Float[Array, "*n"]


def _concrete_float(value):
    """``float(value)`` if concrete, else ``None`` (a tracer under jit/grad)."""
    if isinstance(value, jax.core.Tracer):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


class PWPF(eqx.Module):
    """PWPF modulator (docs/model.md §8); ``temperature = 0`` is the hard one, ``> 0`` its surrogate.

    **Fields:**
    - ``gain``: filter gain ``K_m`` (> 0).
    - ``time_constant_s``: filter time constant ``tau_m`` (> 0), s.
    - ``u_on``, ``u_off``: trigger thresholds, ``u_on > u_off >= 0``.
    - ``min_pulse_s``: valve minimum on-time (>= 0), s (static).
    - ``temperature``: hysteresis smoothing width ``T`` (>= 0, units of ``f``); 0 = hard
      (static).
    - ``straight_through``: with ``temperature > 0``, hard values with surrogate gradients
      (static).

    The four numbers may be floats or JAX arrays (to tune them by gradient); they are
    validated when concrete. Use ``init(shape)`` and ``step(state, command, dt_s)``.
    """

    gain: Float[Array, ""] | float = 4.5
    time_constant_s: Float[Array, ""] | float = 0.15
    u_on: Float[Array, ""] | float = 0.45
    u_off: Float[Array, ""] | float = 0.15
    min_pulse_s: float = eqx.field(default=0.0, static=True)
    temperature: float = eqx.field(default=0.0, static=True)
    straight_through: bool = eqx.field(default=False, static=True)

    def __check_init__(self):
        vals = {n: _concrete_float(getattr(self, n)) for n in ("gain", "time_constant_s", "u_on", "u_off")}
        for name in ("gain", "time_constant_s"):
            v = vals[name]
            if v is not None and not (math.isfinite(v) and v > 0.0):
                raise ValueError(
                    f"{name} must be finite and > 0 (allowed range (0, inf)), got {getattr(self, name)!r}"
                )
        on, off = vals["u_on"], vals["u_off"]
        if off is not None and not (math.isfinite(off) and off >= 0.0):
            raise ValueError(f"u_off must be finite and >= 0 (allowed range [0, u_on)), got {self.u_off!r}")
        if on is not None and not (math.isfinite(on) and on > 0.0):
            raise ValueError(f"u_on must be finite and > 0 (allowed range (u_off, inf)), got {self.u_on!r}")
        if on is not None and off is not None and not on > off:
            raise ValueError(
                f"u_on must exceed u_off (allowed range u_on > u_off >= 0), got u_on={on!r}, u_off={off!r}"
            )
        for name in ("min_pulse_s", "temperature"):
            v = _concrete_float(getattr(self, name))
            if not (v is not None and math.isfinite(v) and v >= 0.0):
                raise ValueError(
                    f"{name} must be a finite float >= 0 (allowed range [0, inf)), got "
                    f"{getattr(self, name)!r}"
                )

    # --- derived quantities ---------------------------------------------------------
    @property
    def dead_zone(self) -> Float[ArrayLike, ""]:
        """``r_d = U_on/K_m``: commands ``|r| <= r_d`` give no pulse."""
        return self.u_on / self.gain

    @property
    def saturation(self) -> Float[ArrayLike, ""]:
        """``r_s = 1 + U_off/K_m``: commands ``|r| >= r_s`` keep the valve open."""
        return 1.0 + self.u_off / self.gain

    @property
    def min_on_time_s(self) -> Float[ArrayLike, ""]:
        """Shortest pulse ``max(-tau_m ln(1 - h/K_m), min_pulse_s)``, s."""
        return jnp.maximum(
            -self.time_constant_s * jnp.log1p(-(self.u_on - self.u_off) / self.gain), self.min_pulse_s
        )

    def smooth(self, temperature: float, straight_through: bool = False) -> PWPF:
        """The same modulator with the surrogate trigger of this ``temperature`` (0 = hard).

        ``straight_through=True``: outputs and states are the hard modulator's, gradients
        those of the surrogate evaluated along the hard trajectory (straight-through
        estimator); this avoids the surrogate's sliding regime when tuning.
        """
        return dataclasses.replace(
            self, temperature=float(temperature), straight_through=bool(straight_through)
        )

    def hard(self) -> PWPF:
        """The same modulator with the hard trigger."""
        return self.smooth(0.0)

    # --- optax-style pure pair ----------------------------------------------------------
    def init(self, shape: tuple[int, ...] = ()) -> PWPFState:
        """Zero state (filter 0, valve closed) for nozzle axes of ``shape``."""
        z = jnp.zeros(shape, dtype=float)
        return PWPFState(filter=z, latch=z, pulse_time_s=z)

    def step(
        self,
        state: PWPFState,
        command: Float[ArrayLike, "*axes"],
        dt_s: Float[Array | np.ndarray, ""] | float,
    ) -> tuple[PWPFState, Float[Array, "*axes"]]:
        """Advance one sample: trigger on ``f_k``, emit ``u_k``, filter exactly over ``dt_s``.

        ``command`` is the normalised command ``r = F/F_on`` per nozzle axis (broadcast
        against the state). Returns ``(new_state, u_k)``; ``u_k`` is in {-1, 0, 1} for the
        hard modulator and in [-1, 1] for the surrogate.
        """
        f, latch, pulse_t = state
        r = jnp.asarray(command, dtype=float)
        if self.temperature == 0.0:
            u = self._trigger_hard(f, latch, pulse_t)
        elif self.straight_through:
            soft = self._trigger_smooth(f, latch, pulse_t)
            u = jax.lax.stop_gradient(self._trigger_hard(f, latch, pulse_t) - soft) + soft
        else:
            u = self._trigger_smooth(f, latch, pulse_t)
        c = self.gain * (r - u)
        f_new = c + (f - c) * jnp.exp(-dt_s / self.time_constant_s)
        # time on in the current pulse; restarts when the valve opens or reverses
        pulse_new = (pulse_t * jnp.clip(u * latch, 0.0, 1.0) + dt_s) * jnp.abs(u)
        return PWPFState(f_new, u, pulse_new), u

    def _gate_hard(self, pulse_t):
        return True if self.min_pulse_s == 0.0 else pulse_t >= self.min_pulse_s

    def _trigger_hard(self, f, latch, pulse_t):
        gate = self._gate_hard(pulse_t)
        p_keep = (latch > 0.5) & ~((f <= self.u_off) & gate)
        n_keep = (latch < -0.5) & ~((f >= -self.u_off) & gate)
        p = p_keep | ((f >= self.u_on) & ~n_keep)
        n = n_keep | ((f <= -self.u_on) & ~p_keep)
        return p.astype(float) - n.astype(float)

    def _trigger_smooth(self, f, latch, pulse_t):
        T = self.temperature
        if self.min_pulse_s == 0.0:
            gate = 1.0
        else:
            gate = jax.nn.sigmoid((pulse_t - self.min_pulse_s) / (T * self.time_constant_s))
        sig = jax.nn.sigmoid
        p_keep = jnp.maximum(latch, 0.0) * (1.0 - (1.0 - sig((f - self.u_off) / T)) * gate)
        n_keep = jnp.maximum(-latch, 0.0) * (1.0 - (1.0 - sig((-f - self.u_off) / T)) * gate)
        p = p_keep + (1.0 - p_keep) * sig((f - self.u_on) / T) * (1.0 - n_keep)
        n = n_keep + (1.0 - n_keep) * sig((-f - self.u_on) / T) * (1.0 - p_keep)
        return p - n


@eqx.filter_jit
def simulate_pwpf(
    pwpf: PWPF, commands: Float[ArrayLike, " n *axes"], dt_s: float, state: PWPFState | None = None
) -> tuple[PWPFState, Float[Array, " n *axes"]]:
    """Run the modulator over a command sequence (time on the leading axis).

    Returns ``(final_state, outputs)`` with ``outputs[k] = u_k``.
    """
    commands = jnp.asarray(commands, dtype=float)
    if state is None:
        state = pwpf.init(commands.shape[1:])

    def body(s, r):
        return pwpf.step(s, r, dt_s)

    return jax.lax.scan(body, state, commands)


def static_characteristics(pwpf: PWPF, command: Float[ArrayLike, "*n"]) -> PWPFCharacteristics:
    """Closed-form on-time, off-time, pulse frequency and duty cycle for constant commands.

    See the module docstring (continuous time, hard trigger, minimum pulse included).
    ``command`` is ``r = F/F_on``; the sign only picks the nozzle, so the result depends
    on ``|r|``. Dead zone: on 0, off ``inf``, frequency 0, duty 0; saturation: on ``inf``,
    off 0, frequency 0, duty 1; NaN where a minimum pulse makes the opposite valve fire.
    """
    a = jnp.abs(jnp.asarray(command, dtype=float))
    K, tau, on, off = pwpf.gain, pwpf.time_constant_s, pwpf.u_on, pwpf.u_off
    dead = K * a <= on
    sat = K * (a - 1.0) >= off
    pulsing = ~(dead | sat)
    # Safe arguments outside the pulsing range (where() picks the branch afterwards).
    lo = jnp.where(pulsing, K * (a - 1.0), off - 1.0)
    hi = jnp.where(pulsing, K * a, on + 1.0)
    t_on0 = tau * jnp.log((on - lo) / (off - lo))
    t_on = jnp.maximum(t_on0, pwpf.min_pulse_s)
    f_end = lo + (on - lo) * jnp.exp(-t_on / tau)
    t_off = tau * jnp.log((hi - f_end) / (hi - on))
    period = t_on + t_off
    chatter = pulsing & (f_end <= -on)  # the minimum pulse fires the opposite valve
    nan, inf = jnp.nan, jnp.inf
    t_on, t_off, period = (jnp.where(chatter, nan, x) for x in (t_on, t_off, period))
    return PWPFCharacteristics(
        on_time_s=jnp.where(pulsing, t_on, jnp.where(dead, 0.0, inf)),
        off_time_s=jnp.where(pulsing, t_off, jnp.where(dead, inf, 0.0)),
        frequency_hz=jnp.where(pulsing, 1.0 / period, 0.0),
        duty_cycle=jnp.where(pulsing, t_on / period, jnp.where(dead, 0.0, 1.0)),
    )


def characteristics_from_pulses(outputs: Float[ArrayLike, " n *axes"], dt_s: float) -> PWPFCharacteristics:
    """Measure on-time, off-time, frequency and duty cycle from an output record.

    Uses the whole cycles between the first and the last rising edge of ``|u|`` (so the
    start-up transient before the first pulse is skipped). Axes with fewer than two
    pulses report the dead-zone or saturation values (duty = fraction of time on).
    NumPy post-processing, outside ``jit``.
    """
    on = np.abs(np.asarray(outputs)) > 0.5
    n = on.shape[0]
    flat = on.reshape(n, -1)
    res = np.zeros((4, flat.shape[1]))
    for j in range(flat.shape[1]):
        x = flat[:, j]
        rise = np.flatnonzero(x[1:] & ~x[:-1]) + 1
        if rise.size < 2:
            duty = x.mean()
            res[:, j] = (np.inf, 0.0, 0.0, 1.0) if duty > 0.5 else (0.0, np.inf, 0.0, 0.0)
            continue
        i0, i1 = rise[0], rise[-1]
        cycles = rise.size - 1
        period = (i1 - i0) * dt_s / cycles
        t_on = x[i0:i1].sum() * dt_s / cycles
        res[:, j] = (t_on, period - t_on, 1.0 / period, t_on / period)
    shape = on.shape[1:]
    return PWPFCharacteristics(*(jnp.asarray(r.reshape(shape)) for r in res))


def measure_characteristics(
    pwpf: PWPF, command: Float[ArrayLike, "*n"], *, dt_s: float, duration_s: float
) -> PWPFCharacteristics:
    """Static characteristics measured by running the (discrete) modulator.

    Holds each ``command`` constant for ``duration_s`` with sample time ``dt_s`` and reads
    the pulses with `characteristics_from_pulses`; compare with `static_characteristics`
    (they agree to ``O(dt_s)`` per switch).
    """
    for name, v in (("dt_s", dt_s), ("duration_s", duration_s)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"{name} must be finite and > 0 (allowed range (0, inf)), got {v!r}")
    n = int(math.ceil(duration_s / dt_s))
    r = jnp.broadcast_to(jnp.asarray(command, dtype=float), (n, *jnp.shape(command)))
    _, u = simulate_pwpf(pwpf, r, float(dt_s))
    return characteristics_from_pulses(u, dt_s)
