"""Motion classes of docs/model.md §7, decided from per-run `Diagnostics`.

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

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ..core.validation import check_angle, check_fraction
from ..solvers.diagnostics import Diagnostics, SolveStatus


class Motion(enum.IntEnum):
    """Motion class codes (stored as ``int8`` in sweeps, with CF ``flag_meanings``)."""

    PENDULUM = 0
    SPINNING = 1
    IRREGULAR = 2
    FAILED = 3

    @property
    def label(self) -> str:
        """``"pendulum-like"``, ``"spinning"``, ``"irregular"`` or ``"failed"``."""
        return "pendulum-like" if self is Motion.PENDULUM else self.name.lower()


def classify(diag: Diagnostics, collapse_threshold: float = 0.95) -> Int[Array, "*batch"]:
    """`Motion` codes from `Diagnostics` (docs/model.md §7); works on batched diagnostics."""
    check_fraction("collapse_threshold", collapse_threshold)
    taut = jnp.minimum(diag.min_distance_01, diag.min_distance_02) >= collapse_threshold
    pendulum = taut & (diag.max_abs_angle < 0.5 * math.pi)
    spinning = taut & (diag.spin_sign_changes == 0) & (jnp.abs(diag.total_rotation) > 2.0 * math.pi)
    code = jnp.where(
        pendulum, int(Motion.PENDULUM), jnp.where(spinning, int(Motion.SPINNING), int(Motion.IRREGULAR))
    )
    solved = (diag.status == int(SolveStatus.SUCCESSFUL)) | (diag.status == int(SolveStatus.DECIDED))
    return jnp.where(solved, code, int(Motion.FAILED)).astype(jnp.int8)


LEFT_THE_PLANE_RAD = 0.1
"""The default tilt beyond which a run has left its plane (`left_the_plane`), rad."""


def left_the_plane(max_tilt, threshold_rad: float = LEFT_THE_PLANE_RAD):
    """Where a run's tethers left the situation's plane: ``max_tilt > threshold_rad``
    (``max_tilt``: a sweep's variable or `Diagnostics.max_tilt`, rad). The motion classes
    of docs/model.md §7 stay as they are; this flags the runs beside them (docs/model.md §4)."""
    check_angle("threshold_rad", threshold_rad)
    return max_tilt > threshold_rad


def spin_sign_changes(spin_ratio: Float[Array, " n"]) -> Int[Array, ""]:
    """Sign changes of a sampled spin rate, between consecutive nonzero samples (zeros
    neither count nor separate)."""
    signs = jnp.sign(jnp.asarray(spin_ratio))
    nonzero = signs != 0
    idx = jnp.where(nonzero, jnp.arange(signs.size), -1)
    last = jax.lax.cummax(idx)  # index of the latest nonzero sample so far, -1 before the first
    prev_idx = jnp.concatenate([jnp.array([-1]), last[:-1]])
    prev = jnp.where(prev_idx >= 0, signs[jnp.maximum(prev_idx, 0)], 0.0)
    return jnp.sum(nonzero & (prev != 0) & (signs != prev)).astype(int)


def diagnostics_from_samples(
    angle_rad: Float[Array, " n"], spin_ratio: Float[Array, " n"], distance_ratio: Float[Array, "n 2"]
) -> Diagnostics:
    """`Diagnostics` of a sampled record (a saved trajectory, a camera record).

    ``angle_rad``: unwrapped angle of S1 about S0; ``spin_ratio``: ``alpha'/Omega``;
    ``distance_ratio``: ``(d01, d02)/L0``. Extrema are over the samples only (a record
    misses what happens between them); ``jacobi_drift`` is not available (NaN).
    """
    angle, dist = (jnp.asarray(a) for a in (angle_rad, distance_ratio))
    return Diagnostics(
        min_distance_01=dist[:, 0].min(),
        min_distance_02=dist[:, 1].min(),
        max_abs_angle=jnp.abs(angle).max(),
        angle_min=angle.min(),
        angle_max=angle.max(),
        total_rotation=angle[-1] - angle[0],
        spin_sign_changes=spin_sign_changes(spin_ratio),
        slack_fraction=jnp.mean(jnp.any(dist < 1.0, axis=-1)),
        jacobi_drift=jnp.asarray(jnp.nan),
        num_steps=jnp.asarray(angle.size),
        num_rejected_steps=jnp.asarray(0),
        status=jnp.asarray(int(SolveStatus.SUCCESSFUL)),
    )
