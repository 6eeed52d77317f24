"""The compiled chunk function of a stored sweep and its workers: `ChunkKernel` (one
`SweepSpec` on a set of devices), `ChunkWorker` (its Ray actor), `RunReport` (what a
`ltsf_jax.storage.executors.sweep_to_store` call did) and the Ray connection.

Ray is an optional dependency (the ``cluster`` extra): `import_ray` says so in one line.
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

from ..analyses.classify import classify
from ..solvers.batch import dispatch_chunk, host_threads
from ..solvers.diagnostics import Diagnostics
from .spec import SweepSpec
from .store import ChunkStore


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


class ChunkWorker:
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


def import_ray():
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


def init_ray(ray, address, workers) -> bool:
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


class RayWorkers:
    """`ChunkWorker` actors on a Ray cluster, compiled and warmed up (``address``,
    ``workers``, ``worker_options`` as in `ltsf_jax.storage.executors.sweep_to_store`; at
    most ``most`` of them). ``store_path``: the store they write into, or ``None`` (they
    return their batches). `map_unordered` hands out work; `close` ends the actors, and the
    cluster if it was started here."""

    def __init__(
        self, spec: SweepSpec, store_path: str | None, *, devices, address, workers, worker_options, most=None
    ):
        self.ray, self.pool_class = import_ray()
        if isinstance(devices, (list, tuple)):
            raise ValueError("with executor='ray', devices must be None or an int (per worker)")
        self.started = init_ray(self.ray, address, workers)
        self.actors: list[Any] = []  # handles (Ray types them ActorProxy, ray.kill ActorHandle)
        try:
            n = workers or max(1, int(self.ray.cluster_resources().get("CPU", 1)))
            n = n if most is None else min(n, most)
            opts: dict[str, Any] = {"num_cpus": 1} | dict(worker_options or {})
            cls = self.ray.remote(**opts)(ChunkWorker)
            self.actors = [
                # jax's Config declares no attribute per flag (they are set at runtime): the ignore
                cls.remote(spec, store_path, bool(jax.config.jax_enable_x64), devices)  # pyright: ignore[reportAttributeAccessIssue]
                for _ in range(n)
            ]
            self.devices = self.ray.get(self.actors[0].info.remote())[1]
            self.ray.get([a.warm_up.remote() for a in self.actors])
        except BaseException:
            self.close()
            raise

    @property
    def workers(self) -> int:
        return len(self.actors)

    def map_unordered(self, fn, items):
        """``fn(actor, item)`` (a remote call) for every item, results as they finish."""
        return self.pool_class(self.actors).map_unordered(fn, items)

    def close(self) -> None:
        for a in self.actors:
            self.ray.kill(a)
        self.actors = []
        if self.started:
            self.ray.shutdown()
            self.started = False
