"""Adaptive maps into a store (docs/model.md §7.3): the levels of
`ltsf_jax.analyses.adaptive.adaptive_map` in fixed batches, written by this process.

Each level's cells are cut into batches of the store's chunk size, the same batches on
every run, so a store that was interrupted reads the batches it holds and computes the
others: it resumes to the uninterrupted store, cell for cell. Batches run here (one
`ChunkKernel`) or on Ray actors that return their results (`ChunkWorker.cells`).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from ..analyses import schema
from ..analyses.adaptive import adaptive_map
from ..solvers.batch import ProgressBar
from .kernels import ChunkKernel, RayWorkers, RunReport


def batches(flat: np.ndarray, size: int) -> list[np.ndarray]:
    return [flat[i : i + size] for i in range(0, flat.size, size)]


def run_adaptive(spec, cstore, executor, *, devices, address, workers, worker_options, progress, on_chunk):
    """An adaptive map into ``cstore`` (`ltsf_jax.analyses.adaptive.adaptive_map`): each
    level's cells in batches of ``spec.batch``; a batch the store holds already is read,
    the others computed (here, or by Ray actors that return their results) and written
    by this process; at the end the filled cells and the ``done`` flags."""
    refinement = spec.refinement
    wanted = ("motion",) + ((refinement.variable,) if refinement.variable else ())
    counter = {"batch": 0}
    computed_ids, skipped_ids, pids = [], [], []
    t0 = time.perf_counter()
    pool = BatchPool(spec, executor, devices, address, workers, worker_options)
    startup = time.perf_counter() - t0
    try:
        with ProgressBar(math.prod(spec.shape), f"situation {spec.situation}", progress) as bar:
            runs = {"n": 0}

            def compute(flat):
                out = {name: np.empty(flat.size, schema.VARIABLES[name].dtype) for name in wanted}
                todo, at = [], 0
                for cells in batches(flat, spec.batch):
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


class BatchPool:
    """Where an adaptive map's batches run: a `ChunkKernel` here, or `RayWorkers` that return
    their results (`ChunkWorker.cells`). ``map([(b, cells, part), ...])`` yields each item with
    ``(pid, results)``, in the order given (serial) or as they finish (Ray)."""

    def __init__(self, spec, executor, devices, address, workers, worker_options):
        self.spec = spec
        self.kernel, self.ray = None, None
        if executor == "serial":
            self.kernel = ChunkKernel(spec, devices)
            self.kernel.warm_up()
            self.workers, self.devices = 1, len(self.kernel.devices)
        else:
            self.ray = RayWorkers(
                spec, None, devices=devices, address=address, workers=workers, worker_options=worker_options
            )
            self.workers, self.devices = self.ray.workers, self.ray.devices

    def map(self, todo):
        if self.ray is None:
            assert self.kernel is not None
            for item in todo:
                yield item, (os.getpid(), self.kernel(*self.spec.cell_lanes(item[1])))
            return
        by_id = {item[0]: item for item in todo}
        jobs = [(item[0], self.spec.cell_lanes(item[1])) for item in todo]
        for b, pid, res in self.ray.map_unordered(lambda a, job: a.cells.remote(*job), jobs):
            yield by_id[b], (pid, res)

    def close(self):
        if self.ray is not None:
            self.ray.close()
