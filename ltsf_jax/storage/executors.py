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

import dataclasses
import math
import os
import time
from collections.abc import Iterable
from typing import Any, cast

import jax
import numpy as np
import xarray as xr

from ..analyses import schema
from ..analyses.adaptive import adaptive_map
from ..analyses.classify import classify
from ..solvers.batch import ProgressBar, dispatch_chunk, host_threads
from ..solvers.diagnostics import Diagnostics
from ..solvers.options import RunOptions
from .spec import SweepSpec, default_store_chunk
from .store import ChunkStore, open_store, stored_chunk_size

EXECUTORS = ("serial", "ray")


def resolve_devices(devices=None) -> tuple:
    """``None``: all of ``jax.local_devices()``; an int ``n``: the first ``n``; or a
    sequence of ``jax.Device``."""
    local = jax.local_devices()
    if devices is None:
        return tuple(local)
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        if not 1 <= int(devices) <= len(local):
            raise ValueError(
                f"devices must be in [1, {len(local)}] (jax.local_devices() has {len(local)}), got "
                f"{devices!r}"
            )
        return tuple(local[: int(devices)])
    out = tuple(cast(Iterable, devices))  # a sequence of jax.Device, or refused below
    if not out or not all(isinstance(d, jax.Device) for d in out):
        raise ValueError(
            f"devices must be None, an int or a non-empty sequence of jax.Device, got {devices!r}"
        )
    return out


class ChunkKernel:
    """The compiled chunk function of one `SweepSpec` on a set of devices.

    Calling it with 1-D lanes (``theta0`` rad, ``omega_ratio``, ``rho``, ``kappa``, at most
    ``spec.batch`` of them) pads them to ``lanes`` (``spec.batch`` rounded up to a multiple
    of the slice count, repeating the last lane), runs the one-device chunk executable on
    each slice (`ltsf_jax.solvers.batch.dispatch_chunk`: ``threads`` per device, default
    `ltsf_jax.solvers.batch.host_threads`), and returns the diagnostics and ``motion`` of
    the given lanes as NumPy.
    """

    def __init__(self, spec: SweepSpec, devices=None, threads=None):
        self.spec = spec
        self.devices = resolve_devices(devices)
        self.threads = host_threads(self.devices, spec.batch) if threads is None else int(threads)
        n = len(self.devices) * self.threads
        self.lanes = math.ceil(spec.batch / n) * n

    def _launch(self, lanes: list[np.ndarray], tau1: float | None = None):
        return dispatch_chunk(self.spec.record, lanes, self.devices, self.threads, tau1=tau1)

    def __call__(self, theta0, omega_ratio, rho, kappa) -> dict[str, np.ndarray]:
        lanes = [np.asarray(a, dtype=float) for a in (theta0, omega_ratio, rho, kappa)]
        n = lanes[0].size
        if not 1 <= n <= self.lanes or any(a.shape != (n,) for a in lanes):
            raise ValueError(
                f"a chunk takes 1 to {self.lanes} lanes of equal 1-D shape, got {[a.shape for a in lanes]}"
            )
        lanes = [np.concatenate([a, np.full(self.lanes - n, a[-1])]) for a in lanes]
        res = {f: v[:n] for f, v in self._launch(lanes).items()}
        res["motion"] = np.asarray(classify(Diagnostics(**res), self.spec.collapse_threshold))
        res["computed"] = np.ones(n, np.int8)
        return res

    def warm_up(self) -> float:
        """Compile (and run over a horizon of 1e-6 orbits); returns the seconds taken."""
        t = time.perf_counter()
        lanes = self.spec.chunk_lanes(0)[:4]
        lanes = [np.concatenate([a, np.full(self.lanes - a.size, a[-1])]) for a in lanes]
        self._launch(lanes, 2e-6 * math.pi)
        return time.perf_counter() - t

    def compute(self, k: int) -> dict[str, np.ndarray]:
        """Diagnostics and ``motion`` of chunk ``k`` of the spec (flat lanes)."""
        t, w, r, kap, _ = self.spec.chunk_lanes(k)
        return self(t, w, r, kap)


@dataclasses.dataclass(frozen=True)
class RunReport:
    """What one `sweep_to_store` call did.

    ``computed``/``skipped``: chunk ids computed now / found done in the store;
    ``workers``: processes (1 for ``"serial"``); ``devices``: JAX devices per worker;
    ``startup_s``: cluster start and compile (s); ``compute_s``: the chunk loop (s);
    ``chunk_workers``: for each computed chunk, the pid of the process that computed it.
    """

    store: str
    executor: str
    workers: int
    devices: int
    total_chunks: int
    lanes_per_chunk: int
    computed: tuple[int, ...]
    skipped: tuple[int, ...]
    startup_s: float
    compute_s: float
    chunk_workers: tuple[int, ...] = ()

    @property
    def runs_per_s(self) -> float:
        """Throughput of the chunk loop: computed lanes (initial conditions) per second."""
        return (
            len(self.computed) * self.lanes_per_chunk / self.compute_s if self.compute_s > 0 else float("nan")
        )

    def summary(self) -> str:
        if not self.computed:
            return (
                f"{self.executor}: nothing to compute, all {len(self.skipped)} of {self.total_chunks} "
                "chunk(s) skipped (already in the store)"
            )
        return (
            f"{self.executor} ({self.workers} worker(s) x {self.devices} device(s)): {len(self.computed)} "
            f"chunk(s) computed, {len(self.skipped)} skipped (already in the store), of {self.total_chunks}; "
            f"startup {self.startup_s:.1f} s, compute {self.compute_s:.1f} s ({self.runs_per_s:.1f} runs/s)"
        )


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
        return open_store(cstore.path), _run_adaptive(spec, cstore, executor, **how)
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


class _Worker:
    """Body of the Ray actor: one compiled `ChunkKernel` writing into the shared store."""

    def __init__(self, spec: SweepSpec, store_path: str | None, x64: bool, devices):
        import ray  # optional dependency (the "cluster" extra)

        jax.config.update("jax_enable_x64", bool(x64))
        cpus = int(ray.get_runtime_context().get_assigned_resources().get("CPU", 1))
        devices = resolve_devices(devices)
        threads = min(host_threads(devices, spec.batch), max(1, cpus))  # the actor's share of the cores
        self.kernel = ChunkKernel(spec, devices, threads=threads)
        # an adaptive map's workers return their results (None): the driver writes them
        self.store = None if store_path is None else ChunkStore.open(store_path, spec, create=False)

    def warm_up(self) -> float:
        return self.kernel.warm_up()

    def run(self, k: int) -> tuple[int, int]:
        assert self.store is not None, "a worker of a chunked store has its store"
        self.store.write_chunk(k, self.kernel.compute(k))
        return k, os.getpid()

    def cells(self, b: int, lanes) -> tuple[int, int, dict[str, np.ndarray]]:
        """Batch ``b`` of an adaptive map's level: its results, for the driver to write."""
        return b, os.getpid(), self.kernel(*lanes)

    def info(self) -> tuple[int, int]:
        return os.getpid(), len(self.kernel.devices)


def _import_ray():
    """``(ray, ActorPool)``; a one-line error where Ray is not installed."""
    try:
        # Ray is an optional dependency (the "cluster" extra)
        import ray
        from ray.util import ActorPool
    except ImportError:
        raise ValueError(
            'executor="ray" needs Ray: pip install "ray>=2.40" (or the extra ltsf_jax[cluster])'
        ) from None
    return ray, ActorPool


def _init_ray(ray, address, workers) -> bool:
    """Connect to Ray (``address=None``: a fresh local cluster of ``workers`` CPUs) unless
    this process is connected already; whether a cluster was started here."""
    if ray.is_initialized():
        return False
    # ray.init annotates logging_level as an int, though its default is the name "info": the ignores
    if address is None:
        ray.init(
            address="local",
            num_cpus=workers or os.cpu_count(),
            include_dashboard=False,
            logging_level="ERROR",  # pyright: ignore[reportArgumentType]
            log_to_driver=False,
        )
        return True
    ray.init(address=address, logging_level="ERROR", log_to_driver=False)  # pyright: ignore[reportArgumentType]
    return False


def _run_ray(
    spec, cstore, pending, skipped, *, devices, address, workers, worker_options, progress, on_chunk
):
    ray, ActorPool = _import_ray()
    if isinstance(devices, (list, tuple)):
        raise ValueError("with executor='ray', devices must be None or an int (per worker)")
    t0 = time.perf_counter()
    started = _init_ray(ray, address, workers)
    actors: list[Any] = []  # handles of the workers (Ray types them ActorProxy, ray.kill ActorHandle)
    try:
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        opts: dict[str, Any] = {"num_cpus": 1} | dict(worker_options or {})
        cls = ray.remote(**opts)(_Worker)
        n = min(n, len(pending))
        actors = [
            # jax's Config declares no attribute per flag (they are set at runtime): the ignore
            cls.remote(spec, str(cstore.path.resolve()), bool(jax.config.jax_enable_x64), devices)  # pyright: ignore[reportAttributeAccessIssue]
            for _ in range(n)
        ]
        n_dev = ray.get(actors[0].info.remote())[1]
        ray.get([a.warm_up.remote() for a in actors])
        startup = time.perf_counter() - t0
        t0 = time.perf_counter()
        pids = []
        with _bar(spec, pending, progress) as bar:
            runs = 0
            for k, pid in ActorPool(actors).map_unordered(lambda a, k: a.run.remote(k), pending):
                pids.append((k, pid))
                runs += _runs(spec, k)
                bar.done(runs)
                if on_chunk is not None:
                    on_chunk(k)
        compute = time.perf_counter() - t0
    finally:
        for a in actors:
            ray.kill(a)
        if started:
            ray.shutdown()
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


def _batches(flat: np.ndarray, size: int) -> list[np.ndarray]:
    return [flat[i : i + size] for i in range(0, flat.size, size)]


def _run_adaptive(spec, cstore, executor, *, devices, address, workers, worker_options, progress, on_chunk):
    """An adaptive map into ``cstore`` (`ltsf_jax.analyses.adaptive.adaptive_map`): each
    level's cells in batches of ``spec.batch``; a batch the store holds already is read,
    the others computed (here, or by Ray actors that return their results) and written
    by this process; at the end the filled cells and the ``done`` flags."""
    refinement = spec.refinement
    wanted = ("motion",) + ((refinement.variable,) if refinement.variable else ())
    counter = {"batch": 0}
    computed_ids, skipped_ids, pids = [], [], []
    t0 = time.perf_counter()
    pool = _BatchPool(spec, executor, devices, address, workers, worker_options)
    startup = time.perf_counter() - t0
    try:
        with ProgressBar(math.prod(spec.shape), f"situation {spec.situation}", progress) as bar:
            runs = {"n": 0}

            def compute(flat):
                out = {name: np.empty(flat.size, schema.VARIABLES[name].dtype) for name in wanted}
                todo, at = [], 0
                for cells in _batches(flat, spec.batch):
                    b = counter["batch"]
                    counter["batch"] += 1
                    part = slice(at, at + cells.size)
                    at += cells.size
                    if cstore.computed_cells(cells).all():
                        got = cstore.read_cells(cells, wanted)
                        for name in wanted:
                            out[name][part] = got[name]
                        skipped_ids.append(b)
                    else:
                        todo.append((b, cells, part))
                for (b, cells, part), (pid, res) in pool.map(todo):
                    cstore.write_cells(cells, res)
                    for name in wanted:
                        out[name][part] = res[name]
                    computed_ids.append(b)
                    pids.append(pid)
                    if on_chunk is not None:
                        on_chunk(b)
                runs["n"] += flat.size
                bar.done(runs["n"])
                return out

            motion, computed, _ = adaptive_map(spec.shape, refinement, compute)
            bar.done(math.prod(spec.shape))  # the rest filled
        cstore.finish_adaptive(motion, computed)
    finally:
        pool.close()
    order = sorted(range(len(computed_ids)), key=lambda i: computed_ids[i])
    return RunReport(
        str(cstore.path),
        executor,
        pool.workers,
        pool.devices,
        counter["batch"],
        spec.batch,
        tuple(computed_ids[i] for i in order),
        tuple(sorted(skipped_ids)),
        startup,
        time.perf_counter() - t0 - startup,
        tuple(pids[i] for i in order),
    )


class _BatchPool:
    """Where an adaptive map's batches run: a `ChunkKernel` here, or Ray actors that return
    their results (`_Worker.cells`). ``map([(b, cells, part), ...])`` yields each item with
    ``(pid, results)``, in the order given (serial) or as they finish (Ray)."""

    def __init__(self, spec, executor, devices, address, workers, worker_options):
        self.spec, self.executor = spec, executor
        self.kernel = None
        self.actors: list[Any] = []
        self.started = False
        if executor == "serial":
            self.kernel = ChunkKernel(spec, devices)
            self.kernel.warm_up()
            self.workers, self.devices = 1, len(self.kernel.devices)
            return
        ray, _ = _import_ray()
        if isinstance(devices, (list, tuple)):
            raise ValueError("with executor='ray', devices must be None or an int (per worker)")
        self.started = _init_ray(ray, address, workers)
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        opts: dict[str, Any] = {"num_cpus": 1} | dict(worker_options or {})
        cls = ray.remote(**opts)(_Worker)
        self.actors = [
            cls.remote(spec, None, bool(jax.config.jax_enable_x64), devices)  # pyright: ignore[reportAttributeAccessIssue]
            for _ in range(n)
        ]
        self.devices = ray.get(self.actors[0].info.remote())[1]
        ray.get([a.warm_up.remote() for a in self.actors])
        self.workers = n

    def map(self, todo):
        if self.kernel is not None:
            for item in todo:
                yield item, (os.getpid(), self.kernel(*self.spec.cell_lanes(item[1])))
            return
        ray, ActorPool = _import_ray()
        by_id = {item[0]: item for item in todo}
        jobs = [(item[0], self.spec.cell_lanes(item[1])) for item in todo]
        for b, pid, res in ActorPool(self.actors).map_unordered(lambda a, job: a.cells.remote(*job), jobs):
            yield by_id[b], (pid, res)

    def close(self):
        if self.actors:
            ray, _ = _import_ray()
            for a in self.actors:
                ray.kill(a)
            if self.started:
                ray.shutdown()
