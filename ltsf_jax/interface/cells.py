"""One cell of a domain map, run again: its trajectory and diagnostics, as the explorer
(`ltsf_jax.interface.explorer`) and the shareable page (`ltsf_jax.interface.page`) show them.

A cell is run with the map's own parameters and settings (`ltsf_jax.analyses.schema.map_settings`):
its class is recomputed by the batched loop exactly as the map computed it
(`ltsf_jax.diagnose`), and its trajectory is integrated by `ltsf_jax.simulate` with the
map's tolerances (Tsit5 where the map used the fixed-step splitting, which only the batched
loop has; float64 always).

The batched map and the one run round differently (vectorised or not, the step-size
control sees other round-off and takes slightly other steps): a regular motion's
diagnostics agree to about the solver's tolerance, while an irregular run, chaotic, can end
elsewhere; its class seldom changes, and both classes are shown.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..analyses.classify import Motion, classify
from ..analyses.schema import MapSettings
from ..solvers.diagnostics import Diagnostics
from ..solvers.integrate import Trajectory, simulate
from ..solvers.loop import diagnose
from ..solvers.options import SPLITTING_SOLVERS


class Cell(NamedTuple):
    """A map cell run again: its grid values, the class stored in the map and the one
    recomputed now, the diagnostics and the trajectory (SI)."""

    theta0: float
    omega_ratio: float
    stored: Motion
    motion: Motion
    diagnostics: Diagnostics
    trajectory: Trajectory

    @property
    def label(self) -> str:
        """``"theta0 = 0.30 rad, omega0/Omega = -2.00: spinning"``."""
        return f"theta0 = {self.theta0:.3f} rad, omega0/Omega = {self.omega_ratio:.3f}: {self.motion.label}"


def nearest_cell(ds, theta0: float, omega_ratio: float) -> tuple[int, int]:
    """Indices ``(i, j)`` of the map's grid point nearest ``(theta0, omega_ratio)``."""
    th, om = np.asarray(ds["theta0"]), np.asarray(ds["omega_ratio"])
    return int(np.argmin(np.abs(th - theta0))), int(np.argmin(np.abs(om - omega_ratio)))


def run_cell(
    ds, settings: MapSettings, theta0: float, omega_ratio: float, *, n_save: int | None = None
) -> Cell:
    """Run the map's grid point nearest ``(theta0, omega_ratio)`` again (module docstring)."""
    i, j = nearest_cell(ds, theta0, omega_ratio)
    th, om = float(ds["theta0"][i]), float(ds["omega_ratio"][j])
    options = settings.options
    diag = diagnose(settings.params, settings.situation, th, om, options)
    motion = Motion(int(classify(diag, settings.collapse_threshold)))
    solver = None if options.solver in SPLITTING_SOLVERS else options.solver
    traj = simulate(
        settings.params,
        settings.situation,
        th,
        om,
        options.replace(solver=solver, dtype="float64", early_exit=None, max_steps=None),
        n_save=n_save,
    )
    return Cell(th, om, Motion(int(ds["motion"][i, j])), motion, diag, traj)


def diagnostics_rows(cell: Cell) -> list[tuple[str, str]]:
    """The cell's diagnostics as ``(name, value)`` rows, for a table or a tooltip."""
    d = cell.diagnostics
    num = lambda v: np.asarray(v).item()
    return [
        ("class in the map", cell.stored.label),
        ("class run again", cell.motion.label),
        ("min distance / L", f"{min(num(d.min_distance_01), num(d.min_distance_02)):.4f}"),
        ("max |alpha| (rad)", f"{num(d.max_abs_angle):.3f}"),
        ("total rotation (rad)", f"{num(d.total_rotation):.2f}"),
        ("spin sign changes", f"{num(d.spin_sign_changes)}"),
        ("slack fraction", f"{num(d.slack_fraction):.2%}"),
        ("Jacobi drift", f"{num(d.jacobi_drift):.1e}"),
        ("max tilt (rad)", f"{num(d.max_tilt):.2e}"),
    ]


def strains(traj: Trajectory, rest_lengths_m: tuple[float, float]) -> np.ndarray:
    """Each tether's strain ``d_0i/L_i - 1`` over time, shape (n, 2); negative when slack."""
    return np.asarray(traj.tether_distances_m) / np.asarray(rest_lengths_m) - 1.0


def example_cells(ds, per_class: int = 1) -> list[tuple[float, float]]:
    """``per_class`` cells ``(theta0, omega_ratio)`` of each class present in the map (failed
    runs left out): the class's cell nearest its centroid, then the cells farthest from those
    already chosen (in grid steps), so that several examples spread over the class's domain."""
    th, om = np.asarray(ds["theta0"]), np.asarray(ds["omega_ratio"])
    motion = np.asarray(ds["motion"])
    chosen = []
    for m in (Motion.PENDULUM, Motion.SPINNING, Motion.IRREGULAR):
        ij = np.argwhere(motion == int(m)).astype(float)
        if not len(ij):
            continue
        picks = [int(np.argmin(((ij - ij.mean(axis=0)) ** 2).sum(axis=1)))]
        while len(picks) < min(per_class, len(ij)):
            gap = np.min(((ij[:, None, :] - ij[picks][None]) ** 2).sum(axis=2), axis=1)
            picks.append(int(np.argmax(gap)))
        chosen += [(float(th[int(ij[k, 0])]), float(om[int(ij[k, 1])])) for k in picks]
    return chosen
