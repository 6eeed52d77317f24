"""Sweeps, classes and critical values against independent expectations."""

import math
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import ltsf_jax as lj
from ltsf_jax.analyses.classify import Motion

ORBITS = 3.0


def test_batch_equals_loop_and_chunking(params):
    """Classes of the batched sweep equal per-point runs; chunking changes no bit.

    The batched and the unbatched programs are compiled separately, so they differ in the
    last bits (fused multiply-adds); the free mother's slack bounces amplify that
    (docs/model.md §6, the slack/taut kink): measured 3e-5 in ``min d01/L0`` on the pendulum lane, 0.13 on the
    irregular (collapsing) one. So: classes equal, regular lanes to 1e-3, chunk sizes
    bitwise.
    """
    th = np.array([0.0, 0.4, -0.9])
    om = np.array([-1.0, 2.5, -4.0])
    a = lj.sweep(params, 1, th, om, paired=True, orbits=ORBITS, chunk_size=2, progress=False)
    b = lj.sweep(params, 1, th, om, paired=True, orbits=ORBITS, chunk_size=3, progress=False)
    xr.testing.assert_identical(a, b)
    assert [Motion(int(c)) for c in a["motion"]] == [Motion.PENDULUM, Motion.IRREGULAR, Motion.SPINNING]
    for k in range(3):
        d = lj.diagnose(params, 1, th[k], om[k], orbits=ORBITS)
        assert int(lj.classify(d)) == int(a["motion"][k])
        if k != 1:
            assert float(d.min_distance_01) == pytest.approx(float(a["min_distance_01"][k]), rel=1e-3)
            assert float(d.total_rotation) == pytest.approx(float(a["total_rotation"][k]), rel=1e-3)


@pytest.mark.slow  # 7 s; the batch against the loop and its chunking run in the default set
def test_classes_independent_of_observation_density(params):
    """Classes from the in-solve diagnostics equal those from a saved, dense trajectory."""
    for theta0, w, expected in [(0.0, -1.0, Motion.PENDULUM), (0.0, -2.5, Motion.SPINNING), (0.0, 2.0, Motion.IRREGULAR)]:
        d = lj.diagnose(params, 1, theta0, w, orbits=ORBITS)
        assert Motion(int(lj.classify(d))) == expected
        tr = lj.simulate(params, 1, theta0, w, orbits=ORBITS, n_save=1201)
        alpha = np.asarray(tr.angle_rad)
        dist = np.asarray(tr.tether_distances_m) / params.rest_length_m
        spin = np.asarray(tr.spin_ratio)
        taut = dist.min() >= 0.95
        pendulum = taut and np.abs(alpha).max() < math.pi / 2
        spinning = taut and np.all(np.sign(spin) == np.sign(spin[1])) and abs(alpha[-1] - alpha[0]) > 2 * math.pi
        from_samples = Motion.PENDULUM if pendulum else Motion.SPINNING if spinning else Motion.IRREGULAR
        assert from_samples == expected


def test_published_situation1_classes(params):
    """docs/model.md §7: theta0 = 0, omega0 < 0: pendulum below 1.33, spinning above 1.83, irregular between.

    Classes are sampled away from the boundaries (±0.1) at the 10-orbit horizon.
    """
    ds = lj.sweep(params, 1, [0.0] * 4, [-0.6, -1.2, -1.6, -2.0], paired=True, progress=False)
    assert [Motion(int(c)) for c in ds["motion"]] == [Motion.PENDULUM, Motion.PENDULUM, Motion.IRREGULAR, Motion.SPINNING]


def test_failed_lane_keeps_the_others(params):
    """Situation 3 with a slack-collapsing lane (few steps) and a spinning lane (many)."""
    kw = dict(paired=True, orbits=1.0, progress=False)
    ref = lj.sweep(params, 3, [0.0, 0.0], [-0.5, -3.0], **kw)
    assert int(ref["num_steps"][0]) < 1000 < int(ref["num_steps"][1])
    ds = lj.sweep(params, 3, [0.0, 0.0], [-0.5, -3.0], max_steps=1000, **kw)
    assert int(ds["motion"][1]) == Motion.FAILED and int(ds["status"][1]) == 1
    assert int(ds["motion"][0]) == int(ref["motion"][0]) != Motion.FAILED
    assert float(ds["min_distance_01"][0]) == float(ref["min_distance_01"][0])


@pytest.mark.parametrize("situation", [2, 3])
def test_mirror_symmetry(params, situation):
    """Situations 2 and 3: class(theta0, omega0) = class(-theta0, -omega0) exactly (docs/model.md §7)."""
    th = np.array([-1.2, -0.5, 0.0, 0.5, 1.2])
    om = np.array([-5.0, -2.5, -1.0, 0.0, 1.0, 2.5, 5.0])
    ds = lj.sweep(params, situation, th, om, orbits=ORBITS, chunk_size=35, progress=False)
    m = np.asarray(ds["motion"])
    np.testing.assert_array_equal(m, m[::-1, ::-1])
    assert len(np.unique(m)) >= 2  # the map is not trivially uniform


def test_situation1_coriolis_asymmetry(params):
    """Situation 1: omega0 < 0 turns with the orbit; at |omega0/Omega| = 2 it spins, at +2 it does not."""
    ds = lj.sweep(params, 1, [0.0, 0.0], [-2.0, 2.0], paired=True, orbits=ORBITS, progress=False)
    assert int(ds["motion"][0]) == Motion.SPINNING
    assert int(ds["motion"][1]) != Motion.SPINNING


def test_dataset_labels_and_roundtrip(params, tmp_path):
    ds = lj.sweep(params, 2, [0.0, 0.3], [-1.0, 1.0, 3.0], orbits=1.0, progress=False)
    assert ds["motion"].dims == ("theta0", "omega_ratio")
    assert ds["motion"].attrs["flag_meanings"].split() == ["pendulum_like", "spinning", "irregular", "failed"]
    assert ds.attrs["situation"] == 2 and ds.attrs["mother"] == "held"
    ds.to_zarr(tmp_path / "m.zarr", consolidated=False)
    back = xr.open_zarr(tmp_path / "m.zarr", consolidated=False).load()
    xr.testing.assert_identical(ds, back)


@pytest.mark.parametrize(
    "theta0, omega, match",
    [([], [1.0], "theta0 must be a non-empty"), ([0.0], [np.nan], "omega_ratio must contain only finite"), ([1.6], [1.0], "theta0 must lie in the open interval")],
)
def test_invalid_grids(params, theta0, omega, match):
    with pytest.raises(ValueError, match=match):
        lj.sweep(params, 1, theta0, omega)


def test_invalid_requests(params):
    with pytest.raises(ValueError, match="situation"):
        lj.sweep(params, 5, [0.0], [1.0])
    with pytest.raises(ValueError, match="orbits"):
        lj.sweep(params, 1, [0.0], [1.0], orbits=0.0)
    with pytest.raises(ValueError, match="collapse_threshold"):
        lj.sweep(params, 1, [0.0], [1.0], orbits=0.1, collapse_threshold=1.5)
    with pytest.raises(ValueError, match="paired"):
        lj.sweep(params, 1, [0.0, 0.1], [1.0], paired=True)


def test_cli_errors_without_traceback():
    r = subprocess.run([sys.executable, "-m", "ltsf_jax", "domain", "--theta0", "0:2:3"], capture_output=True, text=True)
    assert r.returncode == 2
    assert "theta0 must lie in the open interval" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "ltsf_jax", "domain", "--omega", "1:2"], capture_output=True, text=True)
    assert r.returncode == 2 and "START:STOP:N" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow  # 8 s, a process of its own; the domain command writes its outputs in test_exploration and test_storage
def test_cli_domain_writes_store_and_plot(tmp_path):
    out, png = tmp_path / "d.zarr", tmp_path / "d.png"
    r = subprocess.run(
        [sys.executable, "-m", "ltsf_jax", "domain", "--situation", "3", "--theta0", "-0.5:0.5:2", "--omega", "-3:3:2",
         "--orbits", "0.5", "--out", str(out), "--plot", str(png), "--quiet"],
        capture_output=True, text=True,
    )
    assert r.returncode == 0, r.stderr
    assert png.stat().st_size > 10_000
    assert xr.open_zarr(out)["motion"].shape == (2, 2)


# 11 s each; the held-pair layout runs against simulate in the default set (test_reel's loop with a reel)
@pytest.mark.parametrize("situation", [pytest.param(2, marks=pytest.mark.slow), pytest.param(3, marks=pytest.mark.slow)])
def test_held_mother_pair_reduction_equals_full(params, situation):
    """Mother held, ideal constraint: two 4-state problems give the 18-state classes and diagnostics.

    The minimum distance is taken over accepted step ends, whose times differ between the
    two layouts: with ~50 steps per tether oscillation of amplitude ~1e-3 L0 that sampling
    costs up to ~3e-5 L0 (measured), so distances are compared to 1e-4 L0 (1 m).
    """
    import jax.numpy as jnp

    from ltsf_jax.solvers.record import LoopSettings
    from ltsf_jax.physics.dynamics import make_model
    from ltsf_jax.physics.initial import Start
    from ltsf_jax.solvers.batch import run_chunk

    model = make_model(params.rho, params.kappa, situation)
    th, om = jnp.array([0.3, -0.8, 0.0, 1.0]), jnp.array([-1.0, 0.5, 3.0, -4.0])
    rho, kappa = jnp.full(4, params.rho), jnp.full(4, params.kappa)
    args = (model, th, om, rho, kappa, jnp.asarray(2 * math.pi * 1.0), Start())
    full = run_chunk(*args, LoopSettings(rtol=1e-10, atol=1e-11, reduce_held=False))
    pair = run_chunk(*args, LoopSettings(rtol=1e-10, atol=1e-11, reduce_held=True))
    np.testing.assert_array_equal(lj.classify(full), lj.classify(pair))
    taut = np.asarray(full.min_distance_01) > 0.95
    np.testing.assert_allclose(np.asarray(pair.min_distance_01)[taut], np.asarray(full.min_distance_01)[taut], atol=1e-4)
    np.testing.assert_allclose(pair.total_rotation, full.total_rotation, rtol=1e-5, atol=1e-6)


# 14 s each; the in-plane layout (situation 1, free mother) runs against DOP853 in the default set (test_simulate)
@pytest.mark.parametrize("situation, mother", [pytest.param(1, "free", marks=pytest.mark.slow),
                                               pytest.param(2, "free", marks=pytest.mark.slow),
                                               pytest.param(3, "held", marks=pytest.mark.slow)])
def test_in_plane_reduction_equals_full(params, situation, mother):
    """The 12 in-plane components give the 18-state loop's steps and diagnostics.

    Exact in situation 1 and under the ideal constraint, with the error norm over the full
    state's count: the same accepted steps (allowed 2 apart: rounding near a rejection
    threshold) and diagnostics to round-off on smooth (pre-stretched, taut) one-orbit
    runs (situation 3: held mother, spinning starts; it has no pendulum domain, and a free
    mother collapses its tethers within an orbit). With a finite-gain control the out-of-plane motion is not exactly zero, and
    the loop keeps all 18 components.
    """
    import jax.numpy as jnp

    from ltsf_jax.solvers.record import LoopSettings
    from ltsf_jax.physics.dynamics import make_model
    from ltsf_jax.physics.initial import Start
    from ltsf_jax.solvers.batch import run_chunk

    model = make_model(params.rho, params.kappa, situation, mother=mother)
    th = jnp.array([0.3, -0.8, 0.0])
    om = jnp.array([-3.0, 3.5, -4.0]) if situation == 3 else jnp.array([-0.5, 0.7, 0.2])  # 3: no pendulum domain
    args = (model, th, om, jnp.full(3, params.rho), jnp.full(3, params.kappa), jnp.asarray(2 * math.pi), Start(prestretch=True))
    full = run_chunk(*args, LoopSettings(reduce_held=False, reduce_plane=False))
    plane = run_chunk(*args, LoopSettings(reduce_held=False, reduce_plane=True))
    assert np.all(np.asarray(full.status) == 0) and np.all(np.asarray(full.min_distance_01) > 1.0)
    assert np.max(np.abs(np.asarray(full.num_steps) - np.asarray(plane.num_steps))) <= 2
    for name in ("min_distance_01", "min_distance_02", "total_rotation", "max_abs_angle"):
        np.testing.assert_allclose(getattr(plane, name), getattr(full, name), rtol=0, atol=1e-9, err_msg=name)
    # the drift is the integrator's error (1e-11 to 5e-10 here); the layouts' round-off moves it by up to
    # 0.5 % (situation 2, 2026-12-16; 0.1 % before a round-off change of the gravity)
    np.testing.assert_allclose(plane.jacobi_drift, full.jacobi_drift, rtol=2e-2, atol=1e-14)
    y0 = lj.initial_full(model, 0.3, -0.5, True)
    assert len(LoopSettings(reduce_held=False).layout(model, stacked=False).state(y0)) == 12
    pd = make_model(params.rho, params.kappa, situation, mother=mother, control="pd")
    expected = 12 if situation == 1 else 18  # situation 1 has no suppressed axis
    assert len(LoopSettings(reduce_held=False).layout(pd, stacked=False).state(y0)) == expected


@pytest.mark.parametrize("situation, mother", [(1, "free"), (1, "held"), (2, "free"), (3, "held")])
@pytest.mark.parametrize("stacked", [False, True])
def test_loop_layouts_give_back_the_full_state(params, situation, mother, stacked):
    """Each loop layout (18 components, 12 in-plane, 2 x 4 held pair) maps an in-plane
    full state and back exactly: the final state of `Diagnostics` is the loop's own."""
    from ltsf_jax.solvers.record import LoopSettings
    from ltsf_jax.physics.dynamics import make_model

    model = make_model(params.rho, params.kappa, situation, mother=mother)
    y0 = np.asarray(lj.initial_full(model, 0.4, -1.3, True))
    for reduce in (False, True):
        system = LoopSettings(reduce_held=reduce, reduce_plane=reduce).layout(model, stacked)
        np.testing.assert_array_equal(system.full(system.state(y0)), y0)


def test_diagnostics_from_samples_rules():
    """The sampled-record path applies the same docs/model.md §7 rules (used by the testbed's camera record)."""
    from ltsf_jax.analyses.classify import diagnostics_from_samples

    t = np.linspace(0.0, 4 * math.pi, 201)
    taut = np.ones((201, 2))
    cases = [
        ((0.5 * np.sin(t), 0.5 * np.cos(t), taut), Motion.PENDULUM),
        ((-t, -np.ones(201), taut), Motion.SPINNING),
        ((-t, -np.ones(201), 0.9 * taut), Motion.IRREGULAR),  # collapsed
        ((2.0 * np.sin(t), 2.0 * np.cos(t), taut), Motion.IRREGULAR),  # over the top, not spinning
    ]
    for args, expected in cases:
        assert Motion(int(lj.classify(diagnostics_from_samples(*args)))) == expected
    d = diagnostics_from_samples(0.5 * np.sin(t), np.cos(t), taut)
    assert int(d.spin_sign_changes) == 4  # cos(t) on [0, 4 pi] changes sign at pi/2, 3pi/2, 5pi/2, 7pi/2


def test_spin_sign_changes_of_a_record_that_starts_at_rest():
    """Zero rates neither count as a sign nor separate two signs, and a record that starts
    at rest has no previous sign (hand-counted cases)."""
    from ltsf_jax.analyses.classify import spin_sign_changes

    cases = [([0, 1, 1, 1, 1, -1, -1], 1), ([0, 0, -1, 1, 0, 1, -1], 2), ([1, 0, 0, 1], 0), ([0, 0, 0], 0), ([-1, 0, 1], 1)]
    for rate, expected in cases:
        assert int(spin_sign_changes(np.asarray(rate, dtype=float))) == expected, rate


@pytest.mark.slow  # 21 s; the batch against the loop and its chunking run in the default set
def test_queue_runs_every_point_as_the_one_sample_loop(params):
    """`run_queue` (lanes refilled from a queue) against ``vmap(run_diagnostics)``.

    Smooth runs (situation 2, pre-stretched, small spin, per-run stiffness) so that the two
    compiled programs' round-off stays at round-off: the same accepted steps and
    diagnostics to 1e-9. Fewer lanes than runs, a lane count that does not divide them,
    and one lane; a run whose step budget is too small fails alone.
    """
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from ltsf_jax.solvers.diagnostics import SolveStatus
    from ltsf_jax.solvers.loop import run_diagnostics, run_queue
    from ltsf_jax.solvers.record import LoopSettings
    from ltsf_jax.physics.dynamics import make_model
    from ltsf_jax.physics.initial import initial_full

    n = 11
    rng = np.random.default_rng(3)
    th, om = rng.uniform(-0.8, 0.8, n), rng.uniform(-0.8, 0.8, n)
    th[4], om[4] = 0.0, 1.6  # a longer run in the middle of the queue
    kappa = params.kappa * rng.uniform(0.5, 1.5, n)
    rho = np.full(n, params.rho)
    model = make_model(params.rho, params.kappa, 2)
    lane = lambda r, k: eqx.tree_at(lambda m: (m.rho, m.kappa), model, (r, k))
    y0 = jax.vmap(lambda t, w, r, k: initial_full(lane(r, k), t, w, True))(th, om, rho, kappa)
    tau1 = jnp.asarray(2 * math.pi * 0.5)
    settings = LoopSettings(max_steps=20000)
    ref = jax.jit(jax.vmap(lambda y, r, k: run_diagnostics(lane(r, k), y, tau1, settings)))(y0, rho, kappa)
    assert np.all(np.asarray(ref.status) == SolveStatus.SUCCESSFUL)
    for lanes in (1, 4, n):  # (more lanes than runs run as n lanes)
        out = eqx.filter_jit(run_queue)(model, y0, jnp.asarray(rho), jnp.asarray(kappa), tau1, LoopSettings(max_steps=20000, lanes=lanes))
        np.testing.assert_array_equal(out.num_steps, ref.num_steps)
        np.testing.assert_array_equal(out.num_rejected_steps, ref.num_rejected_steps)
        np.testing.assert_array_equal(out.status, ref.status)
        np.testing.assert_array_equal(out.final_time, tau1)
        for f in ("min_distance_01", "min_distance_02", "max_abs_angle", "total_rotation", "jacobi_drift", "final_position", "final_velocity"):
            np.testing.assert_allclose(getattr(out, f), getattr(ref, f), rtol=1e-9, atol=1e-12, err_msg=f"{f}, {lanes} lanes")
    # A budget between the shortest and the longest run: the long ones fail, the others finish.
    budget = LoopSettings(max_steps=int(np.median(np.asarray(ref.num_steps))), lanes=3)
    ref = jax.jit(jax.vmap(lambda y, r, k: run_diagnostics(lane(r, k), y, tau1, budget)))(y0, rho, kappa)
    out = eqx.filter_jit(run_queue)(model, y0, jnp.asarray(rho), jnp.asarray(kappa), tau1, budget)
    assert {int(s) for s in np.asarray(ref.status)} == {SolveStatus.SUCCESSFUL, SolveStatus.MAX_STEPS_REACHED}
    np.testing.assert_array_equal(out.status, ref.status)
    np.testing.assert_array_equal(out.num_steps, ref.num_steps)
    # a run stopped by the budget has tried exactly max_steps steps, accepted or not, and
    # keeps the state and time of its last accepted step
    stopped = np.asarray(out.status) == SolveStatus.MAX_STEPS_REACHED
    np.testing.assert_array_equal((out.num_steps + out.num_rejected_steps)[stopped], budget.max_steps)
    np.testing.assert_array_equal(out.final_time[~stopped], tau1)
    assert np.all(np.asarray(out.final_time)[stopped] < float(tau1)) and np.all(np.isfinite(np.asarray(out.final_position)))
    for f in ("final_position", "final_velocity"):
        np.testing.assert_allclose(getattr(out, f)[~stopped], getattr(ref, f)[~stopped], rtol=1e-9, atol=1e-12, err_msg=f)
    # where a run stops mid-way, the two programs' round-off in the error norm has moved the
    # controller's steps: the same step count ends 1.5e-8 apart in time (measured)
    np.testing.assert_allclose(out.final_time[stopped], ref.final_time[stopped], rtol=1e-6)


SPLIT = dict(solver="blanes_moan4")


@pytest.mark.parametrize(
    "situation, mother", [(1, "free"), (1, "held"), pytest.param(2, "held", marks=pytest.mark.slow)]  # 2-held: 5 s
)
def test_splitting_run_matches_a_tight_reference(params, situation, mother):
    """A taut (pre-stretched) run of one orbit with the fixed-step splitting against the
    adaptive loop at rtol 1e-11: the final angle within 1e-7 (measured 1.2e-9 at most),
    the extremes within 1e-5 (they are taken over the step points, ~10x fewer here, of
    a motion with a fast tether oscillation: measured 1.6e-6), exactly 1024 accepted steps and no rejected one, on the
    in-plane, held-pair and (situation 2) Coriolis-free layouts."""
    kw = dict(orbits=1.0, prestretch=True, mother=mother)
    ref = lj.diagnose(params, situation, 0.3, -0.5, rtol=1e-11, atol=1e-12, **kw)
    d = lj.diagnose(params, situation, 0.3, -0.5, **SPLIT, **kw)
    assert float(ref.slack_fraction) == 0.0
    for name, tol in (("total_rotation", 1e-7), ("angle_max", 1e-5), ("min_distance_01", 1e-5), ("min_distance_02", 1e-5)):
        assert abs(float(getattr(d, name)) - float(getattr(ref, name))) < tol, name
    assert (int(d.num_steps), int(d.num_rejected_steps), int(d.status)) == (1024, 0, 0)


@pytest.mark.slow  # 11 s; the splitting against a tight reference and its published classes run in the default set
def test_splitting_keeps_the_jacobi_integral_bounded(params):
    """Symplectic: the splitting's Jacobi-integral error does not grow with the horizon
    (2 -> 16 orbits: measured x1.001 at 256 steps per orbit), while the adaptive Tsit5 at
    rtol 1e-6, with 8x more steps per orbit, drifts (x31 measured)."""
    kw = dict(prestretch=True)
    split = [float(lj.diagnose(params, 1, 0.3, -0.5, orbits=n, steps_per_orbit=256, **SPLIT, **kw).jacobi_drift) for n in (2, 16)]
    tsit = [float(lj.diagnose(params, 1, 0.3, -0.5, orbits=n, rtol=1e-6, atol=1e-7, **kw).jacobi_drift) for n in (2, 16)]
    assert 0 < split[1] < 1.1 * split[0] < 1e-6
    assert tsit[1] > 5 * tsit[0]


def test_splitting_published_classes_and_batch(params):
    """docs/model.md §7's published situation-1 classes (as in `test_published_situation1_classes`)
    with the splitting; the batched sweep equals per-point runs on the regular lanes, to
    the 1e-3 of `test_batch_equals_loop_and_chunking` (round-off of two compiled programs
    that the slack bounces amplify: measured 9e-5)."""
    om = [-0.6, -1.2, -1.6, -2.0]
    ds = lj.sweep(params, 1, [0.0] * 4, om, paired=True, progress=False, **SPLIT)
    assert [Motion(int(c)) for c in ds["motion"]] == [Motion.PENDULUM, Motion.PENDULUM, Motion.IRREGULAR, Motion.SPINNING]
    assert ds.attrs["solver"] == "blanes_moan4" and ds.attrs["steps_per_orbit"] == 1024
    assert np.all(np.asarray(ds["num_steps"]) == 10240) and np.all(np.asarray(ds["num_rejected_steps"]) == 0)
    for k in (0, 3):
        d = lj.diagnose(params, 1, 0.0, om[k], **SPLIT)
        assert float(d.total_rotation) == pytest.approx(float(ds["total_rotation"][k]), rel=1e-3)


def test_splitting_refuses_velocity_dependent_control(params):
    with pytest.raises(ValueError, match="solver 'blanes_moan4' needs control 'ideal' or 'none'.*got control 'pd'"):
        lj.sweep(params, 2, [0.0], [1.0], control="pd", progress=False, **SPLIT)
    with pytest.raises(ValueError, match="steps_per_orbit must be an integer >= 1"):
        lj.diagnose(params, 1, 0.0, 1.0, steps_per_orbit=0, **SPLIT)
    with pytest.raises(ValueError, match="solver must be one of .*blanes_moan4"):
        lj.diagnose(params, 1, 0.0, 1.0, solver="rk4")
    # situation 1 has no suppressed axis: there 'pd' is a no-op and the splitting runs,
    # ceil(orbits x steps_per_orbit) steps to the horizon (100 x 0.3 is 29.999999999999996)
    d = lj.diagnose(params, 1, 0.0, 1.0, orbits=0.3, steps_per_orbit=100, control="pd", **SPLIT)
    assert (int(d.status), int(d.num_steps)) == (0, 30)
    d = lj.diagnose(params, 1, 0.0, 1.0, orbits=0.049, steps_per_orbit=10, **SPLIT)
    assert (int(d.status), int(d.num_steps)) == (0, 1)
