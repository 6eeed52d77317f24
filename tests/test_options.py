"""`RunOptions`: one validated record of run settings, honoured by every entry point."""

import dataclasses

import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.core.resources import RESULT_BYTES_PER_RUN
from ltsf_jax.analyses import critical, sensitivity, taut
from ltsf_jax.interface import cli

ORBITS = 0.2


def test_keywords_override_options_and_unknown_ones_are_named():
    base = lj.RunOptions(mother="held", rtol=1e-9)
    assert base.replace(rtol=1e-7) == lj.RunOptions(mother="held", rtol=1e-7)
    assert base.with_defaults(rtol=1e-3, atol=1e-4) == lj.RunOptions(mother="held", rtol=1e-9, atol=1e-4)
    with pytest.raises(ValueError, match="unknown run setting.*'rtoll'.*rtol"):
        lj.simulate(lj.FormationParams(), 1, 0.0, -1.0, rtoll=1e-9)
    with pytest.raises(ValueError, match="options must be a RunOptions"):
        lj.sweep(lj.FormationParams(), 1, [0.0], [1.0], {"rtol": 1e-9})


@pytest.mark.parametrize("change, match", [
    (dict(orbits=0.0), "orbits"), (dict(mother="loose"), "mother"), (dict(control="pid"), "control"),
    (dict(gains=(1.0,)), "gains"), (dict(gains=(1.0, -2.0)), "gains kd"), (dict(smoothing=-1e-6), "smoothing"),
    (dict(model="half"), "model"), (dict(model="reduced", mother="free"), "reduced"), (dict(solver="rk4"), "solver"),
    (dict(rtol=0.0), "rtol"), (dict(atol=float("nan")), "atol"), (dict(max_steps=0), "max_steps"),
    (dict(steps_per_orbit=1.5), "steps_per_orbit"), (dict(prestretch="yes"), "prestretch"), (dict(rtol="1e-8"), "rtol"),
])
def test_bad_settings_are_refused_at_construction(change, match):
    with pytest.raises(ValueError, match=match):
        lj.RunOptions(**change)


def test_a_diffrax_solver_is_taken_by_name():
    import diffrax

    assert lj.RunOptions(solver=diffrax.Dopri8()).solver == "dopri8"
    other = lj.RunOptions(solver=diffrax.Heun())
    assert isinstance(lj.simulate(lj.FormationParams(), 1, 0.0, -1.0, other, orbits=ORBITS).options.solver, diffrax.Heun)
    with pytest.raises(ValueError, match="batched loop takes its solver by name"):
        lj.diagnose(lj.FormationParams(), 1, 0.0, -1.0, other, orbits=ORBITS)
    with pytest.raises(ValueError, match="fixed-step splitting of the batched loop"):
        lj.simulate(lj.FormationParams(), 1, 0.0, -1.0, solver="blanes_moan4", orbits=ORBITS)


def test_one_options_object_serves_the_sweep_and_the_one_run(params):
    """The same options through `sweep` and `diagnose` give the same classes, and the
    dataset records the settings actually used (defaults of the batched loop resolved)."""
    opts = lj.RunOptions(orbits=ORBITS, mother="free", rtol=1e-9, prestretch=True)
    ds = lj.sweep(params, 2, [0.0, 0.4], [-1.0], opts, progress=False)
    assert (ds.attrs["mother"], ds.attrs["rtol"], ds.attrs["atol"], ds.attrs["prestretch"]) == ("free", 1e-9, 1e-9, 1)
    assert ds.attrs["max_steps"] == (16384 + 4096) * 2  # one orbit's budget, doubled for rtol 1e-9 ((1e-8/1e-9)^(1/5) -> 2)
    for k, th in enumerate([0.0, 0.4]):
        d = lj.diagnose(params, 2, th, -1.0, opts)
        assert int(lj.classify(d)) == int(ds["motion"][k, 0])
        assert float(d.min_distance_01) == pytest.approx(float(ds["min_distance_01"][k, 0]), rel=1e-9)


def test_critical_values_run_with_the_given_options(params, monkeypatch):
    """Every class run of the bisection gets the caller's mother, tolerances and solver,
    and every classification the caller's collapse threshold."""
    seen, thresholds = [], []
    real_run, real_classify = critical.run_points, critical.classify
    monkeypatch.setattr(critical, "run_points", lambda *a, **k: seen.append(a[0].options) or real_run(*a, **k))
    monkeypatch.setattr(critical, "classify", lambda d, t: thresholds.append(t) or real_classify(d, t))
    opts = lj.RunOptions(orbits=ORBITS, mother="held", rtol=1e-7, atol=1e-8, solver="dopri5")
    critical.critical_values(params, 1, opts, lo=0.5, hi=3.0, step=1.25, scan_step=0.5, margin=0.5, points=3, tol=1.0,
                             collapse_threshold=0.9)
    assert seen and all((o.mother, o.rtol, o.atol, o.orbits, o.solver) == ("held", 1e-7, 1e-8, ORBITS, "dopri5") for o in seen)
    assert thresholds and set(thresholds) == {0.9}


def test_the_gradient_methods_run_with_the_given_options(params, monkeypatch):
    """The indicator solves of the sensitivities use the caller's mother and a tenth of the
    caller's tolerances."""
    seen = []
    real = sensitivity.indicator_jvp
    monkeypatch.setattr(sensitivity, "indicator_jvp", lambda model, *a: seen.append((model.mother_held, a[-1])) or real(model, *a))
    search = critical.BoundarySearch("pendulum", critical.TAUT_BOUNDARY, 1.0, (0.9, 1.1), False, float("nan"), 1, "gradient",
                                     True, "residual", 0.0, 0)
    sensitivity.critical_sensitivities(params, 1, search, lj.RunOptions(orbits=ORBITS, mother="held", rtol=1e-7),
                                       indicator=lj.IndicatorSettings(n_save=41))
    assert len(seen) == 3 and all(held and s.rtol == pytest.approx(1e-8) and s.atol == pytest.approx(1e-10) for held, s in seen)
    default = lj.IndicatorSettings().for_run(None)
    assert (default.rtol, default.atol, default.n_save) == (1e-9, 1e-10, 4001)


def test_ltsf_table_passes_its_flags_to_every_column(monkeypatch, capsys):
    """`ltsf table --mother held --rtol ... --solver ... --threshold ...`: the paper-start
    bisection, the gradient and the pre-stretched bisection all receive those settings."""
    seen = []
    search = critical.BoundarySearch("pendulum", critical.CLASS_BOUNDARY, 1.0, (0.99, 1.01), False, float("nan"), 1, "bisection",
                                     True, "width", 0.01, 10)
    result = critical.CriticalResult(2, 0.0, -1, search, dataclasses.replace(search, boundary="spinning"), 10)

    def record(run, search):
        seen.append((run.options, search.collapse_threshold))
        return result

    monkeypatch.setattr(taut, "class_search", record)
    monkeypatch.setattr(taut, "taut_search", record)
    assert cli.main(["table", "--situation", "2", "--mother", "held", "--rtol", "1e-7", "--atol", "1e-8", "--orbits", "3",
                     "--solver", "dopri5", "--threshold", "0.9"]) == 0
    assert len(seen) == 6  # 3 columns x 2 signs
    assert all((o.mother, o.rtol, o.atol, o.orbits, o.solver, t) == ("held", 1e-7, 1e-8, 3.0, "dopri5", 0.9) for o, t in seen), seen
    out = capsys.readouterr().out
    assert "published" not in out  # (situation 2 has no published line)
    assert "1.0000" in out and "class boundary" in out


def test_sweep_dataset_and_store_share_one_schema(params, tmp_path):
    """Every `Diagnostics` field is a variable of the schema, and nothing else but ``motion`` and
    ``computed`` (an adaptive map's filled cells)."""
    import dataclasses

    from ltsf_jax.analyses import schema

    fields = {f.name for f in dataclasses.fields(lj.Diagnostics)}
    assert set(schema.VARIABLES) == fields | {"motion", "computed"}
    assert schema.bytes_per_run() == RESULT_BYTES_PER_RUN  # the command line's estimate before JAX loads
    ds = lj.sweep(params, 1, [0.0], [1.0], orbits=0.01, progress=False)
    assert set(ds.data_vars) == set(schema.VARIABLES)
    assert np.all(ds["final_time"].values > 0)
