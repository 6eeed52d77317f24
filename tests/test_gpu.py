"""The GPU path: the same sweep on a CUDA device, no code changes.

Run with ``pytest -m gpu`` on a host whose jax sees a GPU (``benchmarks/gpu.sh`` does);
skipped elsewhere.
"""

import jax
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.solvers.batch import run_points
from ltsf_jax.solvers.record import resolve_loop

pytestmark = pytest.mark.gpu


@pytest.mark.parametrize("solver", [{}, {"solver": "blanes_moan4"}], ids=["tsit5", "blanes_moan4"])
@pytest.mark.parametrize("dtype, rtol", [("float64", 1e-6), ("float32", 1e-3)])
def test_gpu_sweep_matches_cpu(params, solver, dtype, rtol):
    """Classes equal and taut-lane diagnostics to ``rtol`` between a GPU and a CPU run,
    with the adaptive loop and with the fixed-step splitting, in float64 and float32
    (float32: the GPU's fused multiply-adds round differently, and a float32 run's
    round-off reaches ~1e-4 of the angle in one orbit, `tests/test_float32.py`)."""
    gpus = [d for d in jax.devices() if d.platform == "gpu"]
    if not gpus:
        pytest.skip("no CUDA device visible to jax")
    rng = np.random.default_rng(0)
    th, om = rng.uniform(-1.2, 1.2, 256), rng.uniform(-4.0, 4.0, 256)
    record = resolve_loop(params, 2, lj.RunOptions(orbits=1.0, prestretch=True, dtype=dtype, **solver))
    gpu = run_points(record, th, om, devices=gpus[:1], progress=False)
    cpu = run_points(record, th, om, devices=jax.devices("cpu")[:1], progress=False)
    cls = lambda out: np.asarray(lj.classify(lj.Diagnostics(**out)))
    assert np.mean(cls(gpu) == cls(cpu)) >= 0.98  # lanes that graze slack may part
    taut = (cpu["min_distance_01"] > 1.0) & (cpu["min_distance_02"] > 1.0)
    assert taut.sum() > 50
    for f in ("total_rotation", "max_abs_angle", "min_distance_01"):
        np.testing.assert_allclose(gpu[f][taut], cpu[f][taut], rtol=rtol, atol=1e-9, err_msg=f)
