"""Scale-out sweeps: kill -9 and resume, multi-device sharding, a Ray cluster.

Each claim is checked against one uninterrupted serial store, cell for cell (bitwise):
situation 1, a 4 x 8 grid, 4 lanes per chunk (8 chunks), half an orbit.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import xarray as xr

import ltsf_jax as lj
from ltsf_jax.storage.executors import ChunkKernel, RunReport, resolve_devices, sweep_to_store
from ltsf_jax.storage.spec import SweepSpec
from ltsf_jax.storage.store import open_store

ORBITS = 0.5
TH = np.linspace(-1.2, 1.2, 4)
OM = np.linspace(-4.0, 4.0, 8)
KW = dict(orbits=ORBITS, chunk_size=4, progress=False)
N_CHUNKS = 8

_HEADER = """
import sys, time, json
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import ltsf_jax as lj
from ltsf_jax.storage.executors import sweep_to_store
TH = np.linspace(-1.2, 1.2, 4)
OM = np.linspace(-4.0, 4.0, 8)
KW = dict(orbits=0.5, chunk_size=4, progress=False)
"""


def _script(body: str) -> str:
    return textwrap.dedent(_HEADER) + textwrap.dedent(body)


def _load(path):
    return open_store(path).load()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted serial store of the grid."""
    path = tmp_path_factory.mktemp("ref") / "ref.zarr"
    _, rep = sweep_to_store(lj.FormationParams(), 1, TH, OM, path, **KW)
    assert rep.computed == tuple(range(N_CHUNKS))
    return _load(path)


def test_kill_and_resume_loses_and_repeats_nothing(reference, tmp_path):
    """kill -9 a sweep after 3 chunks; the rerun computes exactly the 5 others."""
    path = tmp_path / "killed.zarr"
    script = _script(f"""
        def on_chunk(k):
            print(k, flush=True)
            time.sleep(0.5)  # let the test kill us between chunks or in the next one
        sweep_to_store(lj.FormationParams(), 1, TH, OM, {str(path)!r}, on_chunk=on_chunk, **KW)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    first = []
    try:
        deadline = time.monotonic() + 120
        while len(first) < 3 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            first.append(int(line))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert len(first) == 3, "the sweep did not report 3 chunks before the deadline"
    done_after_kill = set(np.flatnonzero(_load(path)["done"].values.ravel() == 1).tolist())
    assert set(first) <= done_after_kill and len(done_after_kill) < N_CHUNKS
    seen = []
    ds, rep = sweep_to_store(lj.FormationParams(), 1, TH, OM, path, on_chunk=seen.append, **KW)
    assert set(rep.skipped) == done_after_kill  # nothing computed twice
    assert set(rep.computed).isdisjoint(done_after_kill)
    assert sorted(rep.computed + rep.skipped) == list(range(N_CHUNKS))  # nothing lost
    assert sorted(seen) == list(rep.computed)
    xr.testing.assert_identical(ds.load(), reference)


@pytest.mark.slow  # 9 s, a process of its own; kill and resume runs in the default set
def test_multi_device_equals_serial(reference, tmp_path):
    """2 forced host devices: each chunk is split over both and the store is identical."""
    path = tmp_path / "two.zarr"
    script = _script(f"""
        from ltsf_jax.storage.executors import ChunkKernel
        from ltsf_jax.storage.spec import SweepSpec
        spec = SweepSpec.make(lj.FormationParams(), 1, TH, OM, orbits=0.5, chunk_size=4)
        kernel = ChunkKernel(spec)  # all devices
        sw = sys.modules["ltsf_jax.solvers.batch"]
        used, run = set(), sw.run_chunk
        def spy(model, theta0, *rest):  # record where each slice runs
            used.update(theta0.devices())
            return run(model, theta0, *rest)
        sw.run_chunk = spy
        kernel.warm_up()  # one slice per device
        sw.run_chunk = run
        shards = [len(used)]
        _, rep = sweep_to_store(lj.FormationParams(), 1, TH, OM, {str(path)!r}, **KW)
        print(json.dumps(dict(devices=len(jax.devices()), kernel_devices=len(kernel.devices), shards=shards[0], report_devices=rep.devices)))
    """)
    env = os.environ | {"XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info == dict(devices=2, kernel_devices=2, shards=2, report_devices=2)
    xr.testing.assert_identical(_load(path), reference)


@pytest.mark.slow  # 13 s: a Ray cluster's start
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # Ray spawns its processes (fork + exec)
def test_ray_cluster_equals_serial(reference, tmp_path):
    """A real local Ray cluster with 2 workers writes the same store; both workers work."""
    pytest.importorskip("ray")
    path = tmp_path / "ray.zarr"
    ds, rep = sweep_to_store(lj.FormationParams(), 1, TH, OM, path, executor="ray", workers=2, **KW)
    assert rep.executor == "ray" and rep.workers == 2
    assert rep.computed == tuple(range(N_CHUNKS)) and rep.skipped == ()
    assert len(set(rep.chunk_workers)) == 2 and os.getpid() not in rep.chunk_workers
    xr.testing.assert_identical(ds.load(), reference)


def test_serial_executor_plumbing(reference, tmp_path, params):
    """Executor arguments, device selection and the report, on the serial backend."""
    with pytest.raises(ValueError, match="executor must be one of"):
        sweep_to_store(params, 1, TH, OM, tmp_path / "a.zarr", executor="dask", **KW)
    with pytest.raises(ValueError, match="executor='ray' only"):
        sweep_to_store(params, 1, TH, OM, tmp_path / "a.zarr", address="auto", **KW)
    with pytest.raises(ValueError, match="workers"):
        sweep_to_store(params, 1, TH, OM, tmp_path / "a.zarr", executor="ray", workers=0, **KW)
    with pytest.raises(ValueError, match="devices"):
        resolve_devices(len(resolve_devices()) + 1)
    with pytest.raises(ValueError, match="devices"):
        resolve_devices(["cpu"])
    spec = SweepSpec.make(params, 1, TH, OM, orbits=ORBITS, chunk_size=4)
    kernel = ChunkKernel(spec, devices=1)
    assert kernel.lanes == 4
    with pytest.raises(ValueError, match="1 to 4 lanes"):
        kernel(np.zeros(5), np.zeros(5), np.ones(5), np.ones(5))
    res = kernel.compute(3)
    region = spec.chunk_region(3)
    for name in ("motion", "min_distance_01", "num_steps"):
        np.testing.assert_array_equal(res[name], reference[name].values[region].ravel())
    # the store from a half-finished serial run completes to the reference
    path = tmp_path / "half.zarr"
    from ltsf_jax.storage.store import ChunkStore

    store = ChunkStore.open(path, spec)
    for k in (0, 5):
        store.write_chunk(k, kernel.compute(k))
    ds, rep = sweep_to_store(params, 1, TH, OM, path, devices=1, **KW)
    assert isinstance(rep, RunReport) and rep.skipped == (0, 5) and rep.computed == (1, 2, 3, 4, 6, 7)
    assert rep.workers == 1 and rep.devices == 1 and rep.runs_per_s > 0 and "6 chunk(s) computed, 2 skipped" in rep.summary()
    xr.testing.assert_identical(ds.load(), reference)
