"""Adaptive maps and early exit (docs/model.md §7.3).

- The refinement's bookkeeping on class maps drawn here (a disc, a wavy boundary, an
  island): every cell decided, the computed cells the map's own, the filled ones right
  where the rule can see them, and the island the rule cannot see missed (its stated risk).
- `sweep(refine=...)` against the full sweep of the same grid.
- Early exit: the classes of lanes that stop once their class is decided against lanes
  that run to the horizon; the refused reclassification.
"""

from __future__ import annotations

import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.analyses.adaptive import Refinement, adaptive_map, as_refinement, axis_nodes


def drawn(shape, island=True):
    """A class map: a pendulum-like disc, spinning beyond a wavy line, irregular between,
    and a small irregular island in the spinning region."""
    th, om = np.meshgrid(np.linspace(-1.5, 1.5, shape[0]), np.linspace(-6, 6, shape[1]), indexing="ij")
    m = np.where((th / 0.9) ** 2 + (om / 1.3) ** 2 < 1, 0, np.where(np.abs(om) > 1.83 + 0.3 * np.sin(5 * th), 1, 2))
    if island:
        m[(th - 0.5) ** 2 + (om - 4) ** 2 < 0.02] = 2
    return m.astype(np.int8)


@pytest.mark.parametrize("shape", [(129, 129), (100, 77), (512, 512)])
def test_every_cell_is_decided_and_the_computed_ones_are_the_maps(shape):
    truth = drawn(shape, island=False)
    asked = []

    def compute(flat):
        assert np.all(np.diff(flat) > 0)  # sorted, each cell once per call
        asked.append(flat)
        return {"motion": truth.flat[flat]}

    motion, computed, per_level = adaptive_map(shape, Refinement(), compute)
    flat = np.concatenate(asked)
    assert np.unique(flat).size == flat.size  # no cell computed twice
    assert per_level == [a.size for a in asked] and computed.sum() == flat.size
    assert motion.min() >= 0
    np.testing.assert_array_equal(motion[computed], truth[computed])
    assert np.mean(motion == truth) == 1.0  # no feature smaller than a coarse block
    if shape == (512, 512):
        assert computed.mean() < 0.1  # measured 7.8 %


def test_an_island_inside_a_uniform_coarse_block_is_missed_and_a_finer_start_finds_it():
    """The rule's risk: the island (0.28 wide in omega0/Omega, one and a half coarse blocks of
    0.375 at 128 cells) touches no coarse node and is filled over; a coarse stride of 2 sees it."""
    shape = (128, 128)
    truth = drawn(shape)
    island = drawn(shape) != drawn(shape, island=False)
    compute = lambda flat: {"motion": truth.flat[flat]}
    coarse, _, _ = adaptive_map(shape, Refinement(), compute)
    assert np.all(coarse[island] == 1)  # filled as spinning
    fine, _, _ = adaptive_map(shape, Refinement(coarse=2), compute)
    assert np.mean(fine[island] == 2) > 0.9


def test_a_diagnostic_refines_where_the_classes_agree():
    """One class everywhere and a diagnostic rising by 1/256 per cell: by class the coarse
    nodes (stride 8) are all; with a tolerance of 0.01 the blocks refine down to stride 2,
    whose spread (0.0078) is within it."""
    shape = (257, 257)
    truth = np.zeros(shape, dtype=np.int8)
    ramp = np.linspace(0.0, 1.0, shape[1])[None, :].repeat(shape[0], 0)
    compute = lambda flat: {"motion": truth.flat[flat], "max_tilt": ramp.flat[flat]}
    _, by_class, _ = adaptive_map(shape, Refinement(neighbours=False), compute)
    _, by_tilt, _ = adaptive_map(shape, Refinement(variable="max_tilt", tolerance=0.01, neighbours=False), compute)
    assert by_class.sum() == axis_nodes(257, 8).size ** 2
    assert by_tilt.sum() == axis_nodes(257, 2).size ** 2


def test_bad_refinements_are_refused():
    with pytest.raises(ValueError, match="refine must be None, True, a coarse stride"):
        as_refinement("yes")
    with pytest.raises(ValueError, match="coarse must be a power of two >= 2"):
        as_refinement(3)
    with pytest.raises(ValueError, match="refine's variable and tolerance go together"):
        Refinement(variable="max_tilt")
    with pytest.raises(ValueError, match="at least 5 cells on each axis to refine, got a grid of 4 x 64"):
        Refinement().stride((4, 64))
    with pytest.raises(ValueError, match="coarse = 32 leaves fewer than 3 nodes on an axis of 33 cells"):
        Refinement(coarse=32).stride((33, 200))


TH, OM = np.linspace(-1.5, 1.5, 17), np.linspace(-6.0, 6.0, 33)


@pytest.fixture(scope="module")
def full_map():
    return lj.sweep(lj.FormationParams(), 1, TH, OM, orbits=2.0, progress=False)


@pytest.fixture(scope="module")
def refined_map():
    return lj.sweep(lj.FormationParams(), 1, TH, OM, orbits=2.0, progress=False, refine=True)


def test_an_adaptive_sweep_against_the_full_one(full_map, refined_map):
    """Situation 1, 17 x 33 cells, 2 orbits: the computed cells are the full map's runs;
    the filled ones carry the class and no diagnostics; the classes agree everywhere here."""
    ds = refined_map
    comp = ds.computed.values == 1
    assert 0.3 < comp.mean() < 0.9 and ds.attrs["adaptive"] == 1 and full_map.attrs["adaptive"] == 0
    assert np.all(full_map.computed.values == 1)
    np.testing.assert_array_equal(ds.motion.values[comp], full_map.motion.values[comp])
    np.testing.assert_allclose(ds.min_distance_01.values[comp], full_map.min_distance_01.values[comp], rtol=1e-12)
    assert np.all(np.isnan(ds.min_distance_01.values[~comp])) and np.all(ds.num_steps.values[~comp] == -1)
    assert np.mean(ds.motion.values == full_map.motion.values) == 1.0
    with pytest.raises(ValueError, match="paired points cannot be refined"):
        lj.sweep(lj.FormationParams(), 1, TH[:3], OM[:3], paired=True, refine=True)
    with pytest.raises(ValueError, match="refine's variable must be a scalar float diagnostic"):
        lj.sweep(lj.FormationParams(), 1, TH, OM, orbits=0.1, refine=Refinement(variable="status", tolerance=1.0))


def test_early_exit_keeps_every_class_and_says_which_runs_ended(full_map):
    """The same map with early exit: equal classes; the runs that ended early are irregular,
    stopped before the horizon with their class decided (a collapse, or a swing over pi/2 and
    a reversed spin); the others are the full map's runs."""
    ds = lj.sweep(lj.FormationParams(), 1, TH, OM, orbits=2.0, progress=False, early_exit=True)
    np.testing.assert_array_equal(ds.motion.values, full_map.motion.values)
    ended = ds.status.values == int(lj.SolveStatus.DECIDED)
    assert ended.sum() > 10 and ds.attrs["early_exit"] == 1
    assert np.all(ds.motion.values[ended] == int(lj.Motion.IRREGULAR))
    assert np.all(ds.final_time.values[ended] < 4 * np.pi) and np.all(ds.final_time.values[~ended] == 4 * np.pi)
    collapsed = np.minimum(ds.min_distance_01.values, ds.min_distance_02.values) < 0.95
    over = (ds.max_abs_angle.values >= np.pi / 2) & (ds.spin_sign_changes.values > 0)
    assert np.all((collapsed | over)[ended])
    np.testing.assert_array_equal(ds.num_steps.values[~ended], full_map.num_steps.values[~ended])
    assert ds.num_steps.values.sum() < full_map.num_steps.values.sum()
    # another threshold: above the map's is known, below it is not where a collapse ended a run
    np.testing.assert_array_equal(lj.reclassify(ds, 0.97).values, lj.reclassify(full_map, 0.97).values)
    np.testing.assert_array_equal(lj.reclassify(full_map, 0.5).values,
                                  lj.classify(lj.Diagnostics(**{k: full_map[k].values for k in (
                                      "min_distance_01", "min_distance_02", "max_abs_angle", "angle_min", "angle_max",
                                      "total_rotation", "spin_sign_changes", "slack_fraction", "jacobi_drift",
                                      "num_steps", "num_rejected_steps", "status")}), 0.5))
    with pytest.raises(ValueError, match=r"collapse_threshold=0.5 is below the 0.95 at which an early exit ended \d+ run"):
        lj.reclassify(ds, 0.5)
    with pytest.raises(ValueError, match="early_exit ends runs of the batched loop"):
        lj.simulate(lj.FormationParams(), 1, 0.0, -1.0, orbits=0.1, early_exit=True)


def test_an_adaptive_map_refuses_another_threshold(refined_map):
    with pytest.raises(ValueError, match="adaptive map was refined on the classes of its own threshold 0.95"):
        lj.reclassify(refined_map, 0.9)
    np.testing.assert_array_equal(lj.reclassify(refined_map, 0.95).values, refined_map.motion.values)


@pytest.mark.slow  # 9 s; the adaptive map runs in the default set above, and a store's resumption in test_storage
def test_an_adaptive_store_resumes_to_the_uninterrupted_one(tmp_path):
    """Stopped after its third batch (an exception in ``on_chunk``), the rerun reads the three
    batches it has and computes the others: the store equals the uninterrupted one, cell for
    cell; a finished store is not computed again."""
    xr = pytest.importorskip("xarray")
    from ltsf_jax.storage.executors import sweep_to_store

    p = lj.FormationParams()
    kw = dict(orbits=0.5, chunk_size=96, progress=False, refine=True)
    ref, rep = sweep_to_store(p, 1, TH, OM, tmp_path / "ref.zarr", **kw)
    assert rep.total_chunks == len(rep.computed) > 3 and np.all(ref.done.values == 1)

    class Stop(Exception):
        pass

    seen = []

    def stop(b):
        seen.append(b)
        if len(seen) == 3:
            raise Stop

    with pytest.raises(Stop):
        sweep_to_store(p, 1, TH, OM, tmp_path / "cut.zarr", on_chunk=stop, **kw)
    ds, rep2 = sweep_to_store(p, 1, TH, OM, tmp_path / "cut.zarr", **kw)
    assert rep2.skipped == (0, 1, 2) and len(rep2.computed) == rep.total_chunks - 3
    xr.testing.assert_identical(ds.load(), ref.load())
    again = sweep_to_store(p, 1, TH, OM, tmp_path / "cut.zarr", **kw)[1]
    assert again.computed == () and again.workers == 0
    with pytest.raises(ValueError, match="refine needs a theta0 x omega_ratio grid without parameter axes"):
        sweep_to_store(p, 1, TH, OM, tmp_path / "ax.zarr", param_axes={"EA": [1e6, 2e6]}, **kw)


@pytest.mark.slow  # a Ray cluster's start
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_an_adaptive_store_on_ray_equals_the_serial_one(tmp_path):
    pytest.importorskip("ray")
    import xarray as xr

    from ltsf_jax.storage.executors import sweep_to_store

    p = lj.FormationParams()
    kw = dict(orbits=0.5, chunk_size=64, progress=False, refine=True)
    ref, _ = sweep_to_store(p, 1, TH, OM, tmp_path / "ref.zarr", **kw)
    ds, rep = sweep_to_store(p, 1, TH, OM, tmp_path / "ray.zarr", executor="ray", workers=2, **kw)
    assert rep.executor == "ray" and len(set(rep.chunk_workers)) == 2
    xr.testing.assert_identical(ds.load(), ref.load())
