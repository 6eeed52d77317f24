"""Motion classes of SPEC §7 and the per-run diagnostics they are decided from.

For an initial condition integrated over a horizon (default 10 orbits):

- **pendulum-like**: no tether collapses (each tether's minimum distance stays
  ``>= collapse_threshold * L0``, default 0.95) and ``|alpha(t)| < pi/2`` throughout;
- **spinning**: no tether collapses, ``alpha'`` keeps one sign and
  ``|alpha(T) - alpha(0)| > 2 pi``;
- **irregular**: anything else; **failed**: the solve did not finish (its diagnostics
  are then those of the part that was integrated).

The threshold is applied after the solve, so a stored sweep can be reclassified with
another threshold without integrating again; the horizon cannot. Results near a boundary
depend on both.
"""

from __future__ import annotations

import enum
import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int


class Motion(enum.IntEnum):
    """Motion class codes (stored as ``int8`` in sweeps, with CF ``flag_meanings``)."""

    PENDULUM = 0
    SPINNING = 1
    IRREGULAR = 2
    FAILED = 3

    @property
    def label(self) -> str:
        return _LABELS[self]


_LABELS = {
    Motion.PENDULUM: "pendulum-like",
    Motion.SPINNING: "spinning",
    Motion.IRREGULAR: "irregular",
    Motion.FAILED: "failed",
}

# The solve's own status, stored beside the class.
SOLVE_OK, SOLVE_MAX_STEPS, SOLVE_STEP_UNDERFLOW = 0, 1, 2
SOLVE_STATUS_MEANINGS = "successful max_steps_reached step_size_underflow_or_nonfinite"


class Diagnostics(eqx.Module):
    """Per-run diagnostics accumulated on every accepted step of the solve.

    Distances are in units of ``L0`` (``d/L0``), angles in rad, ``jacobi_drift`` is
    ``max_t |J(t) - J(0)|`` over ``Omega^2 L0^2`` (per unit mass); ``slack_fraction`` is the
    share of the horizon with at least one tether slack (``d < L0``); ``num_steps`` and
    ``num_rejected_steps`` count the solver's accepted and rejected step tries.

    Where the run ended (set by the solvers' loops; ``None`` where unknown, as for a
    sampled record): ``final_position`` (units of ``L0``) and ``final_velocity`` (units of
    ``Omega L0``), indexed ``[..., body S0/S1/S2, x/y/z of the orbital frame]`` as in
    `ltsf_jax.integrate.Trajectory`, at ``final_time`` (``tau = Omega t``, rad): the
    horizon, or for a failed solve (``status != 0``) the last accepted step (a splitting
    solver's run that failed because its state turned non-finite keeps that state).
    """

    min_distance_01: Float[Array, "*batch"]
    min_distance_02: Float[Array, "*batch"]
    max_abs_angle: Float[Array, "*batch"]
    angle_min: Float[Array, "*batch"]
    angle_max: Float[Array, "*batch"]
    total_rotation: Float[Array, "*batch"]
    spin_sign_changes: Int[Array, "*batch"]
    slack_fraction: Float[Array, "*batch"]
    jacobi_drift: Float[Array, "*batch"]
    num_steps: Int[Array, "*batch"]
    num_rejected_steps: Int[Array, "*batch"]
    status: Int[Array, "*batch"]
    final_position: Float[Array, "*batch 3 3"] | None = None
    final_velocity: Float[Array, "*batch 3 3"] | None = None
    final_time: Float[Array, "*batch"] | None = None


def classify(diag: Diagnostics, collapse_threshold: float = 0.95) -> Int[Array, "*batch"]:
    """`Motion` codes from `Diagnostics` (SPEC §7); works on batched diagnostics."""
    if not (0.0 < collapse_threshold <= 1.0):
        raise ValueError(f"collapse_threshold must be in (0, 1] (a fraction of L0), got {collapse_threshold!r}")
    taut = jnp.minimum(diag.min_distance_01, diag.min_distance_02) >= collapse_threshold
    pendulum = taut & (diag.max_abs_angle < 0.5 * math.pi)
    spinning = taut & (diag.spin_sign_changes == 0) & (jnp.abs(diag.total_rotation) > 2.0 * math.pi)
    code = jnp.where(pendulum, int(Motion.PENDULUM), jnp.where(spinning, int(Motion.SPINNING), int(Motion.IRREGULAR)))
    return jnp.where(diag.status == SOLVE_OK, code, int(Motion.FAILED)).astype(jnp.int8)


def diagnostics_from_samples(
    angle_rad: Float[Array, " n"], spin_ratio: Float[Array, " n"], distance_ratio: Float[Array, "n 2"]
) -> Diagnostics:
    """`Diagnostics` of a sampled record (a saved trajectory, a camera record).

    ``angle_rad``: unwrapped angle of S1 about S0; ``spin_ratio``: ``alpha'/Omega``;
    ``distance_ratio``: ``(d01, d02)/L0``. Extrema are over the samples only (a record
    misses what happens between them); ``jacobi_drift`` is not available (NaN).
    """
    angle, rate, dist = (jnp.asarray(a) for a in (angle_rad, spin_ratio, distance_ratio))
    signs = jnp.sign(rate)
    # sign changes between consecutive nonzero samples
    nonzero = signs != 0
    last = jnp.where(nonzero, signs, 0.0)
    idx = jnp.where(nonzero, jnp.arange(signs.size), -1)
    prev = jnp.concatenate([jnp.array([0.0]), last[jax.lax.cummax(idx)][:-1]])
    flips = jnp.sum(nonzero & (prev != 0) & (signs != prev))
    return Diagnostics(
        min_distance_01=dist[:, 0].min(),
        min_distance_02=dist[:, 1].min(),
        max_abs_angle=jnp.abs(angle).max(),
        angle_min=angle.min(),
        angle_max=angle.max(),
        total_rotation=angle[-1] - angle[0],
        spin_sign_changes=flips.astype(int),
        slack_fraction=jnp.mean(jnp.any(dist < 1.0, axis=-1)),
        jacobi_drift=jnp.asarray(jnp.nan),
        num_steps=jnp.asarray(angle.size),
        num_rejected_steps=jnp.asarray(0),
        status=jnp.asarray(SOLVE_OK),
    )
