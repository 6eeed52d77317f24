"""Resumable chunked sweep stores: layout, resume, refusal, parameter axes, CLI.

Every solve here uses situation 1, 4 lanes per chunk and a horizon <= 1 orbit, so the
whole file shares one compiled chunk function (and with `sweep`, which has the same
batch shape).
"""

import math
import warnings

import numpy as np
import pytest
import xarray as xr
import zarr

import ltsf_jax as lj
from ltsf_jax.interface.cli import main
from ltsf_jax.storage.executors import sweep_to_store
from ltsf_jax.storage.spec import SweepSpec
from ltsf_jax.storage.store import ChunkStore, open_store, store_progress

ORBITS = 0.5
TH = np.linspace(-1.0, 1.0, 4)
OM = np.linspace(-3.0, 3.0, 6)
KW = dict(orbits=ORBITS, chunk_size=4, progress=False)


def _data(ds):
    return ds.drop_vars("done").load()


def test_layout_covers_grid_once(params):
    """Chunks tile the full grid exactly once; lanes follow the sweep's C order."""
    spec = SweepSpec.make(params, 1, TH, OM, param_axes={"EA": [1e6, 2e6, 3e6]}, chunk_size=4, orbits=ORBITS)
    assert spec.dims == ("axial_stiffness_N", "theta0", "omega_ratio")
    assert spec.shape == (3, 4, 6) and spec.tile == (1, 4) and spec.chunk_grid == (3, 4, 2) and spec.batch == 4
    hits = np.zeros(spec.shape, dtype=int)
    for k in range(spec.n_chunks):
        region = spec.chunk_region(k)
        hits[region] += 1
        t, w, rho, kappa, shape = spec.chunk_lanes(k)
        assert t.size == math.prod(shape) <= spec.batch
        T, W = np.meshgrid(TH[region[1]], OM[region[2]], indexing="ij")
        np.testing.assert_array_equal(t, T.ravel())
        np.testing.assert_array_equal(w, W.ravel())
        p = lj.FormationParams(axial_stiffness_N=[1e6, 2e6, 3e6][region[0].start])
        assert np.all(rho == p.rho) and np.all(kappa == p.kappa)
    assert np.all(hits == 1)
    paired = SweepSpec.make(params, 1, TH, TH, paired=True, chunk_size=3)
    assert paired.dims == ("point",) and paired.tile == (3,) and paired.n_chunks == 2
    big = SweepSpec.make(params, 1, TH, OM, chunk_size=13)
    assert big.tile == (2, 6) and big.n_chunks == 2  # whole rows when they fit


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(param_axes={"stiffness": [1.0]}), "unknown parameter axis"),
        (dict(param_axes={"EA": [1e6, -1.0]}), "axial_stiffness_N"),
        (dict(param_axes={"EA": [1e6, 1e6]}), "repeated"),
        (dict(param_axes={"EA": [1e6], "axial_stiffness_N": [2e6]}), "twice"),
        (dict(chunk_size=0), "chunk_size"),
        (dict(chunk_size=2.5), "chunk_size"),
        (dict(collapse_threshold=1.5), "collapse_threshold"),
        (dict(mother="loose"), "mother"),
        (dict(orbits=-1.0), "orbits"),
    ],
)
def test_spec_rejects_bad_input(params, kwargs, match):
    with pytest.raises(ValueError, match=match):
        SweepSpec.make(params, 1, TH, OM, **kwargs)


def test_store_equals_sweep_and_resumes(params, tmp_path):
    """The store holds exactly `sweep`'s values; a rerun computes only missing chunks."""
    path = tmp_path / "map.zarr"
    ds, rep = sweep_to_store(params, 1, TH, OM, path, **KW)
    assert rep.total_chunks == 8 and rep.computed == tuple(range(8)) and rep.skipped == ()
    ref = lj.sweep(params, 1, TH, OM, **KW)
    xr.testing.assert_identical(_data(ds), ref)  # bitwise, every variable, coordinate and attribute
    assert ds.attrs["orbits"] == ORBITS and ds["done"].attrs["chunk_tile"] == [1, 4] and ds.attrs["situation"] == 1
    assert store_progress(path) == (8, 8)
    with warnings.catch_warnings():  # its metadata is consolidated: xarray's own reader opens it without a word
        warnings.simplefilter("error")
        xr.testing.assert_identical(xr.open_zarr(path).load().drop_vars("done"), ref)
    # rerun: nothing to do
    _, rep = sweep_to_store(params, 1, TH, OM, path, **KW)
    assert rep.computed == () and rep.skipped == tuple(range(8))
    # lose three chunks (flag and data), as after a crash: exactly those are recomputed
    g = zarr.open_group(str(path), mode="r+")
    spec = SweepSpec.make(params, 1, TH, OM, orbits=ORBITS, chunk_size=4)
    for k in (1, 4, 6):
        g["done"][spec.chunk_index(k)] = 0
        g["min_distance_01"][spec.chunk_region(k)] = np.nan
        g["motion"][spec.chunk_region(k)] = -1
    partial = open_store(path).load()
    assert int((partial["motion"] == -1).sum()) == 10  # 4 + 4 + 2 (an edge chunk)
    seen = []
    ds, rep = sweep_to_store(params, 1, TH, OM, path, on_chunk=seen.append, **KW)
    assert rep.computed == (1, 4, 6) and seen == [1, 4, 6] and len(rep.skipped) == 5
    xr.testing.assert_equal(_data(ds), ref)


def test_torn_done_flag_counts_as_missing(params, tmp_path):
    path = tmp_path / "map.zarr"
    spec = SweepSpec.make(params, 1, TH, OM, orbits=ORBITS, chunk_size=4)
    store = ChunkStore.open(path, spec)
    done = zarr.open_group(str(path), mode="r+")["done"]
    done[spec.chunk_index(2)] = 1
    done[spec.chunk_index(5)] = 1
    (path / "done" / "c" / "2" / "1").write_bytes(b"\x28\xb5")  # chunk 5's flag, cut short
    assert store.pending() == [0, 1, 3, 4, 5, 6, 7]


def test_refuses_other_settings(params, tmp_path):
    """A store is only resumed with the settings it was written with."""
    path = tmp_path / "map.zarr"
    ChunkStore.open(path, SweepSpec.make(params, 1, TH, OM, orbits=ORBITS, chunk_size=4))
    cases = [
        (dict(orbits=1.0), "orbits = 0.5 in the store, 1.0 in this run"),
        (dict(rtol=1e-9), "rtol"),
        (dict(chunk_size=6), "chunk_size = 4 in the store, 6 in this run"),
        (dict(collapse_threshold=0.9), "collapse_threshold"),
        (dict(mother="held"), "mother"),
        (dict(solver="blanes_moan4"), "solver = 'tsit5' in the store, 'blanes_moan4' in this run"),
        (dict(params=lj.FormationParams(mass_kg=10e3)), "param_mass_kg"),
        (dict(omega_ratio=OM + 0.1), "omega_ratio grid"),
        (dict(param_axes={"m": [1e4, 2e4]}), "param_axes"),
    ]
    for change, match in cases:
        kw = dict(params=params, situation=1, theta0=TH, omega_ratio=OM, orbits=ORBITS, chunk_size=4) | change
        with pytest.raises(ValueError, match=match):
            sweep_to_store(kw.pop("params"), kw.pop("situation"), kw.pop("theta0"), kw.pop("omega_ratio"), path, progress=False, **kw)
    other = tmp_path / "other.zarr"
    xr.Dataset({"x": ("a", np.zeros(3))}).to_zarr(other, consolidated=False)
    with pytest.raises(ValueError, match="not an ltsf sweep store"):
        sweep_to_store(params, 1, TH, OM, other, **KW)
    with pytest.raises(ValueError, match="no sweep store"):
        open_store(tmp_path / "absent.zarr")
    import zarr

    zarr.open_group(str(path), mode="r+")["done"].attrs["ltsf_store_format"] = 1  # as written before num_rejected_steps
    with pytest.raises(ValueError, match="format 1; this version writes format 8"):
        sweep_to_store(params, 1, TH, OM, path, **KW)


def test_parameter_axes_equal_separate_sweeps(params, tmp_path):
    """Each (EA, L0) slice equals a plain sweep with those parameters, bit for bit."""
    th, om = np.array([0.0, 0.3, -0.6, 0.9]), np.array([-1.0, 2.5, -2.0, 0.5])
    axes = {"EA": [2e6, 4e6], "L0": [10e3, 5e3]}
    ds, rep = sweep_to_store(params, 1, th, om, tmp_path / "p.zarr", paired=True, param_axes=axes, **KW)
    assert rep.total_chunks == 4 and ds["motion"].dims == ("axial_stiffness_N", "rest_length_m", "point")
    assert "param_axial_stiffness_N" not in ds.attrs and ds.attrs["param_axes"] == ["axial_stiffness_N", "rest_length_m"]
    for ea in axes["EA"]:
        for l0 in axes["L0"]:
            p = lj.FormationParams(axial_stiffness_N=ea, rest_length_m=l0)
            ref = lj.sweep(p, 1, th, om, paired=True, **KW)
            got = _data(ds).sel(axial_stiffness_N=ea, rest_length_m=l0, drop=True)
            xr.testing.assert_equal(got, ref)


def test_cli_domain_store_resumes(tmp_path, capsys):
    store = str(tmp_path / "cli.zarr")
    argv = ["domain", "--theta0=-1:1:4", "--omega=-3:3:6", "--orbits", str(ORBITS), "--chunk-size", "4", "--quiet", "--store", store]
    assert main(argv) == 0
    assert "8 chunk(s) computed, 0 skipped" in capsys.readouterr().out
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "nothing to compute, all 8 of 8 chunk(s) skipped" in out and "24 runs" in out
    assert main(argv[:-2] + ["--executor", "ray"]) == 2
    assert "need --store" in capsys.readouterr().err
    assert main(argv[:3] + ["--orbits", "1"] + argv[5:]) == 2
    assert "--orbits 0.5 (this run: 1.0)" in capsys.readouterr().err
    split = str(tmp_path / "split.zarr")  # the splitting solver through the CLI into a store
    assert main(argv[:-1] + [split, "--solver", "blanes_moan4", "--steps-per-orbit", "512"]) == 0
    ds = open_store(split)
    assert ds.attrs["solver"] == "blanes_moan4" and ds.attrs["steps_per_orbit"] == 512
    assert np.all(ds["num_steps"].values == 256)  # 512 per orbit over ORBITS = 0.5


def test_cli_solver_choices_are_the_loops():
    from ltsf_jax.interface.flags import SOLVER_CHOICES
    from ltsf_jax.solvers.options import SOLVERS

    assert SOLVER_CHOICES == SOLVERS


def test_a_new_store_is_cut_into_about_ten_chunks(params, tmp_path):
    """So that Ctrl-C keeps most of a map: a tenth of the runs per chunk, 64 to 2048."""
    from ltsf_jax.storage.spec import default_store_chunk

    assert [default_store_chunk(n) for n in (100, 1600, 10**6)] == [64, 160, 2048]
    _, rep = sweep_to_store(params, 1, np.linspace(-1, 1, 8), np.linspace(-2, 2, 10), tmp_path / "s.zarr", orbits=0.01,
                            progress=False)
    assert (rep.lanes_per_chunk, rep.total_chunks) == (60, 2)  # 64 runs: 6 rows of 10
