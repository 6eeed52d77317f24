"""Many runs at once: the batched loop over chunks, devices and CPU threads.

`run_points` takes the `RunRecord` of an entry point (`ltsf_jax.solvers.record`) and
paired starts ``(theta0[k], omega_ratio[k])``, queues them by
expected length, cuts them into chunks of one compiled size (the last one padded) and
runs each chunk through `ltsf_jax.solvers.loop.run_queue`, split over the devices and,
on a CPU, over one thread per core (`dispatch_chunk`). It returns the `Diagnostics`
fields as NumPy arrays in the input order; the analyses above (sweeps, critical values)
and the stores (`ltsf_jax.storage`) are built on it.
"""

from __future__ import annotations

import dataclasses
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from ..core.validation import check_int
from ..physics.beads import formation_start
from .backend import cpu_tuned_jit
from .diagnostics import Diagnostics
from .loop import run_queue
from .record import RunRecord


def default_chunk_size() -> int:
    """Runs per compiled batch: 8192 on a CPU (smaller chunks' queues idle longer at their
    ends, `benchmarks/README.md`), 65536 on an accelerator (enough lanes to fill it)."""
    return 8192 if jax.default_backend() == "cpu" else 65536


def host_threads(devices, runs: int) -> int:
    """Concurrent slices per device for a chunk of ``runs``: on a CPU host, the cores this
    process may use divided among the ``devices``, but no slice under 2 runs (a one-run
    slice compiles to a program whose results differ from a batch's in the last bits);
    1 on an accelerator (one slice fills it)."""
    if jax.default_backend() != "cpu":
        return 1
    usable = (
        len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    )  # (macOS: no affinity)
    cores = max(1, usable // len(devices))
    return max(1, min(cores, runs // (2 * len(devices))))


def dispatch_chunk(
    record: RunRecord, lanes, devices=None, threads: int = 1, tau1: float | None = None
) -> dict[str, np.ndarray]:
    """Run one chunk of ``record``'s runs on ``devices``, ``threads`` slices per device (see
    `host_threads`).

    Slice ``i`` of ``k`` takes every ``k``-th lane from lane ``i`` (the chunk comes sorted
    by expected length, so each slice gets its share of long and short runs). Every slice
    runs the same one-device executable, so the results do not depend on the placement.
    On a CPU the slices run in concurrent threads, one core each: XLA spreads the small
    kernels of *one* loop over the cores at a high synchronisation cost
    (`benchmarks/README.md`). ``lanes``: ``(theta0, omega_ratio, rho, kappa)``
    of equal length, a multiple of ``len(devices) * threads``; ``devices=None``: the
    default device; ``tau1``: the horizon (default the record's; a compile's warm-up takes
    a tiny one). Returns the `Diagnostics` fields as NumPy arrays, in lane order.
    """
    devices = (jax.devices()[0],) if devices is None else tuple(devices)
    k = len(devices) * int(threads)
    dyn, static = eqx.partition(record.model, eqx.is_array)
    tau1 = record.tau1 if tau1 is None else tau1

    def run(i):
        dev = devices[i % len(devices)]
        if len(devices) == 1 and dev == jax.devices()[0]:
            put = jnp.asarray  # uncommitted arrays: one shared compile
        else:
            put = lambda a: jax.device_put(jnp.asarray(a), dev)
        lane_model = eqx.combine(jax.tree.map(put, dyn), static)
        out = run_chunk(lane_model, *(put(a[i::k]) for a in lanes), put(tau1), record.start, record.loop)
        return {f.name: np.asarray(getattr(out, f.name)) for f in dataclasses.fields(Diagnostics)}

    if k == 1:
        return run(0)
    with ThreadPoolExecutor(k) as pool:
        parts = list(pool.map(run, range(k)))
    return {
        f: np.stack([p[f] for p in parts], axis=1).reshape((-1,) + parts[0][f].shape[1:]) for f in parts[0]
    }


_BARS: list = []  # the progress bars open (`ProgressBar`), the innermost last
_BARS_LOCK = threading.Lock()


def _count_finished(k) -> None:
    """Host side of `run_queue`'s ``report``: ``k`` more runs finished, on the current bar."""
    with _BARS_LOCK:
        if _BARS:
            bar = _BARS[-1]
            bar.update(min(int(k), max(bar.total - bar.n, 0)))


class ProgressBar:
    """A tqdm bar over ``total`` runs that the compiled chunks feed as their runs finish
    (a few reports per chunk, from inside the loop); `done` sets it to ``runs`` when a
    chunk is back. ``with ProgressBar(total, desc, enabled) as bar:``."""

    def __init__(self, total: int, desc: str, enabled: bool = True):
        self.bar = tqdm(total=total, desc=desc, unit="run", unit_scale=True, disable=not enabled)

    def __enter__(self) -> ProgressBar:
        with _BARS_LOCK:
            _BARS.append(self.bar)
        return self

    def __exit__(self, *exc) -> None:
        with _BARS_LOCK:
            _BARS.remove(self.bar)
        self.bar.close()

    def done(self, runs: int) -> None:
        """``runs`` runs are finished in all (the loop leaves a chunk's last few unreported)."""
        with _BARS_LOCK:
            self.bar.update(max(min(runs, self.bar.total) - self.bar.n, 0))


@cpu_tuned_jit
def run_chunk(model, theta0, omega_ratio, rho, kappa, tau1, start, settings):
    """The compiled chunk: initial states of docs/model.md §4 (per-lane ``rho``, ``kappa``) and
    `ltsf_jax.solvers.loop.run_queue` over them (one device, one slice)."""

    def initial(t, w, r, k):
        return formation_start(eqx.tree_at(lambda m: (m.rho, m.kappa), model, (r, k)), t, w, start)

    y0 = jax.vmap(initial)(theta0, omega_ratio, rho, kappa)
    return run_queue(model, y0, rho, kappa, tau1, settings, report=_count_finished)


def run_points(
    record: RunRecord,
    theta0: np.ndarray,
    omega_ratio: np.ndarray,
    *,
    chunk_size: int | None = None,
    progress: bool = True,
    rho: np.ndarray | None = None,
    kappa: np.ndarray | None = None,
    devices=None,
) -> dict[str, np.ndarray]:
    """Diagnostics for paired points ``(theta0[k], omega_ratio[k])`` as NumPy arrays.

    The batched core of `ltsf_jax.sweep`, for the runs of ``record`` (a `RunRecord` of
    `ltsf_jax.solvers.record.resolve_loop`): chunks of ``chunk_size`` runs, the last one
    padded by repeating its final point (padding results are dropped); each chunk runs on
    ``LoopSettings.lanes`` concurrent lanes fed from a queue
    (`ltsf_jax.solvers.loop.run_queue`). ``rho``, ``kappa`` (`FormationParams.rho`,
    `.kappa`, one per point) vary the parameters per run (the record's step budget must
    have been resolved for those ``kappa``); default: those of ``record.params`` for every
    point. Runs are queued by decreasing ``|omega_ratio|`` (long runs first, so that the
    short ones fill the end; results come back in the input order) and each chunk is split
    over ``devices`` (default: all local devices) and, on a CPU, over threads, one per core
    (`dispatch_chunk`, `host_threads`).
    """
    chunk_size = default_chunk_size() if chunk_size is None else check_int("chunk_size", chunk_size)
    params = record.params
    n = np.size(theta0)
    lanes = [
        theta0,
        omega_ratio,
        np.full(n, params.rho) if rho is None else rho,
        np.full(n, params.kappa) if kappa is None else kappa,
    ]
    lanes = [np.asarray(a, dtype=float) for a in lanes]
    if any(a.shape != (n,) for a in lanes):
        raise ValueError(
            "theta0, omega_ratio, rho and kappa must be 1-D of one length, got shapes "
            f"{[a.shape for a in lanes]}"
        )
    devices = tuple(jax.local_devices()) if devices is None else tuple(devices)
    threads = host_threads(devices, min(int(chunk_size), n))
    n_slices = len(devices) * threads
    chunk_size = math.ceil(min(int(chunk_size), n) / n_slices) * n_slices
    n_chunks = math.ceil(n / chunk_size)
    order = np.argsort(-np.abs(lanes[1]), kind="stable")
    pad = n_chunks * chunk_size - n
    lanes = [np.concatenate([a[order], np.full(pad, a[order][-1])]) for a in lanes]
    parts = []
    with ProgressBar(n, f"situation {record.situation.number}", progress) as bar:
        for k in range(n_chunks):
            sl = slice(k * chunk_size, (k + 1) * chunk_size)
            parts.append(dispatch_chunk(record, [a[sl] for a in lanes], devices, threads))
            bar.done(min(sl.stop, n))
    result = {}
    for f in parts[0]:
        flat = np.concatenate([p[f] for p in parts])[:n]
        result[f] = np.empty_like(flat)
        result[f][order] = flat
    return result
