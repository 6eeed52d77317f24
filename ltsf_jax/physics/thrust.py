"""Thrust: a bounded control force on each sub-satellite over time (docs/model.md §12).

A thruster on sub-satellite ``S_i`` pushes it with ``F_i(t) = F_r e_r + F_t e_t``, where
``e_r = (r_i - r_0)/|r_i - r_0|`` points out along its tether and ``e_t = n x e_r / |n x e_r|``
is the direction of increasing angle ``alpha`` in the situation's plane (``n = e_b x e_a``,
docs/model.md §3; in situation 1, ``n = +y`` and ``e_t = cos(alpha) e_a - sin(alpha) e_b``).
The same ``(F_r, F_t)`` on both sub-satellites is a pure torque on the line S2–S0–S1: it
spins the formation up (``F_t`` of the sign of the spin wanted) or down. The force acts on the
sub-satellite only (no reaction on the mother); its power ``F_i . v_i`` (velocities in the
rotating frame: the Coriolis force does no work) changes the Jacobi integral,
``m1 dJ/dt = sum_i F_i . v_i`` (§12).

`ThrustSchedule` is the user's program in SI: each component's force at given times,
between them a monotone cubic (PCHIP: it never leaves its two knots' range, so knots within
a bound keep the force within it), straight lines, or held (``"hold"``: an on/off
thruster's pulses); before the first time and after the last the thrusters are off.
`ThrustSchedule.pulsed` turns a continuous program into an on/off thruster's pulses through
the PWPF modulator (`ltsf_jax.control.pwpf`). `Thrust` is the same program in the model's
units, the form the vector field reads; its knot values are arrays, so derivatives with
respect to them flow through a solve (a thrust program designed by gradient).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..control.pwpf import PWPF, simulate_pwpf
from ..core.validation import check_choice, check_knot_times, check_positive
from .reel import dense_times, hermite, pchip_slopes

INTERPOLATIONS = ("pchip", "linear", "hold")
THRUSTED_BODIES = (1, 2)
"""The bodies a thruster may sit on: the sub-satellites S1 and S2."""
PEAK_SAMPLES = 64
"""Samples per interval at which a cubic program's peak force is read."""


def held(t, y, at, xp=jnp) -> Array:
    """The zero-order hold of knot values ``y`` (k, ...) at times ``at`` (any shape): ``y[i]`` on
    ``[t_i, t_{i+1})``, 0 before ``t_0`` and from ``t_{k-1}`` on (the thrusters off)."""
    at = xp.asarray(at, dtype=t.dtype)
    i = xp.clip(xp.searchsorted(t, at, side="right") - 1, 0, t.shape[0] - 1)
    on = ((at >= t[0]) & (at < t[-1])).reshape(at.shape + (1,) * (y.ndim - 1))
    return xp.where(on, y[i], 0.0)


class Thrust(eqx.Module):
    """A thrust program in the model's units (module docstring).

    **Fields:** ``tau`` (k,) knots of ``tau = Omega t``, increasing; ``accel`` (k, 2, 2): the
    force on S1 and S2 (axis 1) as ``(radial, tangential)`` (axis 2) over ``m_i Omega^2 L0``, at
    the knots; ``slopes`` (k, 2, 2) their rates ``d/dtau`` (`pchip_slopes`; zero for
    ``"linear"`` and ``"hold"``, which do not read them); ``interpolation`` (static).
    """

    tau: Float[Array, " k"]
    accel: Float[Array, "k 2 2"]
    slopes: Float[Array, "k 2 2"]
    interpolation: str = eqx.field(static=True, default="pchip")

    @classmethod
    def of(cls, tau, accel, interpolation: str = "pchip") -> Thrust:
        """The program through knots ``(tau, accel)``, its slopes by `pchip_slopes`; traced arrays welcome."""
        tau, accel = jnp.asarray(tau, dtype=float), jnp.asarray(accel, dtype=float)
        slopes = pchip_slopes(tau, accel) if interpolation == "pchip" else jnp.zeros_like(accel)
        return cls(tau, accel, slopes, interpolation)

    def at(self, tau) -> Array:
        """``(2, 2)``: each sub-satellite's ``(radial, tangential)`` acceleration at ``tau`` (a scalar)."""
        if self.interpolation == "hold":
            return held(self.tau, self.accel, tau)
        flat = self.accel.reshape(self.accel.shape[0], -1)
        slopes = self.slopes.reshape(flat.shape)
        out = [
            hermite(self.tau, flat[:, j], slopes[:, j], tau, self.interpolation == "linear")[0]
            for j in range(4)
        ]
        inside = (tau >= self.tau[0]) & (tau <= self.tau[-1])
        return jnp.where(inside, jnp.stack(out).reshape(2, 2), 0.0)


def thrust_directions(rel: tuple, situation) -> tuple[list, list]:
    """``(e_r, e_t)`` as component lists of the separation ``rel = r_i - r_0`` (components, any
    equal shapes): along the tether, and ``n x e_r`` normalised with ``n = e_b x e_a``."""
    n = np.cross(situation.e_b, situation.e_a)
    d = jnp.sqrt(sum(u * u for u in rel))
    e_r = [u / d for u in rel]
    t = [n[1] * e_r[2] - n[2] * e_r[1], n[2] * e_r[0] - n[0] * e_r[2], n[0] * e_r[1] - n[1] * e_r[0]]
    norm = jnp.sqrt(sum(u * u for u in t))
    return e_r, [u / norm for u in t]


def push_components(a, r: list, situation) -> list:
    """Each sub-satellite's push ``a_r e_r + a_t e_t`` as components ``[[x, y, z] of S1, of S2]``,
    from ``a`` (..., 2, 2) (S1, S2; radial, tangential) and positions ``r`` (three bodies'
    component lists, shapes matching ``a``'s leading ones)."""
    out = []
    for b in (1, 2):
        e_r, e_t = thrust_directions(tuple(r[b][k] - r[0][k] for k in range(3)), situation)
        out.append([a[..., b - 1, 0] * e_r[k] + a[..., b - 1, 1] * e_t[k] for k in range(3)])
    return out


def thrust_components(tau, r: list, thrust: Thrust, situation) -> list:
    """`push_components` of ``thrust`` at ``tau``: the thrust's accelerations in the L0 unit."""
    return push_components(thrust.at(tau), r, situation)


def force_table(name: str, forces, times: int, bodies: int) -> np.ndarray:
    """``forces`` as a (k, 2, 2) float array (both sub-satellites; zeros on one without a
    thruster), or a one-line error."""
    a = np.asarray(forces, dtype=float)
    if a.ndim == 2 and a.shape[1:] == (2,):
        a = np.repeat(a[:, None, :], bodies, axis=1)
    if a.ndim != 3 or a.shape[0] != times or a.shape[1:] != (bodies, 2):
        raise ValueError(
            f"{name} must be one (radial, tangential) pair per time, or one per time and body, i.e. shape "
            f"({times}, 2) or ({times}, {bodies}, 2), got {a.shape}"
        )
    if not np.isfinite(a).all():
        k, i, j = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(
            f"{name} must be finite, got {float(a[k, i, j])!r} at knot {k} (body {i}, component {j})"
        )
    return a


def nested_tuple(value):
    """Nested lists as nested tuples (a schedule's fields stay hashable)."""
    return tuple(nested_tuple(v) for v in value) if isinstance(value, list) else value


class ThrustSchedule(eqx.Module):
    """A thrust program in SI on the sub-satellites (docs/model.md §12).

    **Fields:** ``times_s``: knot times, s, strictly increasing, from ``>= 0``; ``forces_N``: the
    force at each time as ``(radial, tangential)``, N, one pair for every thrusted body or one
    per body (shape ``(k, 2)`` or ``(k, len(bodies), 2)``); ``bodies``: the thrusted bodies, a
    subset of ``(1, 2)`` (S1, S2); ``interpolation``: ``"pchip"``, ``"linear"`` or ``"hold"``;
    ``max_force_N``: the thrusters' bound on each component, N (``None``: unbounded), which the
    program may not exceed. Outside ``[times_s[0], times_s[-1]]`` the thrusters are off.
    """

    times_s: tuple[float, ...] = eqx.field(converter=lambda t: tuple(float(v) for v in np.ravel(t)))
    forces_N: tuple = eqx.field(converter=lambda f: nested_tuple(np.asarray(f, dtype=float).tolist()))
    bodies: tuple[int, ...] = THRUSTED_BODIES
    interpolation: str = "pchip"
    max_force_N: float | None = None

    def __check_init__(self):
        t = check_knot_times("times_s", self.times_s)
        bodies = tuple(self.bodies) if isinstance(self.bodies, (tuple, list)) else (self.bodies,)
        if not bodies or len(set(bodies)) != len(bodies) or any(b not in THRUSTED_BODIES for b in bodies):
            raise ValueError(
                "bodies must name distinct sub-satellites among 1 (S1) and 2 (S2), the bodies a thruster "
                f"sits on (S0, the mother, has none), got {self.bodies!r}"
            )
        force_table("forces_N", self.forces_N, t.size, len(bodies))
        check_choice("interpolation", self.interpolation, INTERPOLATIONS)
        if self.max_force_N is not None:
            bound = check_positive("max_force_N", self.max_force_N)
            peak = self.peak_force_N
            if peak > bound * (1.0 + 1e-9):
                raise ValueError(
                    f"the program's force reaches {peak:.4g} N, above max_force_N = {bound:g} N: lower the "
                    "knots' forces or raise the bound"
                )

    @property
    def duration_s(self) -> float:
        """The last knot's time, s: the thrusters are off from then on."""
        return self.times_s[-1]

    def table(self) -> np.ndarray:
        """``(k, 2, 2)``: the force on S1 and S2 (zeros without a thruster) as (radial, tangential), N."""
        per_body = force_table("forces_N", self.forces_N, len(self.times_s), len(self.bodies))
        out = np.zeros((len(self.times_s), 2, 2))
        for j, b in enumerate(self.bodies):
            out[:, b - 1] = per_body[:, j]
        return out

    def evaluate(self, t_s) -> np.ndarray:
        """``(..., 2, 2)``: each sub-satellite's (radial, tangential) force, N, at times ``t_s``, s."""
        t, y = np.asarray(self.times_s), self.table()
        at = np.asarray(t_s, dtype=float)
        if self.interpolation == "hold":
            return np.asarray(held(t, y, at, np))
        flat = y.reshape(t.size, 4)
        m = pchip_slopes(t, flat, np)
        vals = [hermite(t, flat[:, j], m[:, j], at, self.interpolation == "linear", np)[0] for j in range(4)]
        inside = ((at >= t[0]) & (at <= t[-1]))[..., None]
        return np.where(inside, np.stack(vals, -1), 0.0).reshape(at.shape + (2, 2))

    @property
    def peak_force_N(self) -> float:
        """The program's largest ``|F_r|`` or ``|F_t|``, N (a cubic read on `PEAK_SAMPLES` per interval)."""
        if self.interpolation != "pchip":
            return float(np.max(np.abs(self.table())))
        return float(np.max(np.abs(self.evaluate(dense_times(self.times_s, PEAK_SAMPLES)))))

    def to_thrust(self, masses_kg, length_unit_m: float, orbit_rate_rad_s: float) -> Thrust:
        """The `Thrust` in the model's units: ``tau = Omega t``, force over ``m_i Omega^2 L0``."""
        scale = np.asarray(masses_kg[1:3], dtype=float)[None, :, None] * orbit_rate_rad_s**2 * length_unit_m
        tau = np.asarray(self.times_s) * orbit_rate_rad_s
        return Thrust.of(tau, self.table() / scale, self.interpolation)

    def pulsed(self, modulator: PWPF, on_force_N: float, sample_s: float) -> ThrustSchedule:
        """This program as on/off thrusters' pulses: each component's command ``F/F_on``, sampled
        every ``sample_s`` (s) over the program, through the hard PWPF ``modulator`` (one per
        component and body, `ltsf_jax.control.pwpf.simulate_pwpf`); the result holds ``F_on u``
        (``u`` in {-1, 0, 1}) from each switch to the next, knots at the switches only, and ends at
        the first sample at or after the program's end."""
        on = check_positive("on_force_N", on_force_N)
        dt = check_positive("sample_s", sample_s)
        if not isinstance(modulator, PWPF) or modulator.temperature != 0.0:
            raise ValueError(
                "modulator must be a hard PWPF (temperature 0): the thrusters' valves are on or off"
            )
        t = self.times_s[0] + dt * np.arange(int(np.ceil((self.duration_s - self.times_s[0]) / dt)) + 1)
        command = self.evaluate(t[:-1])[:, [b - 1 for b in self.bodies]] / on
        pulses = np.asarray(simulate_pwpf(modulator, command, dt)[1]) * on
        keep = np.concatenate([[True], np.any(pulses[1:] != pulses[:-1], axis=(1, 2))])
        knots = np.concatenate([t[:-1][keep], t[-1:]])
        forces = np.concatenate([pulses[keep], np.zeros((1,) + pulses.shape[1:])])
        return ThrustSchedule(knots, forces, self.bodies, "hold", on)
