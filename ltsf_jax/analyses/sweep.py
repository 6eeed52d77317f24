"""Batched sweeps over initial conditions: the motion-class domains of docs/model.md §7.

`sweep` runs the diagnostics-only loop on every start of a ``theta0`` × ``omega_ratio``
grid (or of paired points) through `ltsf_jax.solvers.batch.run_points`, classifies the
runs and returns a labelled `xarray.Dataset` (`ltsf_jax.analyses.schema`): the class
``motion``, the diagnostics and the state where each run ended, with the parameters and
settings as attributes. Memory per run is a few scalars; no trajectory is stored.

Save and load: ``ds.to_zarr("map.zarr")`` / ``xarray.open_zarr("map.zarr")`` (or
``to_netcdf``); for a resumable store written chunk by chunk, `ltsf_jax.sweep_to_store`.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from ..core.resources import check_fits_in_memory
from ..core.validation import MAX_SPIN_RATIO, check_fraction, check_grid
from ..physics.params import FormationParams
from ..solvers.batch import run_points
from ..solvers.diagnostics import Diagnostics
from ..solvers.options import RunOptions
from ..solvers.record import resolve_loop
from . import schema
from .classify import classify


def sweep(
    params: FormationParams,
    situation,
    theta0,
    omega_ratio,
    options: RunOptions | None = None,
    *,
    paired: bool = False,
    collapse_threshold: float = 0.95,
    chunk_size: int | None = None,
    progress: bool = True,
    **settings,
) -> xr.Dataset:
    """Classify the motion over initial conditions (docs/model.md §7) in one batched solve.

    **Arguments:**
    - ``params``, ``situation`` (1, 2, 3): as in `ltsf_jax.simulate`.
    - ``theta0`` (rad, inside ``(-pi/2, pi/2)``), ``omega_ratio`` (``omega0/Omega``):
      1-D arrays; their Cartesian grid, or paired points when ``paired=True``.
    - ``options`` (`RunOptions`) and ``**settings``: the runs' horizon, mother, control,
      start and solver. ``solver``: ``"tsit5"`` (default; adaptive, ``rtol``/``atol`` set
      its steps, default 1e-8/1e-9), ``"dopri5"``, ``"dopri8"``, or ``"blanes_moan4"``, a
      fixed-step symplectic splitting with the Coriolis rotation exact and
      ``steps_per_orbit`` steps per orbit (faster maps at a looser accuracy per run,
      `benchmarks/README.md`).
    - ``collapse_threshold``: tether collapse below this fraction of ``L0``.
    - ``chunk_size``: runs per compiled batch, one tick of the progress bar (memory is
      O(chunk_size)); default `ltsf_jax.solvers.batch.default_chunk_size`.

    **Returns:** an `xarray.Dataset` with ``motion`` (`Motion` codes, CF flags) and the
    diagnostics of `Diagnostics`, with ``final_position`` and ``final_velocity`` over the
    extra dims ``body`` (S0, S1, S2) and ``axis`` (x, y, z); a run whose solve failed has
    ``motion = failed`` and keeps the diagnostics of what was integrated.
    """
    record = resolve_loop(params, situation, options, settings)
    th = check_grid("theta0", theta0, open_bound=0.5 * math.pi)
    om = check_grid("omega_ratio", omega_ratio, open_bound=MAX_SPIN_RATIO * (1 + 1e-15))
    check_fraction("collapse_threshold", collapse_threshold)
    check_fits_in_memory(
        th.size if paired else th.size * om.size,
        f"{th.size} paired points" if paired else f"a grid of {th.size} x {om.size}",
    )
    if paired:
        if th.size != om.size:
            raise ValueError(
                f"paired=True needs theta0 and omega_ratio of equal length, got {th.size} and {om.size}"
            )
        th_flat, om_flat, shape = th, om, (th.size,)
    else:
        T, W = np.meshgrid(th, om, indexing="ij")
        th_flat, om_flat, shape = T.ravel(), W.ravel(), T.shape
    out = run_points(record, th_flat, om_flat, chunk_size=chunk_size, progress=progress)
    out["motion"] = np.asarray(classify(Diagnostics(**out), collapse_threshold))
    attrs = schema.attributes(record, collapse_threshold=collapse_threshold, paired=paired)
    return schema.results_dataset(
        out, schema.grid_coords(th, om, paired), schema.grid_dims(paired), shape, attrs
    )
