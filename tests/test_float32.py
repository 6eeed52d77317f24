"""The batched loop's float32 path (`RunOptions.dtype`): refusals, what stays float64,
the tether strain's precision, and the runs against independent references (the SI
DOP853 reference of `test_simulate` and float64 arithmetic on the same inputs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.interface import cli
from ltsf_jax.physics.tether import separation_and_strain


def test_dtype_is_validated_and_the_paths_without_it_refuse_it(params):
    assert lj.RunOptions(dtype=np.float32).dtype == "float32"
    with pytest.raises(ValueError, match=r"dtype must be one of \('float64', 'float32'\), got 'float16'"):
        lj.RunOptions(dtype="float16")
    with pytest.raises(ValueError, match="dtype 'float32' is an arithmetic of the batched loop.*diffrax in float64"):
        lj.simulate(params, 1, 0.0, -1.0, dtype="float32", orbits=0.1)
    with pytest.raises(ValueError, match="dtype 'float32' is measured on circular orbits only"):
        lj.diagnose(lj.FormationParams(eccentricity=0.05), 1, 0.0, -1.0, dtype="float32", orbits=0.1)
    with pytest.raises(ValueError, match="rtol must be >= 1e-06 with dtype 'float32'"):
        lj.sweep(params, 1, [0.0], [-1.0], dtype="float32", rtol=1e-8, orbits=0.1, progress=False)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["domain", "--dtype", "float16"])
    assert exit_.value.code == 2


def test_strain_of_float32_positions_keeps_float32s_relative_precision():
    """`separation_and_strain` on float32 ends against the strain of the same float32
    numbers in float64 (NumPy): relative error within 2 float32 ulps, where rounding
    ``d`` to float32 first (the naive form) is off by ~1e-4 of the strain."""
    rng = np.random.default_rng(0)
    phi, strain = rng.uniform(-math.pi, math.pi, 2000), rng.uniform(1e-5, 5e-3, 2000)
    near = (rng.normal(0.0, 3e-3, 2000), rng.normal(0.0, 3e-3, 2000))  # a free mother's small excursion
    far = (near[0] + (1 + strain) * np.sin(phi), near[1] + (1 + strain) * np.cos(phi))
    f32 = lambda u: np.asarray(u, np.float32)
    far32, near32 = tuple(map(f32, far)) + (0.0,), tuple(map(f32, near)) + (0.0,)
    exact = np.hypot(*(np.float64(a) - np.float64(b) for a, b in zip(far32[:2], near32[:2]))) - 1.0
    sep, d, got = separation_and_strain(far32, near32)
    assert got.dtype == np.float32 and d.dtype == np.float32 and sep[0].dtype == np.float32
    rel = np.abs(np.asarray(got, np.float64) - exact) / exact
    assert rel.max() < 2.4e-7
    naive = np.sqrt(sum((a - b) ** 2 for a, b in zip(far32[:2], near32[:2]))) - np.float32(1.0)
    assert (np.abs(naive - exact) / exact).max() > 1e-4


def test_float32_model_keeps_each_tethers_rest_length_exact():
    """A float32 run of unequal tethers (``L2/L1 = 1.3``) forms tether 2's strain from the
    exact rest length: against float64 on the same float32 positions, within 2.4e-7 of
    the strain, where the rest length rounded to float32 is off by ~3e-3 of a 1e-5 strain."""
    from ltsf_jax.solvers.loop import lower
    from ltsf_jax.solvers.record import LoopSettings, run_model

    model = run_model(lj.FormationParams(rest_length_m=(1e4, 1.3e4)), 1, lj.RunOptions())
    low = lower(model, LoopSettings(dtype="float32"))
    assert low.kappa.dtype == np.float32
    rng = np.random.default_rng(1)
    phi, strain = rng.uniform(-math.pi, math.pi, 2000), rng.uniform(1e-6, 1e-4, 2000)
    far = tuple(np.asarray(1.3 * (1 + strain) * f(phi), np.float32) for f in (np.sin, np.cos)) + (0.0,)
    exact = np.hypot(np.float64(far[0]), np.float64(far[1])) / 1.3 - 1.0
    got = np.asarray(separation_and_strain(far, None, low.bodies.rest[1])[2], np.float64)
    assert (np.abs(got - exact) / exact).max() < 2.4e-7


@pytest.mark.parametrize("solver, angle_rad", [("tsit5", 2e-4), ("blanes_moan4", 1e-3)])
def test_float32_state_with_float64_time_and_angle(params, solver, angle_rad):
    """The state is float32 (the final positions are float32 numbers); the time lands on
    the horizon exactly and the splitting takes exactly its 1024 steps per orbit (no
    extra step from float32 rounding of tau1/n); the unwrapped angle of a spinning run
    (17 rad in one orbit) is float64 and agrees with the float64 run within ``angle_rad``
    (measured 2026-12-18: 1.8e-4 rad with Tsit5, 5.2e-4 rad with the splitting)."""
    kw = dict(orbits=1.0, solver=solver)
    d32 = lj.diagnose(params, 1, 0.2, -3.0, dtype="float32", **kw)
    d64 = lj.diagnose(params, 1, 0.2, -3.0, **kw)
    pos = np.asarray(d32.final_position)
    assert np.array_equal(pos.astype(np.float32).astype(np.float64), pos)
    assert float(d32.final_time) == 2.0 * math.pi and d32.total_rotation.dtype == np.float64
    if solver == "blanes_moan4":
        assert int(d32.num_steps) == 1024
    assert abs(float(d32.total_rotation)) > 4 * math.pi
    assert float(d32.total_rotation) == pytest.approx(float(d64.total_rotation), abs=angle_rad)
    assert int(lj.classify(d32)) == int(lj.classify(d64))


def test_float32_sweep_records_its_dtype_and_classes(params):
    th, om = np.linspace(-1.2, 1.2, 4), np.linspace(-4.0, 4.0, 4)
    kw = dict(orbits=0.5, solver="blanes_moan4", progress=False)
    ds32, ds64 = lj.sweep(params, 1, th, om, dtype="float32", **kw), lj.sweep(params, 1, th, om, **kw)
    assert (ds32.attrs["dtype"], ds64.attrs["dtype"]) == ("float32", "float64")
    as_float32 = lambda ds: ds.final_position.values.astype(np.float32).astype(np.float64)
    assert np.array_equal(as_float32(ds32), ds32.final_position.values)  # the runs were float32 ...
    assert not np.array_equal(as_float32(ds64), ds64.final_position.values)  # ... and the float64 ones not
    assert np.mean(ds32.motion.values == ds64.motion.values) >= 0.9
