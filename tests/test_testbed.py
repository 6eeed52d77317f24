"""Testbed dynamics and virtual experiment (docs/model.md §8, P8–P11, P16)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ltsf_jax as lj
from ltsf_jax.physics.dynamics import coriolis
from ltsf_jax.physics.gravity import tidal_acceleration_m_s2
from ltsf_jax.physics.params import FormationParams
from ltsf_jax.control.pwpf import PWPF
from ltsf_jax.testbed.similarity import PAPER_TESTBED, testbed_for
from ltsf_jax.testbed import (
    ExperimentRecord,
    Testbed,
    classify_record,
    classify_trajectory,
    deviation_budget,
    equivalent_force_N,
    initial_table_state,
    pwpf_tracking_error,
    run_experiment,
    simulate_testbed,
    tune_pwpf,
)

RUN_S = 150.0
N_SAVE, MAX_STEPS = 41, 60_000  # shared so that solves share their compilation


@pytest.fixture(scope="module")
def paper_rig():
    return Testbed(testbed_for(FormationParams(), **PAPER_TESTBED))


def _dimensionless(traj, length_m):
    """(tau, positions / l_r, velocities / (Omega l_r))."""
    W = traj.orbit_rate_rad_s
    return np.asarray(traj.t_s * W), np.asarray(traj.positions_m / length_m), np.asarray(traj.velocities_m_s / (W * length_m))


@pytest.mark.slow  # 17 s; the virtual experiment's class at -2.0 runs in the default set
@settings(deadline=None, max_examples=5)
@given(
    mass_kg=st.floats(1e2, 1e5),
    rest_length_m=st.floats(1e2, 5e4),
    orbit_rate_rad_s=st.floats(6e-4, 1.2e-3),
    kappa=st.floats(2e3, 2e4),
    tb_mass_kg=st.floats(0.5, 50.0),
    tb_rate_rad_s=st.floats(0.01, 0.5),
    tb_length_m=st.floats(0.1, 2.0),
    situation=st.sampled_from([1, 2, 3]),
    theta0=st.floats(-0.6, 0.6),
    omega_ratio=st.floats(-3.0, 3.0),
)
def test_similar_testbed_reproduces_the_orbit_dimensionless(
    mass_kg, rest_length_m, orbit_rate_rad_s, kappa, tb_mass_kg, tb_rate_rad_s, tb_length_m, situation, theta0, omega_ratio
):
    """Property: any orbit and any testbed built by `testbed_for` give the same tau-trajectory.

    The testbed is integrated in its own SI units on the inertial table (real tethers,
    thrusters applying P8–P11 continuously); the orbit by `ltsf_jax.simulate` in the
    rotating frame. Prestretched starts keep the tether taut, so both solves converge.
    """
    orbit = FormationParams(
        mass_kg=mass_kg, rest_length_m=rest_length_m, orbit_rate_rad_s=orbit_rate_rad_s,
        axial_stiffness_N=kappa * mass_kg * orbit_rate_rad_s**2 * rest_length_m,
    )
    tb = testbed_for(orbit, mass_kg=tb_mass_kg, orbit_rate_rad_s=tb_rate_rad_s, rest_length_m=tb_length_m)
    kw = dict(orbits=0.2, n_save=N_SAVE, max_steps=MAX_STEPS, prestretch=True)
    ref = lj.simulate(orbit, situation, theta0, omega_ratio, rtol=1e-11, atol=1e-12, **kw)
    got = simulate_testbed(tb, situation, theta0, omega_ratio, rtol=1e-11, **kw)
    assert bool(ref.success) and bool(got.success)
    t_o, r_o, v_o = _dimensionless(ref, orbit.reference_length_m)
    t_g, r_g, v_g = _dimensionless(got, tb.orbit_radius_m)
    np.testing.assert_allclose(t_g, t_o, rtol=1e-12)
    scale = orbit.L0_bar  # compare at the size of the formation
    assert np.abs(r_g - r_o).max() < 1e-6 * scale
    assert np.abs(v_g - v_o).max() < 1e-5 * scale


def test_paper_testbed_reproduces_the_orbit_from_an_unstretched_start(params):
    """The paper's rig, unstretched release (slack bounces), half an orbit of situation 1.

    Slack bounces make adaptive solves converge slowly (1 orbit: 2e-3 L0 at rtol 1e-10,
    1e-4 at 1e-11, 2e-5 at 1e-12), so this comparison needs rtol = 1e-12.
    """
    tb = testbed_for(params, **PAPER_TESTBED)
    kw = dict(orbits=0.5, n_save=N_SAVE, max_steps=MAX_STEPS)
    ref = lj.simulate(params, 1, 0.0, -2.0, rtol=1e-12, atol=1e-13, **kw)
    got = simulate_testbed(tb, 1, 0.0, -2.0, rtol=1e-12, **kw)
    assert bool(ref.success) and bool(got.success)
    back = tb.trajectory_to_orbit(got)
    dev = float(jnp.max(jnp.abs(back.positions_m - ref.positions_m))) / params.rest_length_m
    assert dev < 1e-4, dev
    np.testing.assert_allclose(np.asarray(back.spin_ratio), np.asarray(ref.spin_ratio), atol=1e-3)


def test_equivalent_force_is_the_mapped_orbital_force(params):
    """P8–P11: the thruster force is F_bar-equal to the orbit's tidal + Coriolis force."""
    tb = testbed_for(params, **PAPER_TESTBED)
    key = jax.random.PRNGKey(3)
    pos = 0.5 * jax.random.normal(key, (3, 2))
    vel = 0.05 * jax.random.normal(jax.random.split(key)[0], (3, 2))
    for situation in (1, 2, 3):
        basis = jnp.asarray(lj.get_situation(situation).basis)
        F = equivalent_force_N(tb, situation, pos, vel)
        r_o, v_o = tb.length_to_orbit(pos @ basis), tb.velocity_to_orbit(vel @ basis)
        W = params.orbit_rate_rad_s
        a_o = tidal_acceleration_m_s2(params, r_o) + W * coriolis(v_o)
        F_o = params.mass_kg * a_o @ basis.T
        np.testing.assert_allclose(np.asarray(F), np.asarray(tb.force_to_testbed(F_o)), rtol=1e-10, atol=1e-15)


def test_mass_loss_acts_like_a_stiffness_mismatch(params):
    """Constant wrong mass with nominal-mass thrust == exact orbit with scaled forces: check sign and size."""
    tb = testbed_for(params, **PAPER_TESTBED)
    kw = dict(orbits=1.0, n_save=N_SAVE, max_steps=MAX_STEPS, prestretch=True)
    ideal = simulate_testbed(tb, 1, 0.0, -1.2, **kw)
    lossy = simulate_testbed(tb, 1, 0.0, -1.2, mass_start_kg=9.75, mass_end_kg=9.25, **kw)
    dev = float(jnp.max(jnp.linalg.norm(lossy.positions_m[:, 1] - ideal.positions_m[:, 1], axis=-1))) / 0.45
    # a few percent of mass changes the motion by a few percent of L_g0, not more
    assert 1e-3 < dev < 0.2


def test_initial_state_is_spec_section_4(paper_rig):
    y = initial_table_state(paper_rig.params, 1, 0.3, -1.5)
    L, W = 0.45, 0.05
    np.testing.assert_allclose(np.asarray(y[0, 1]), L * np.array([math.sin(0.3), math.cos(0.3)]))
    np.testing.assert_allclose(np.asarray(y[1, 1]), -1.5 * W * L * np.array([math.cos(0.3), -math.sin(0.3)]))
    np.testing.assert_allclose(np.asarray(y[:, 2]), -np.asarray(y[:, 1]))
    assert np.all(np.asarray(y[:, 0]) == 0)


@pytest.mark.parametrize("omega_ratio", [pytest.param(-1.2, marks=pytest.mark.slow), pytest.param(-1.6, marks=pytest.mark.slow), -2.0])  # -1.2: 14 s, -1.6: 10 s
def test_virtual_experiment_gives_the_orbital_class(paper_rig, params, omega_ratio):
    """docs/model.md §8/issue: the experiment (one 150 s run, ~1.2 orbits) classifies like the orbit."""
    rec = run_experiment(paper_rig, 1, 0.0, omega_ratio)
    orbits = RUN_S / paper_rig.params.orbital_period_s
    assert 1.19 < orbits < 1.2
    orbital, _ = classify_trajectory(lj.simulate(params, 1, 0.0, omega_ratio, orbits=orbits))
    assert rec.motion_class == orbital, (rec.motion_class, orbital, rec.diagnostics)
    assert rec.in_view
    expected = {-1.2: "pendulum-like", -1.6: "irregular", -2.0: "spinning"}[omega_ratio]
    assert orbital == expected


def test_experiment_record_contents(paper_rig):
    rec = run_experiment(paper_rig, 1, 0.0, -2.0, key=7)
    assert isinstance(rec, ExperimentRecord)
    n = int(RUN_S * 25) + 1
    assert rec.t_s.shape == (n,) and rec.positions_m.shape == (n, 3, 2) and rec.tether_distances_m.shape == (n, 2)
    np.testing.assert_allclose(np.asarray(rec.t_s[1] - rec.t_s[0]), 0.04)
    np.testing.assert_allclose(np.asarray(rec.nu_g), 0.05 * np.asarray(rec.t_s))
    # mass falls linearly from 9.75 to 9.25 kg over the 150 s run
    np.testing.assert_allclose(float(rec.mass_kg[0]), 9.75)
    np.testing.assert_allclose(float(rec.mass_kg[-1]), 9.25, rtol=1e-12)
    # camera noise is what was asked for
    noise = np.asarray(rec.positions_m - rec.true_positions_m)
    assert 0.8 * 5e-4 < noise.std() < 1.2 * 5e-4
    # measured spin rate starts near omega0/Omega_g, tethers near L_g0
    assert abs(float(jnp.median(rec.spin_ratio[:25])) + 2.0) < 0.1
    assert abs(float(rec.tether_distances_m[0, 0]) - 0.45) < 5e-3
    # valves: ternary, open fraction in [0, 1], mean thrust within +-F_on
    assert float(jnp.max(rec.valve_open)) <= 1.0 and float(jnp.min(rec.valve_open)) >= 0.0
    assert float(jnp.max(jnp.abs(rec.thrust_N))) <= paper_rig.thrust_N + 1e-12
    # the true state maps back to the orbit through the similarity layer
    traj = paper_rig.params.trajectory_to_orbit(rec.as_trajectory())
    assert traj.length_unit_m == 1e4 and traj.positions_m.shape == (n, 3, 3)


def test_ideal_loop_equals_adaptive_testbed(paper_rig):
    """Continuous thrust from the exact state in the sampled loop == adaptive solve (RK4 error)."""
    budget = deviation_budget(paper_rig, 1, 0.0, -1.2)
    assert budget["integration"]["max_position"] < 1e-2
    assert set(budget) == {"integration", "sampling", "noise", "pwpf", "mass_loss", "all"}
    for name, d in budget.items():
        assert np.isfinite(d["max_position"]) and np.isfinite(d["final_angle_rad"]), name


def test_textbook_pwpf_loses_the_formation_and_the_default_does_not(params):
    """A 10 % dead zone drops the small equivalent forces: the centre drifts off the table."""
    tb = testbed_for(params, **PAPER_TESTBED)
    coarse = Testbed(tb, pwpf=PWPF(4.5, 0.15, 0.45, 0.15, min_pulse_s=0.01))
    assert not run_experiment(coarse, 1, 0.0, -1.2).in_view
    assert run_experiment(Testbed(tb), 1, 0.0, -1.2).in_view


@pytest.mark.slow
def test_tuning_through_the_surrogate_beats_the_default(params):
    tb = testbed_for(params, **PAPER_TESTBED)
    rig = Testbed(tb, pwpf=PWPF(4.5, 0.15, 0.45, 0.15, min_pulse_s=0.01))
    window = 15.0
    tuned, history = tune_pwpf(rig, 1, 0.0, -1.2, duration_s=window, steps=8)
    assert tuned.temperature == 0.0 and tuned.min_pulse_s == 0.01
    before = float(pwpf_tracking_error(rig, rig.pwpf, 1, 0.0, -1.2, duration_s=window))
    after = float(pwpf_tracking_error(rig, tuned, 1, 0.0, -1.2, duration_s=window))
    assert min(history) < history[0]
    assert after < 0.5 * before, (before, after)


def test_classify_record_rules():
    t = np.linspace(0, 10, 201)
    taut = np.ones((201, 2))
    assert classify_record(0.5 * np.sin(t), 0.5 * np.cos(t), taut)[0] == "pendulum-like"
    assert classify_record(-1.0 * t, -np.ones(201), taut)[0] == "spinning"
    assert classify_record(-1.0 * t, -np.ones(201), taut * 0.9)[0] == "irregular"
    assert classify_record(2.0 * np.sin(t), 2.0 * np.cos(t), taut)[0] == "irregular"
    with pytest.raises(ValueError, match="collapse_threshold"):
        classify_record(t, t, taut, collapse_threshold=1.5)


# --- invalid choices are reported clearly -------------------------------------------------
def test_table_too_small_for_the_tether(params):
    tb = testbed_for(params, **PAPER_TESTBED)
    with pytest.raises(ValueError, match="field_of_view_m.*too small"):
        Testbed(tb, field_of_view_m=0.8)
    with pytest.raises(ValueError, match="field_of_view_m.*too small"):
        Testbed(testbed_for(params, mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=1.0))


def test_thrust_below_needed_equivalent_force(paper_rig):
    weak = dataclasses.replace(paper_rig, thrust_N=0.02)
    with pytest.raises(ValueError, match="thrust_N=0.02 N is below the peak equivalent force"):
        run_experiment(weak, 1, 0.0, -2.0)


@pytest.mark.parametrize("duration_s, match", [(100.0, "shorter than one emulated orbit"), (200.0, "exceeds the gas supply"), (float("nan"), "duration_s")])
def test_bad_run_length(paper_rig, duration_s, match):
    with pytest.raises(ValueError, match=match):
        run_experiment(paper_rig, 1, 0.0, -1.2, duration_s=duration_s)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(thrust_N=0.0), "thrust_N"),
        (dict(camera_noise_m=-1e-3), "camera_noise_m"),
        (dict(camera_latency_s=float("inf")), "camera_latency_s"),
        (dict(control_rate_hz=60.0), "control_rate_hz"),
        (dict(velocity_frames=0), "velocity_frames"),
        (dict(mass_end_kg=-1.0), "mass_end_kg"),
    ],
)
def test_bad_rig_settings(paper_rig, kwargs, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(paper_rig, **kwargs)


def test_bad_run_arguments(paper_rig):
    with pytest.raises(ValueError, match="thrusters"):
        run_experiment(paper_rig, 1, 0.0, -1.2, thrusters="magic")
    with pytest.raises(ValueError, match="sampling"):
        run_experiment(paper_rig, 1, 0.0, -1.2, sampling="psychic")
    with pytest.raises(ValueError, match="situation"):
        run_experiment(paper_rig, 4, 0.0, -1.2)
    with pytest.raises(ValueError, match="omega_ratio"):
        run_experiment(paper_rig, 1, 0.0, float("nan"))
    with pytest.raises(ValueError, match="params"):
        Testbed(FormationParams())
