"""Batched sweeps over initial conditions: the motion-class domains of docs/model.md §7.

`sweep` runs the diagnostics-only loop on every start of a ``theta0`` × ``omega_ratio``
grid (or of paired points) through `ltsf_jax.solvers.batch.run_points`, classifies the
runs and returns a labelled `xarray.Dataset` (`ltsf_jax.analyses.schema`): the class
``motion``, the diagnostics and the state where each run ended, with the parameters and
settings as attributes. Memory per run is a few scalars; no trajectory is stored.

``refine`` makes the map adaptive (`ltsf_jax.analyses.adaptive`): a coarse grid refined
where classes differ, the rest filled. `reclassify` applies another collapse threshold to
a finished map where the runs allow it.

Save and load: ``ds.to_zarr("map.zarr")`` / ``xarray.open_zarr("map.zarr")`` (or
``to_netcdf``); for a resumable store written chunk by chunk, `ltsf_jax.sweep_to_store`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import xarray as xr

from ..core.resources import check_fits_in_memory
from ..core.validation import MAX_SPIN_RATIO, check_fraction, check_grid
from ..physics.params import FormationParams
from ..solvers.batch import run_points
from ..solvers.diagnostics import Diagnostics, SolveStatus
from ..solvers.loop import decided
from ..solvers.options import RunOptions
from ..solvers.record import resolve_loop
from . import schema
from .adaptive import Refinement, adaptive_map, as_refinement, axis_nodes
from .classify import classify

ADAPTIVE_CHUNK = 1024
"""Runs per compiled batch of an adaptive map's levels, at most (each level padded to whole
batches: one compiled shape for all levels, less than a batch of padding per level)."""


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
    refine=None,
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
      `benchmarks/README.md`; the default for tethers with mass, ``beads``, on a circular
      orbit, at a step set by the chain's fastest mode, docs/model.md §10).
    - ``collapse_threshold``: tether collapse below this fraction of ``L0``.
    - ``chunk_size``: runs per compiled batch, one tick of the progress bar (memory is
      O(chunk_size)); default `ltsf_jax.solvers.batch.default_chunk_size`.
    - ``refine``: an adaptive map (docs/model.md §7.3; a grid, not paired points): ``True``
      (the default `ltsf_jax.analyses.adaptive.Refinement`), a coarse stride (a power of
      two) or a `Refinement`; ``None``: every cell computed.
    - ``early_exit`` (a setting of `RunOptions`): end each run once its class is decided.

    **Returns:** an `xarray.Dataset` with ``motion`` (`Motion` codes, CF flags) and the
    diagnostics of `Diagnostics`, with ``final_position`` and ``final_velocity`` over the
    extra dims ``body`` (S0, S1, S2) and ``axis`` (x, y, z), and ``computed`` (0 where an
    adaptive map filled the cell: its diagnostics NaN, -1 for integers); a run whose solve
    failed has ``motion = failed`` and keeps the diagnostics of what was integrated.
    """
    record = resolve_loop(params, situation, options, settings, collapse_threshold=collapse_threshold)
    refinement = as_refinement(refine)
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
        if refinement is not None:
            raise ValueError("refine needs a theta0 x omega_ratio grid; paired points cannot be refined")
        th_flat, om_flat, shape = th, om, (th.size,)
    else:
        T, W = np.meshgrid(th, om, indexing="ij")
        th_flat, om_flat, shape = T.ravel(), W.ravel(), T.shape

    chunk = chunk_size
    if refinement is not None and chunk is None:
        # an adaptive map's levels padded to whole chunks of one size (one compile for all of
        # them), no larger than the coarse level, in steps of 64
        coarse = math.prod(
            axis_nodes(n, refinement.stride((th.size, om.size))).size for n in (th.size, om.size)
        )
        chunk = min(ADAPTIVE_CHUNK, 64 * math.ceil(coarse / 64))

    def compute(flat):
        n = flat.size
        if refinement is not None:
            flat = np.concatenate([flat, np.full(-n % chunk, flat[-1])])
        out = run_points(record, th_flat[flat], om_flat[flat], chunk_size=chunk, progress=progress)
        out = {name: value[:n] for name, value in out.items()}
        out["motion"] = np.asarray(classify(Diagnostics(**out), collapse_threshold))
        out["computed"] = np.ones(n, np.int8)
        return out

    if refinement is None:
        out = compute(np.arange(th_flat.size))
    else:
        out = refined((th.size, om.size), refinement, compute)
    attrs = schema.attributes(
        record,
        collapse_threshold=collapse_threshold,
        paired=paired,
        refinement=None if refinement is None else refinement.attrs(),
    )
    return schema.results_dataset(
        out, schema.grid_coords(th, om, paired), schema.grid_dims(paired), shape, attrs
    )


def refined(shape: tuple[int, int], refinement: Refinement, compute) -> dict[str, np.ndarray]:
    """The flat results of an adaptive map (`ltsf_jax.analyses.adaptive.adaptive_map`):
    computed cells from ``compute(flat)``, filled cells with their class and missing
    diagnostics (`ltsf_jax.analyses.schema.fill_value`), ``computed`` 1 or 0."""
    n = math.prod(shape)
    results = {
        name: np.full((n,) + schema.per_run_shape(name), schema.fill_value(name), dtype=var.dtype)
        for name, var in schema.VARIABLES.items()
    }

    def into(flat):
        out = compute(flat)
        for name in results:
            results[name][flat] = out[name]
        return out

    motion, computed, _ = adaptive_map(shape, refinement, into)
    results["motion"] = motion.ravel()
    results["computed"] = computed.ravel().astype(np.int8)
    return results


def reclassify(ds: xr.Dataset, collapse_threshold: float) -> xr.DataArray:
    """The ``motion`` of a finished sweep (`sweep`, a store) under another collapse threshold.

    Refused where the runs do not allow it: an adaptive map (its refinement was decided on
    the classes of its own threshold), or a threshold below the one at which an early exit
    ended runs that it would not have ended (their later distances were not computed).
    """
    threshold = check_fraction("collapse_threshold", collapse_threshold)
    own = float(ds.attrs.get("collapse_threshold", 0.95))
    if ds.attrs.get("adaptive", 0):
        if threshold != own:
            raise ValueError(
                f"collapse_threshold={threshold:g}: this adaptive map was refined on the classes of its own "
                f"threshold {own:g}; recompute it with the new one"
            )
        return ds["motion"].copy()  # its filled cells have no diagnostics to classify
    diag = Diagnostics(**{f.name: np.asarray(ds[f.name].values) for f in dataclasses.fields(Diagnostics)})
    if ds.attrs.get("early_exit", 0) and threshold < own:
        ended = np.asarray(ds["status"].values) == int(SolveStatus.DECIDED)
        # ended early, but not decided at the new threshold: its class there is unknown
        unknown = int(np.sum(ended & ~np.asarray(decided(diag, threshold))))
        if unknown:
            raise ValueError(
                f"collapse_threshold={threshold:g} is below the {own:g} at which an early exit ended "
                f"{unknown} run(s) of this map, whose later distances are unknown: recompute with "
                f"early_exit=False or use a threshold >= {own:g}"
            )
    motion = np.asarray(classify(diag, threshold))
    return xr.DataArray(motion, coords=ds["motion"].coords, dims=ds["motion"].dims, attrs=ds["motion"].attrs)
