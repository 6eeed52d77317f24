"""What a diagnostics-only run keeps: `Diagnostics`, and the solve's status codes.

The batched loop (`ltsf_jax.solvers.loop`) folds every accepted state into these few
numbers per run instead of saving a trajectory; the motion classes of docs/model.md §7
are decided from them (`ltsf_jax.analyses.classify`).
"""

from __future__ import annotations

import enum

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float, Int


class SolveStatus(enum.IntEnum):
    """How a run's solve ended (stored as ``status`` beside the motion class)."""

    SUCCESSFUL = 0
    MAX_STEPS_REACHED = 1
    STEP_SIZE_UNDERFLOW_OR_NONFINITE = 2
    DECIDED = 3
    """Ended early: its class could no longer change (``early_exit``, docs/model.md §7.3);
    the diagnostics are those up to ``final_time``."""

    @property
    def label(self) -> str:
        return self.name.lower()


class Diagnostics(eqx.Module):
    """Per-run diagnostics accumulated on every accepted step of the solve.

    Distances are in units of ``L0`` (``d/L0``; of an asymmetric formation, each tether's
    over its own rest length, ``d01/L1`` and ``d02/L2``, docs/model.md §9.2), angles in rad,
    ``jacobi_drift`` is ``max_t |J(t) - J(0)|`` over ``Omega^2 L0^2`` (per unit mass);
    ``slack_fraction`` is the share of the horizon with at least one tether slack (``d < L0``);
    ``num_steps`` and ``num_rejected_steps`` count the solver's accepted and rejected step
    tries; ``status`` is a `SolveStatus` code.

    Where the run ended (set by the batched loop; ``None`` where unknown, as for a
    sampled record): ``final_position`` (units of ``L0``) and ``final_velocity`` (units of
    ``Omega L0``), indexed ``[..., body S0/S1/S2, x/y/z of the orbital frame]`` as in
    `ltsf_jax.solvers.integrate.Trajectory`, at ``final_time`` (``tau = Omega t``, rad):
    the horizon, or for a failed solve (``status != 0``) the last accepted step (a
    splitting solver's run that failed because its state turned non-finite keeps that
    state). ``max_tilt``: the largest angle of a tether out of the situation's plane over
    the run, rad (docs/model.md §4; 0 for a run that keeps the plane; ``None`` where
    unknown).

    The arrays are JAX arrays out of the loop, NumPy arrays once gathered on the host
    (`ltsf_jax.sweep`, the critical values).
    """

    min_distance_01: Float[Array | np.ndarray, "*batch"]
    min_distance_02: Float[Array | np.ndarray, "*batch"]
    max_abs_angle: Float[Array | np.ndarray, "*batch"]
    angle_min: Float[Array | np.ndarray, "*batch"]
    angle_max: Float[Array | np.ndarray, "*batch"]
    total_rotation: Float[Array | np.ndarray, "*batch"]
    spin_sign_changes: Int[Array | np.ndarray, "*batch"]
    slack_fraction: Float[Array | np.ndarray, "*batch"]
    jacobi_drift: Float[Array | np.ndarray, "*batch"]
    num_steps: Int[Array | np.ndarray, "*batch"]
    num_rejected_steps: Int[Array | np.ndarray, "*batch"]
    status: Int[Array | np.ndarray, "*batch"]
    final_position: Float[Array | np.ndarray, "*batch 3 3"] | None = None
    final_velocity: Float[Array | np.ndarray, "*batch 3 3"] | None = None
    final_time: Float[Array | np.ndarray, "*batch"] | None = None
    max_tilt: Float[Array | np.ndarray, "*batch"] | None = None
