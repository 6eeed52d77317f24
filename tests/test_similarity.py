"""Similarity layer (docs/model.md §8, P12–P16): derived testbed, group mismatch, maps, P10."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ltsf_jax as lj
from ltsf_jax.physics.params import FormationParams
from ltsf_jax.testbed.similarity import (
    PAPER_TESTBED,
    TestbedParams,
    geometric_axial_stiffness_N,
    group_mismatch,
    p10_axial_stiffness_N,
    p10_stiffness_factor,
    p16_residual,
    testbed_for,
)

orbits_st = st.builds(
    FormationParams,
    mass_kg=st.floats(1e2, 1e5),
    rest_length_m=st.floats(1e2, 6e4),  # at most 1 % of the orbit's radius (docs/model.md §1)
    axial_stiffness_N=st.floats(1e4, 1e7),  # tethers no faster than 1e5 Omega
    orbit_rate_rad_s=st.floats(5e-4, 1.2e-3),
)
choices_st = st.fixed_dictionaries(
    dict(mass_kg=st.floats(0.5, 50.0), orbit_rate_rad_s=st.floats(0.005, 0.5), rest_length_m=st.floats(0.05, 2.0))
)


@settings(deadline=None, max_examples=50)
@given(orbit=orbits_st, choice=choices_st)
def test_derived_testbed_matches_every_group(orbit, choice):
    tb = testbed_for(orbit, **choice)
    for name, err in tb.mismatch().items():
        assert abs(err) < 1e-12, name
    # the testbed is a circular orbit of its own: r_bar = 1, mu_g = Omega_g^2 r_Og^3
    assert tb.orbit_radius_m == pytest.approx(tb.rest_length_m / orbit.L0_bar, rel=1e-12)
    assert tb.mu_m3_s2 == pytest.approx(tb.orbit_rate_rad_s**2 * tb.orbit_radius_m**3, rel=1e-12)
    assert tb.earth_centre_m == (0.0, 0.0, tb.orbit_radius_m)
    # tether frequency in units of the orbit rate (sqrt(kappa)) is preserved
    assert tb.tether_frequency_rad_s / tb.orbit_rate_rad_s == pytest.approx(
        orbit.tether_frequency_rad_s / orbit.orbit_rate_rad_s, rel=1e-12
    )
    # F_bar: a force maps with the ratio of the two force units
    assert tb.force_ratio == pytest.approx(tb.force_scale_N / orbit.force_scale_N, rel=1e-14)
    assert tb.length_ratio == pytest.approx(tb.rest_length_m / orbit.rest_length_m, rel=1e-12)
    # (P16) generalised: EA_g/EA = (m_g Omega_g^2 / m Omega^2) (L_g0/L0)
    expected = orbit.axial_stiffness_N * (1 + p16_residual(orbit, mass_kg=choice["mass_kg"], orbit_rate_rad_s=choice["orbit_rate_rad_s"])) * (
        choice["rest_length_m"] / orbit.rest_length_m
    )
    assert tb.axial_stiffness_N == pytest.approx(expected, rel=1e-12)


@settings(deadline=None, max_examples=50)
@given(orbit=orbits_st, choice=choices_st, x=st.floats(-1e5, 1e5), t=st.floats(0.0, 1e6), f=st.floats(-1e3, 1e3))
def test_maps_round_trip(orbit, choice, x, t, f):
    tb = testbed_for(orbit, **choice)
    for there, back, v in (
        (tb.length_to_testbed, tb.length_to_orbit, x),
        (tb.time_to_testbed, tb.time_to_orbit, t),
        (tb.velocity_to_testbed, tb.velocity_to_orbit, x),
        (tb.force_to_testbed, tb.force_to_orbit, f),
    ):
        assert float(back(there(v))) == pytest.approx(v, rel=1e-13, abs=1e-300)
    assert tb.spin_rate_to_orbit(tb.spin_rate_to_testbed(-1.6)) == pytest.approx(-1.6, rel=1e-14)
    # dimensionless quantities are the same on both sides
    assert float(tb.time_to_testbed(t)) * tb.orbit_rate_rad_s == pytest.approx(t * orbit.orbit_rate_rad_s, rel=1e-12, abs=1e-300)
    assert float(tb.force_to_testbed(f)) / tb.force_scale_N == pytest.approx(f / orbit.force_scale_N, rel=1e-12, abs=1e-300)


def test_trajectory_round_trip(params):
    traj = lj.simulate(params, 1, 0.2, -1.0, orbits=0.05, n_save=11)
    tb = testbed_for(params, **PAPER_TESTBED)
    on_table = tb.trajectory_to_testbed(traj)
    back = tb.trajectory_to_orbit(on_table)
    for a, b in ((traj.t_s, back.t_s), (traj.positions_m, back.positions_m), (traj.velocities_m_s, back.velocities_m_s)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-13, atol=0)
    assert on_table.orbit_rate_rad_s == 0.05 and on_table.length_unit_m == 0.45
    # the dimensionless observables are unchanged by the map
    np.testing.assert_allclose(np.asarray(on_table.spin_ratio), np.asarray(traj.spin_ratio), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(on_table.tether_distances_m / 0.45), np.asarray(traj.tether_distances_m / 1e4), rtol=1e-12)
    np.testing.assert_allclose(float(on_table.t_s[-1]), float(traj.t_s[-1]) * 1.090e-3 / 0.05, rtol=1e-13)


def test_paper_testbed_numbers(params):
    tb = testbed_for(params, **PAPER_TESTBED)
    assert tb.orbital_period_s == pytest.approx(2 * math.pi / 0.05)  # 125.66 s
    assert tb.orbital_period_s == pytest.approx(125.66, abs=0.01)
    assert tb.orbit_radius_m == pytest.approx(0.45 * params.orbit_radius_m / 1e4, rel=1e-12)
    assert tb.orbit_radius_m == pytest.approx(312.7, abs=0.1)
    assert tb.axial_stiffness_N == pytest.approx(89.95, abs=0.01)
    assert tb.time_ratio == pytest.approx(1.090e-3 / 0.05)


def test_paper_testbed_residual_mismatch(params):
    """The paper's numbers satisfy (P16) to 5e-4; the gas-driven mass drift to a few %."""
    res = p16_residual(params, mass_kg=9.5, orbit_rate_rad_s=0.05)
    assert res == pytest.approx(9.5 * 0.05**2 / (20e3 * 1.090e-3**2) - 1, rel=1e-12)
    assert res == pytest.approx(-5.05e-4, abs=1e-6)
    geo = geometric_axial_stiffness_N(params, rest_length_m=0.45)
    assert geo == pytest.approx(90.0)
    tb = testbed_for(params, **PAPER_TESTBED, axial_stiffness_N=geo)
    mm = tb.mismatch()
    assert abs(mm["r_bar"]) < 1e-14 and abs(mm["L0_bar"]) < 1e-14
    assert mm["K_bar"] == pytest.approx(1 / (1 + res) - 1, rel=1e-10)
    assert mm["K_bar"] == pytest.approx(5.05e-4, abs=1e-6)
    # mass falling from 9.75 to 9.25 kg during a run, with the tether fixed
    k = [testbed_for(params, mass_kg=m, orbit_rate_rad_s=0.05, rest_length_m=0.45, axial_stiffness_N=geo).mismatch()["K_bar"] for m in (9.75, 9.25)]
    assert k[0] == pytest.approx(90 / (params.K_bar * 9.75 * 0.05**2 * tb.orbit_radius_m) - 1, rel=1e-10)
    assert -0.026 < k[0] < -0.025 and 0.027 < k[1] < 0.028


def test_p10_is_inconsistent_unless_rates_match(params):
    """Our reading of (P10), T_g = (m_g/m)(L_g0/L0) T, gives K_bar x (Omega/Omega_g)^2."""
    ea = p10_axial_stiffness_N(params, mass_kg=9.5, rest_length_m=0.45)
    assert ea == pytest.approx(2e6 * 9.5 / 20e3 * 0.45 / 1e4)
    tb = testbed_for(params, **PAPER_TESTBED, axial_stiffness_N=ea)
    factor = p10_stiffness_factor(params, orbit_rate_rad_s=0.05)
    assert factor == pytest.approx((1.090e-3 / 0.05) ** 2)
    assert tb.mismatch()["K_bar"] == pytest.approx(factor - 1, rel=1e-12)
    assert 1 / factor == pytest.approx(2104, abs=1)  # the tether would be 2,104 x too soft
    # whatever the testbed mass, the factor is (Omega/Omega_g)^2 ...
    for m in (1.0, 9.5, 100.0):
        tb_m = testbed_for(params, mass_kg=m, orbit_rate_rad_s=0.05, rest_length_m=0.45,
                           axial_stiffness_N=p10_axial_stiffness_N(params, mass_kg=m, rest_length_m=0.45))
        assert tb_m.mismatch()["K_bar"] == pytest.approx(factor - 1, rel=1e-12)
    # ... and it vanishes only when Omega_g = Omega
    same = testbed_for(params, mass_kg=9.5, orbit_rate_rad_s=params.orbit_rate_rad_s, rest_length_m=0.45,
                       axial_stiffness_N=p10_axial_stiffness_N(params, mass_kg=9.5, rest_length_m=0.45))
    assert abs(same.mismatch()["K_bar"]) < 1e-12


def test_p10_changes_the_dimensionless_dynamics(params):
    """Demonstration: the (P10) testbed's motion differs; the consistent one does not."""
    ok = testbed_for(params, **PAPER_TESTBED)
    p10 = testbed_for(params, **PAPER_TESTBED, axial_stiffness_N=p10_axial_stiffness_N(params, mass_kg=9.5, rest_length_m=0.45))
    kw = dict(orbits=0.25, n_save=51, rtol=1e-10, atol=1e-11, prestretch=True)
    ref = lj.simulate(params, 1, 0.0, -1.2, **kw)
    d_ok = lj.simulate(ok.formation, 1, 0.0, -1.2, **kw)
    d_p10 = lj.simulate(p10.formation, 1, 0.0, -1.2, **kw)
    dist = lambda tr: np.asarray(tr.tether_distances_m[:, 0] / tr.length_unit_m)
    assert np.abs(dist(d_ok) - dist(ref)).max() < 1e-10
    # the too-soft tether stretches by a large fraction of L0
    assert np.abs(dist(d_p10) - dist(ref)).max() > 0.05


def test_group_mismatch_is_relative_and_signed(params):
    other = FormationParams(axial_stiffness_N=2.2e6)
    mm = group_mismatch(params, other)
    assert mm["K_bar"] == pytest.approx(0.1)
    assert mm["r_bar"] == 0.0 and mm["L0_bar"] == 0.0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(mass_kg=0.0, orbit_rate_rad_s=0.05, rest_length_m=0.45), "mass_kg"),
        (dict(mass_kg=9.5, orbit_rate_rad_s=-0.05, rest_length_m=0.45), "orbit_rate_rad_s"),
        (dict(mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=float("inf")), "rest_length_m"),
        (dict(mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=0.45, axial_stiffness_N=-1.0), "axial_stiffness_N"),
        (dict(mass_kg="heavy", orbit_rate_rad_s=0.05, rest_length_m=0.45), "mass_kg"),
    ],
)
def test_bad_testbed_choices_raise(params, kwargs, field):
    with pytest.raises(ValueError, match=field):
        testbed_for(params, **kwargs)


def test_testbed_params_validation():
    with pytest.raises(ValueError, match="mu_m3_s2"):
        TestbedParams(mass_kg=9.5, rest_length_m=0.45, axial_stiffness_N=90.0, orbit_rate_rad_s=0.05, mu_m3_s2=0.0)
    with pytest.raises(ValueError, match="orbit"):
        TestbedParams(mass_kg=9.5, rest_length_m=0.45, axial_stiffness_N=90.0, orbit_rate_rad_s=0.05, mu_m3_s2=1.0, orbit="LEO")
    with pytest.raises(ValueError, match="orbit_rate_rad_s"):
        p10_stiffness_factor(FormationParams(), orbit_rate_rad_s=0.0)
