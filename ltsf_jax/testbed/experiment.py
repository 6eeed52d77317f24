"""The virtual ground experiment (docs/model.md §8): run the rig, record what the camera
sees, and classify the record.

`run_experiment` returns what the paper plots: the recorded trajectory, ``d_g0i``,
``omega_g/Omega_g`` by finite differences against ``nu_g = Omega_g t``, and the motion
class of docs/model.md §7, decided on the sampled record (collapse below ``0.95 L_g0``,
``|alpha| < pi/2``, one sign of ``alpha'`` with more than a full turn).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import PRNGKeyArray

from ..analyses.classify import Motion, classify, diagnostics_from_samples
from ..core.validation import (
    check_choice,
    check_finite,
    check_fraction,
    check_int,
    check_spin,
    require_float64,
)
from ..physics.params import one_value
from ..solvers.integrate import Trajectory
from .rig import SAMPLING, THRUSTERS, ExperimentRecord, Testbed, as_key, check_duration, simulate_rig


def angle_series(rel):
    """Unwrapped angle ``atan2(a, b)`` of in-plane separations ``rel[..., (a, b)]``, rad."""
    return jnp.unwrap(jnp.arctan2(rel[..., 0], rel[..., 1]))


def central_rate(x, dt, w):
    """Central difference over ±w samples (one-sided, shorter, at the ends)."""
    n = x.shape[0]
    idx = jnp.arange(n)
    lo, hi = jnp.clip(idx - w, 0, n - 1), jnp.clip(idx + w, 0, n - 1)
    return (x[hi] - x[lo]) / ((hi - lo).astype(x.dtype) * dt)


def classify_record(
    angle_rad, spin_ratio, distance_ratio, *, collapse_threshold: float = 0.95
) -> tuple[str, dict]:
    """docs/model.md §7 motion class of a sampled record, and its diagnostics.

    ``angle_rad`` (n,) unwrapped angle of S1 about S0, ``spin_ratio`` (n,) its rate over
    ``Omega``, ``distance_ratio`` (n, 2) tether distances over ``L0``.
    """
    check_fraction("collapse_threshold", collapse_threshold)
    d = diagnostics_from_samples(angle_rad, spin_ratio, distance_ratio)
    diag = dict(
        min_distance_ratio=float(min(d.min_distance_01, d.min_distance_02)),
        max_abs_angle_rad=float(d.max_abs_angle),
        total_rotation_rad=float(d.total_rotation),
        spin_sign_changes=int(d.spin_sign_changes),
    )
    return Motion(int(classify(d, collapse_threshold))).label, diag


def classify_trajectory(traj: Trajectory, *, collapse_threshold: float = 0.95) -> tuple[str, dict]:
    """`classify_record` of a `Trajectory` (orbital or testbed), from its exact states."""
    return classify_record(
        traj.angle_rad,
        traj.spin_ratio,
        traj.tether_distances_m / (traj.length_unit_m if traj.rest_length_m is None else traj.rest_length_m),
        collapse_threshold=collapse_threshold,
    )


def run_experiment(
    testbed: Testbed,
    situation,
    theta0: float,
    omega_ratio: float,
    *,
    duration_s: float | None = None,
    key: PRNGKeyArray | int | None = None,
    thrusters: str = "pwpf",
    sampling: str = "camera",
    mass_loss: bool = True,
    mother: str | None = None,
    spin_window: int = 5,
    collapse_threshold: float = 0.95,
    check_thrust: bool = True,
) -> ExperimentRecord:
    """Run the virtual ground experiment (docs/model.md §8) from ``(theta0, omega_ratio)``.

    **Arguments:**
    - ``testbed``: the `Testbed` rig.
    - ``situation``, ``theta0`` (rad), ``omega_ratio`` (``omega_g0/Omega_g``): as in
      `ltsf_jax.simulate`; the start is unstretched (docs/model.md §4).
    - ``duration_s``: run length, between one emulated orbit and ``gas_duration_s``
      (default: ``gas_duration_s``, ~1.2 orbits for the paper's rig).
    - ``key``: noise seed (`jax.random` key or int; default 0).
    - ``thrusters``: ``"pwpf"`` (valves) or ``"continuous"`` (ideal actuators).
    - ``sampling``: ``"camera"`` (measured, delayed, finite differences) or ``"exact"``
      (true state at every control tick, no noise or latency).
    - ``mass_loss``: true mass falls from ``mass_start_kg`` to ``mass_end_kg``; else
      constant at the nominal ``params.mass_kg``.
    - ``mother``: ``"free"``, ``"held"`` (anchored) or ``None`` (situation default).
    - ``spin_window``: half-width (frames) of the central difference for ``spin_ratio``.
    - ``collapse_threshold``: tether-collapse threshold of docs/model.md §7 (fraction of ``L_g0``).
    - ``check_thrust``: first run the ideal continuous loop and raise ``ValueError`` if
      its peak equivalent force on any axis exceeds ``thrust_N`` (the valves could not
      deliver it on average).

    **Returns:** an `ExperimentRecord`.
    """
    require_float64("run_experiment")
    check_choice("thrusters", thrusters, THRUSTERS)
    check_choice("sampling", sampling, SAMPLING)
    spin_window = check_int("spin_window", spin_window)
    theta0, omega_ratio = check_finite("theta0", theta0), check_spin("omega_ratio", omega_ratio)
    duration_s = check_duration(testbed, duration_s)
    key = as_key(key)
    if check_thrust:
        ref, _ = simulate_rig(
            testbed,
            situation,
            theta0,
            omega_ratio,
            duration_s=duration_s,
            key=key,
            thrusters="continuous",
            sampling="exact",
            mass_loss=False,
            mother=mother,
        )
        peak = float(jnp.max(jnp.abs(ref[4])))
        if peak > testbed.thrust_N:
            raise ValueError(
                f"thrust_N={testbed.thrust_N!r} N is below the peak equivalent force {peak:.4g} N this run "
                "needs "
                f"(P8–P11, ideal trajectory); allowed range thrust_N >= {peak:.4g} N"
            )
    outs, sit = simulate_rig(
        testbed,
        situation,
        theta0,
        omega_ratio,
        duration_s=duration_s,
        key=key,
        thrusters=thrusters,
        sampling=sampling,
        mass_loss=mass_loss,
        mother=mother,
    )
    t, meas, true_r, true_v, cmd, thrust, open_, mass = outs
    W, L = testbed.params.orbit_rate_rad_s, one_value(testbed.params.rest_length_m, "rest_length_m")
    rel = meas[:, 1:, :] - meas[:, :1, :]
    dist = jnp.linalg.norm(rel, axis=-1)
    angle = angle_series(rel[:, 0])
    spin = central_rate(angle, 1.0 / testbed.camera_rate_hz, int(spin_window)) / W
    cls, diag = classify_record(angle, spin, dist / L, collapse_threshold=collapse_threshold)
    half = 0.5 * testbed.field_of_view_m
    return ExperimentRecord(
        t_s=t,
        nu_g=W * t,
        positions_m=meas,
        true_positions_m=true_r,
        true_velocities_m_s=true_v,
        command_N=cmd,
        thrust_N=thrust,
        valve_open=open_,
        mass_kg=mass,
        tether_distances_m=dist,
        angle_rad=angle,
        spin_ratio=spin,
        motion_class=cls,
        diagnostics=diag,
        in_view=bool(jnp.all(jnp.abs(meas) <= half)),
        peak_command_ratio=float(jnp.max(jnp.abs(cmd)) / testbed.thrust_N),
        situation=sit,
        orbit_rate_rad_s=W,
        rest_length_m=L,
    )
