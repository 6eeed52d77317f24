"""Executors of stored sweeps: this process, or a Ray cluster, writing a resumable store.

`sweep_to_store` runs a sweep (docs/model.md §7) chunk by chunk into a resumable zarr
store (`ltsf_jax.storage.store`): chunks already marked done are skipped, so rerunning
the same call after a crash or ``kill -9`` computes only the missing ones. Executors:

- ``"serial"``: this process, one chunk after the other; each chunk is split over
  ``devices`` (default: all of ``jax.local_devices()``) by
  `ltsf_jax.solvers.batch.dispatch_chunk`;
- ``"ray"``: a Ray cluster (``address=None``: a fresh local one with ``workers`` CPUs,
  started and stopped here; ``"auto"``, ``"HOST:PORT"`` or ``"ray://..."``: an existing
  one, left running; if Ray is already initialised in this process, that one). One
  long-lived actor per worker compiles the chunk once and then runs chunks handed out by
  a ``ray.util.ActorPool`` (the next chunk goes to whichever worker is free), writing
  each into the shared store itself. Workers need ``ltsf_jax`` installed and the store
  on a filesystem they all see.

Ray rather than Dask: the unit of work is a compiled chunk function that must stay
compiled in its worker (a compile costs seconds, a chunk a fraction of one); Ray actors
hold that state, join a cluster with ``ray.init(address="auto")``, schedule GPUs per
actor, and return nothing but a chunk id, since the workers write the store.

The batch is run slice by slice on the devices, each slice by the same one-device
executable, rather than by the SPMD partitioner (``jit`` on a sharded batch, or
``jax.shard_map``): those compile a different program, whose results differ from the
one-device chunk's in the last bits, which slack bounces amplify. So serial,
multi-device and Ray stores are bit-identical, and no collectives are needed (lanes are
independent).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import xarray as xr

from ..solvers.batch import ProgressBar
from ..solvers.options import RunOptions
from .kernels import ChunkKernel, RayWorkers, RunReport, resolve_devices
from .levels import run_adaptive
from .spec import SweepSpec, default_store_chunk
from .store import ChunkStore, open_store, stored_chunk_size

__all__ = ["EXECUTORS", "ChunkKernel", "RunReport", "resolve_devices", "sweep_to_store"]

EXECUTORS = ("serial", "ray")


def sweep_to_store(
    params,
    situation,
    theta0,
    omega_ratio,
    store,
    options: RunOptions | None = None,
    *,
    param_axes: dict | None = None,
    paired: bool = False,
    collapse_threshold: float = 0.95,
    chunk_size: int | None = None,
    executor: str = "serial",
    address: str | None = None,
    workers: int | None = None,
    devices=None,
    worker_options: dict | None = None,
    progress: bool = True,
    on_chunk=None,
    refine=None,
    **settings,
) -> tuple[xr.Dataset, RunReport]:
    """Run a sweep into the resumable zarr ``store`` (a local/shared path); return the
    stored `xarray.Dataset` (lazy) and a `RunReport`.

    **Arguments** as in `ltsf_jax.sweep` (``options``, ``**settings``, ``paired``,
    ``collapse_threshold``), plus:

    - ``store``: path of the zarr store; created if absent, resumed if present (only the
      chunks not marked done are computed); a store with other settings, grids or
      parameters raises ``ValueError`` naming the difference.
    - ``param_axes``: ``{name: SI values}`` extra dims (``"EA"``, ``"L0"``, ``"m"``,
      ``"Omega"`` or `FormationParams` field names), outer to the grid.
    - ``chunk_size``: runs per chunk (tile of the grid, one compiled batch); default: the
      existing store's, or for a new one `ltsf_jax.storage.spec.default_store_chunk` (about a
      tenth of the runs, 64 to 2048: Ctrl-C keeps most of a map).
    - ``executor``: ``"serial"`` or ``"ray"``; ``address``: Ray cluster (``None``: start
      a fresh local one with ``workers`` CPUs and stop it afterwards; ``"auto"``: the
      running one); ``workers``: Ray actors (default: the cluster's CPUs);
      ``worker_options``: ``ray.remote`` options per actor (default ``{"num_cpus": 1}``;
      e.g. ``{"num_gpus": 1}``).
    - ``devices``: JAX devices per worker (`resolve_devices`; in Ray workers ``None``
      means the devices that worker sees).
    - ``on_chunk``: called with the chunk id in this process after each chunk is stored.
    - ``refine``: an adaptive map (`ltsf_jax.sweep`'s ``refine``; a grid without parameter
      axes). Its levels run in batches of ``chunk_size`` cells (the same batches on every
      run: a resumed store computes only the batches it lacks and reads the others), each
      written by this process; ``on_chunk`` gets the batch's running number.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    if workers is not None and (int(workers) != workers or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if executor == "serial" and (address is not None or workers not in (None, 1)):
        raise ValueError("address and workers apply to executor='ray' only")
    if chunk_size is None:
        runs = math.prod(np.size(v) for v in (param_axes or {}).values()) * (
            np.size(theta0) if paired else np.size(theta0) * np.size(omega_ratio)
        )
        chunk_size = stored_chunk_size(store) or default_store_chunk(runs)
    spec = SweepSpec.make(
        params,
        situation,
        theta0,
        omega_ratio,
        options,
        param_axes=param_axes,
        paired=paired,
        collapse_threshold=collapse_threshold,
        chunk_size=chunk_size,
        refine=refine,
        **settings,
    )
    cstore = ChunkStore.open(store, spec)
    how = dict(
        devices=devices,
        address=address,
        workers=workers,
        worker_options=worker_options,
        progress=progress,
        on_chunk=on_chunk,
    )
    pending = cstore.pending()
    if spec.refinement is not None and pending:
        return open_store(cstore.path), run_adaptive(spec, cstore, executor, **how)
    todo = set(pending)
    skipped = tuple(k for k in range(spec.n_chunks) if k not in todo)
    if not pending:  # nothing to do: no compile, no cluster
        report = RunReport(str(cstore.path), executor, 0, 0, spec.n_chunks, spec.batch, (), skipped, 0.0, 0.0)
        return open_store(cstore.path), report
    run = _run_serial if executor == "serial" else _run_ray
    return open_store(cstore.path), run(spec, cstore, pending, skipped, **how)


def _runs(spec: SweepSpec, k: int) -> int:
    return math.prod(s.stop - s.start for s in spec.chunk_region(k))


def _bar(spec: SweepSpec, pending: list[int], progress: bool) -> ProgressBar:
    """A progress bar over the runs of the ``pending`` chunks (with runs per second)."""
    return ProgressBar(sum(_runs(spec, k) for k in pending), f"situation {spec.situation}", progress)


def _run_serial(spec, cstore, pending, skipped, *, devices, progress, on_chunk, **_):
    t0 = time.perf_counter()
    kernel = ChunkKernel(spec, devices)
    kernel.warm_up()
    startup = time.perf_counter() - t0
    t0 = time.perf_counter()
    with _bar(spec, pending, progress) as bar:
        runs = 0
        for k in pending:
            cstore.write_chunk(k, kernel.compute(k))
            runs += _runs(spec, k)
            bar.done(runs)
            if on_chunk is not None:
                on_chunk(k)
    return RunReport(
        str(cstore.path),
        "serial",
        1,
        len(kernel.devices),
        spec.n_chunks,
        spec.batch,
        tuple(pending),
        skipped,
        startup,
        time.perf_counter() - t0,
        (os.getpid(),) * len(pending),
    )


def _run_ray(
    spec, cstore, pending, skipped, *, devices, address, workers, worker_options, progress, on_chunk
):
    t0 = time.perf_counter()
    pool = RayWorkers(
        spec,
        str(cstore.path.resolve()),
        devices=devices,
        address=address,
        workers=workers,
        worker_options=worker_options,
        most=len(pending),
    )
    try:
        n, n_dev = pool.workers, pool.devices
        startup = time.perf_counter() - t0
        t0 = time.perf_counter()
        pids = []
        with _bar(spec, pending, progress) as bar:
            runs = 0
            for k, pid in pool.map_unordered(lambda a, k: a.run.remote(k), pending):
                pids.append((k, pid))
                runs += _runs(spec, k)
                bar.done(runs)
                if on_chunk is not None:
                    on_chunk(k)
        compute = time.perf_counter() - t0
    finally:
        pool.close()
    order = {k: pid for k, pid in pids}
    return RunReport(
        str(cstore.path),
        "ray",
        n,
        n_dev,
        spec.n_chunks,
        spec.batch,
        tuple(sorted(order)),
        skipped,
        startup,
        compute,
        tuple(order[k] for k in sorted(order)),
    )
