"""The rig of the virtual ground experiment: its sensors, valves and gas, and the
sampled-data loop that runs it (docs/model.md §8).

- an overhead camera measures the positions at ``camera_rate_hz`` (25 Hz) with Gaussian
  noise ``camera_noise_m`` (per axis) and a latency ``camera_latency_s``;
- velocities are backward finite differences over ``velocity_frames`` frames;
- the on-board computer computes the equivalent force (`ltsf_jax.testbed.plant`) from
  the measurements with its nominal mass;
- one PWPF modulator (`ltsf_jax.control.pwpf.PWPF`) per nozzle axis, sampled at
  ``control_rate_hz``, fires the nozzles at ``thrust_N`` (with the valve's minimum pulse);
- the true mass falls linearly from ``mass_start_kg`` (9.75 kg) to ``mass_end_kg``
  (9.25 kg) over ``gas_duration_s`` (150 s, the longest run);
- the plant (tethers, thrust, true mass) is integrated with fixed-step RK4 at the
  control rate (thrust piecewise constant on that grid).
"""

from __future__ import annotations

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PRNGKeyArray

from ..control.pwpf import PWPF
from ..core.validation import check_finite, check_int, check_non_negative, check_positive
from ..physics.dynamics import require_symmetric
from ..physics.orbit import require_circular
from ..physics.params import one_value
from ..physics.situations import Situation, get_situation
from ..solvers.integrate import Trajectory
from .plant import equivalent_acceleration, initial_table_state, mother_held, table_acceleration, table_plant
from .similarity import TestbedParams

THRUSTERS = ("pwpf", "continuous")
SAMPLING = ("camera", "exact")


class Testbed(eqx.Module):
    """A ground testbed rig: the similar system plus its sensors, valves and gas (docs/model.md §8).

    **Fields:**
    - ``params``: `~ltsf_jax.testbed.similarity.TestbedParams` (from `testbed_for`).
    - ``thrust_N``: thrust ``F_on`` of a nozzle axis when open (> 0), N.
    - ``pwpf``: the per-axis `~ltsf_jax.control.pwpf.PWPF` (its ``min_pulse_s`` is the valve's).
      Default ``K_m = 20, tau_m = 0.5 s, U_on = 0.3, U_off = 0.1``, 10 ms valve: a dead
      zone of 1.5 % and a static error near 1 % of ``thrust_N`` (our design for this rig;
      the paper does not give its values). The textbook ``K_m = 4.5, tau_m = 0.15 s,
      U_on = 0.45, U_off = 0.15`` has a 10 % dead zone, too coarse for the 0.01–0.1 N
      equivalent forces here: the mother's forces vanish in it and the formation's centre
      drifts off the table (Coriolis coupling lost, docs/model.md §3).
    - ``control_rate_hz``: PWPF/valve sample rate; a multiple of ``camera_rate_hz``.
    - ``camera_rate_hz`` (25 Hz), ``camera_noise_m`` (std per axis, >= 0),
      ``camera_latency_s`` (>= 0, rounded to the control period).
    - ``velocity_frames``: frames spanned by the backward finite-difference velocity (>= 1).
    - ``mass_start_kg``, ``mass_end_kg``: true mass at the start and after
      ``gas_duration_s`` (linear in time; the on-board computer uses ``params.mass_kg``).
    - ``gas_duration_s``: longest run the gas allows (150 s).
    - ``field_of_view_m``: side of the square the camera sees (1.6 m); the tethered
      formation (span ``2 L_g0``) must fit in it.
    """

    __test__ = False  # not a pytest test class despite the name

    params: TestbedParams
    thrust_N: float = 0.15
    pwpf: PWPF = PWPF(gain=20.0, time_constant_s=0.5, u_on=0.3, u_off=0.1, min_pulse_s=0.01)
    control_rate_hz: float = 250.0
    camera_rate_hz: float = 25.0
    camera_noise_m: float = 5e-4
    camera_latency_s: float = 0.04
    velocity_frames: int = 1
    mass_start_kg: float = 9.75
    mass_end_kg: float = 9.25
    gas_duration_s: float = 150.0
    field_of_view_m: float = 1.6

    def __check_init__(self):
        if not isinstance(self.params, TestbedParams):
            raise ValueError(
                f"params must be a TestbedParams (see testbed_for), got {type(self.params).__name__}"
            )
        require_circular(self.params.formation, "Testbed", "its plant emulates a circular orbit")
        require_symmetric(
            self.params.formation, "Testbed", "its plant and thrusters are those of three equal simulators"
        )
        for name in (
            "thrust_N",
            "control_rate_hz",
            "camera_rate_hz",
            "mass_start_kg",
            "mass_end_kg",
            "gas_duration_s",
            "field_of_view_m",
        ):
            check_positive(name, getattr(self, name))
        for name in ("camera_noise_m", "camera_latency_s"):
            check_non_negative(name, getattr(self, name))
        check_int("velocity_frames", self.velocity_frames)
        ratio = self.control_rate_hz / self.camera_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"control_rate_hz must be an integer multiple of camera_rate_hz (>= 1x), got "
                f"{self.control_rate_hz!r} Hz for a {self.camera_rate_hz!r} Hz camera"
            )
        span = 2.0 * one_value(self.params.rest_length_m, "rest_length_m")
        if span >= self.field_of_view_m:
            raise ValueError(
                f"field_of_view_m={self.field_of_view_m!r} m is too small for the tethers: the formation "
                "spans "
                f"2 L_g0 = {span!r} m (plus stretch); allowed range field_of_view_m > {span!r}"
            )

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def ticks_per_frame(self) -> int:
        return int(round(self.control_rate_hz / self.camera_rate_hz))

    @property
    def latency_ticks(self) -> int:
        return int(round(self.camera_latency_s * self.control_rate_hz))

    def ideal(self) -> Testbed:
        """The same rig without noise, latency or mass loss (sampling and PWPF remain)."""
        m = self.params.mass_kg
        return dataclasses.replace(
            self, camera_noise_m=0.0, camera_latency_s=0.0, mass_start_kg=m, mass_end_kg=m
        )


class ExperimentRecord(eqx.Module):
    """What a virtual experiment records, frame by frame (camera rate), in testbed SI.

    Table coordinates ``(a, b)`` are the situation's in-plane axes (docs/model.md §3).

    - ``t_s`` (n,), ``nu_g`` (n,) = ``Omega_g t``;
    - ``positions_m`` (n, 3, 2): camera measurements of S0, S1, S2 (noise included);
    - ``true_positions_m``, ``true_velocities_m_s`` (n, 3, 2): the simulated truth;
    - ``command_N`` (n, 3, 2): equivalent force the on-board computer commanded;
    - ``thrust_N`` (n, 3, 2): mean thrust delivered over the frame that follows;
    - ``valve_open`` (n, 3, 2): fraction of that frame each nozzle axis was firing;
    - ``mass_kg`` (n,): true simulator mass;
    - ``tether_distances_m`` (n, 2): measured ``d_g01``, ``d_g02``;
    - ``angle_rad`` (n,): measured, unwrapped angle of S1 about S0;
    - ``spin_ratio`` (n,): ``omega_g/Omega_g`` by central finite differences of
      ``angle_rad`` over ``±spin_window`` frames;
    - ``motion_class``: ``"pendulum-like"``, ``"spinning"`` or ``"irregular"`` (docs/model.md §7,
      from the measured record); ``diagnostics``: the numbers it was decided from;
    - ``in_view``: every measured body stayed inside the camera's field of view;
    - ``peak_command_ratio``: ``max |command_N| / thrust_N`` over the run.
    """

    t_s: Float[Array, " n"]
    nu_g: Float[Array, " n"]
    positions_m: Float[Array, "n 3 2"]
    true_positions_m: Float[Array, "n 3 2"]
    true_velocities_m_s: Float[Array, "n 3 2"]
    command_N: Float[Array, "n 3 2"]
    thrust_N: Float[Array, "n 3 2"]
    valve_open: Float[Array, "n 3 2"]
    mass_kg: Float[Array, " n"]
    tether_distances_m: Float[Array, "n 2"]
    angle_rad: Float[Array, " n"]
    spin_ratio: Float[Array, " n"]
    motion_class: str = eqx.field(static=True)
    diagnostics: dict = eqx.field(static=True)
    in_view: bool = eqx.field(static=True)
    peak_command_ratio: float = eqx.field(static=True)
    situation: Situation = eqx.field(static=True)
    orbit_rate_rad_s: float = eqx.field(static=True)
    rest_length_m: float = eqx.field(static=True)

    def as_trajectory(self) -> Trajectory:
        """The true states as a `Trajectory` (orbital-frame axes), for the similarity maps."""
        basis = jnp.asarray(self.situation.basis)
        return Trajectory(
            t_s=self.t_s,
            positions_m=self.true_positions_m @ basis,
            velocities_m_s=self.true_velocities_m_s @ basis,
            result=diffrax.RESULTS.successful,
            success=jnp.all(jnp.isfinite(self.true_positions_m)),
            num_steps=jnp.asarray(self.t_s.size),
            orbit_rate_rad_s=self.orbit_rate_rad_s,
            length_unit_m=self.rest_length_m,
            situation=self.situation,
            rest_length_m=jnp.full((self.t_s.shape[0], 2), self.rest_length_m),
            model="testbed",
        )


def rk4_step(plant, y, thrust, mass, dt):
    """One RK4 step of the table plant; ``thrust`` is an array (held) or a function of ``y``."""

    def f(y):
        F = thrust(y) if callable(thrust) else thrust
        return jnp.stack([y[1], table_acceleration(plant, y[0], F, mass)])

    k1 = f(y)
    k2 = f(y + 0.5 * dt * k1)
    k3 = f(y + 0.5 * dt * k2)
    k4 = f(y + dt * k3)
    return y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def sampled_loop(
    plant,
    pwpf,
    nums,
    y0,
    key,
    *,
    n_frames,
    ticks_per_frame,
    latency_ticks,
    velocity_frames,
    thrusters,
    sampling,
):
    """The sampled-data experiment (no jit here; `run_sampled_loop` is the jitted entry)."""
    dt = nums["dt_s"]
    frame_dt = dt * ticks_per_frame
    m_cmd, F_on = nums["mass_kg"], nums["thrust_N"]
    active = jnp.ones((3, 1)) if not plant.mother_held else jnp.array([[0.0], [1.0], [1.0]])

    def command(r, v):
        return active * (m_cmd * equivalent_acceleration(plant, r, v))

    # Frame history for the finite-difference velocity: earlier frames as if the start
    # state had moved uniformly before t = 0.
    lags = jnp.arange(velocity_frames, 0, -1, dtype=float)[:, None, None] * frame_dt
    hist0 = y0[0][None] - lags * y0[1][None]
    cmd0 = command(y0[0], y0[1])
    queue0 = jnp.broadcast_to(cmd0, (latency_ticks, 3, 2))
    pwpf_state0 = pwpf.init((3, 2))

    def tick(carry, _):
        y, ps, queue, cmd, i = carry
        t = i.astype(dt.dtype) * dt  # (the tick count as a float: no implicit promotion)
        if sampling == "exact":
            cmd = command(y[0], y[1])
        if latency_ticks > 0:
            applied = queue[0]
            queue = jnp.concatenate([queue[1:], cmd[None]], axis=0)
        else:
            applied = cmd
        if thrusters == "pwpf":
            ps, u = pwpf.step(ps, applied / F_on, dt)
            thrust = F_on * u * active
            open_ = jnp.abs(u) * active
        else:
            thrust, open_ = applied, jnp.zeros((3, 2))
        mass = nums["mass0_kg"] + nums["mass_rate_kg_s"] * (t + 0.5 * dt)
        if sampling == "exact" and thrusters == "continuous":
            # ideal actuator: the equivalent force of the state at every RK4 stage
            y = rk4_step(plant, y, lambda yy: command(yy[0], yy[1]), mass, dt)
        else:
            y = rk4_step(plant, y, thrust, mass, dt)
        return (y, ps, queue, cmd, i + 1), (thrust, open_)

    def frame(carry, k):
        y, ps, queue, hist, cmd, i, key = carry
        key, sub = jax.random.split(key)
        meas = y[0] + nums["noise_m"] * jax.random.normal(sub, (3, 2))
        if sampling == "camera":
            vel = (meas - hist[0]) / (velocity_frames * frame_dt)
            cmd = command(meas, vel)
        else:
            cmd = command(y[0], y[1])
        hist = jnp.concatenate([hist[1:], meas[None]], axis=0)
        y_frame, t_frame = y, i.astype(dt.dtype) * dt
        (y, ps, queue, cmd_last, i), (thrust, open_) = jax.lax.scan(
            tick, (y, ps, queue, cmd, i), None, length=ticks_per_frame
        )
        mass = nums["mass0_kg"] + nums["mass_rate_kg_s"] * t_frame
        out = (t_frame, meas, y_frame[0], y_frame[1], cmd, thrust.mean(0), open_.mean(0), mass)
        return (y, ps, queue, hist, cmd, i, key), out

    carry0 = (y0, pwpf_state0, queue0, hist0, cmd0, jnp.zeros((), dtype=int), key)
    _, outs = jax.lax.scan(frame, carry0, jnp.arange(n_frames))
    return outs


run_sampled_loop = eqx.filter_jit(sampled_loop)


def check_duration(testbed: Testbed, duration_s) -> float:
    """A run length between one emulated orbit and the gas supply (default: all the gas), s."""
    duration_s = check_finite("duration_s", testbed.gas_duration_s if duration_s is None else duration_s)
    period = testbed.params.orbital_period_s
    if duration_s < period:
        raise ValueError(
            f"duration_s={duration_s!r} s is shorter than one emulated orbit (2 pi/Omega_g = {period:.2f} "
            "s); "
            f"allowed range [{period:.2f}, {testbed.gas_duration_s!r}] s"
        )
    if duration_s > testbed.gas_duration_s * (1.0 + 1e-12):
        raise ValueError(
            f"duration_s={duration_s!r} s exceeds the gas supply (gas_duration_s = "
            f"{testbed.gas_duration_s!r} s); "
            f"allowed range [{period:.2f}, {testbed.gas_duration_s!r}] s"
        )
    return duration_s


def loop_numbers(testbed: Testbed, mass_loss: bool) -> dict:
    """The rig's numbers as arrays for `sampled_loop` (one compile serves every rig)."""
    f = lambda v: jnp.asarray(v, dtype=float)
    m = one_value(testbed.params.mass_kg, "mass_kg")  # equal simulators (the Testbed requires them)
    m0, m1 = (testbed.mass_start_kg, testbed.mass_end_kg) if mass_loss else (m, m)
    return dict(
        dt_s=f(testbed.control_period_s),
        mass_kg=f(m),
        thrust_N=f(testbed.thrust_N),
        noise_m=f(testbed.camera_noise_m),
        mass0_kg=f(m0),
        mass_rate_kg_s=f((m1 - m0) / testbed.gas_duration_s),
    )


def simulate_rig(
    testbed,
    situation,
    theta0,
    omega_ratio,
    *,
    duration_s,
    key,
    thrusters,
    sampling,
    mass_loss,
    mother,
    pwpf=None,
):
    """Run `sampled_loop` for a rig from the unstretched start; returns ``(outputs, situation)``."""
    sit = get_situation(situation)
    held = mother_held(sit, mother)
    plant = table_plant(testbed.params, sit, held)
    y0 = initial_table_state(testbed.params, sit, theta0, omega_ratio)
    n_frames = int(round(duration_s * testbed.camera_rate_hz)) + 1
    return run_sampled_loop(
        plant,
        testbed.pwpf if pwpf is None else pwpf,
        loop_numbers(testbed, mass_loss),
        y0,
        key,
        n_frames=n_frames,
        ticks_per_frame=testbed.ticks_per_frame,
        latency_ticks=testbed.latency_ticks if sampling == "camera" else 0,
        velocity_frames=int(testbed.velocity_frames),
        thrusters=thrusters,
        sampling=sampling,
    ), sit


def as_key(key) -> PRNGKeyArray:
    """A `jax.random` key from a key, an int seed or ``None`` (seed 0)."""
    if key is None:
        return jax.random.PRNGKey(0)
    if isinstance(key, int):
        return jax.random.PRNGKey(key)
    return key
