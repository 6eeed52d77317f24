"""Reels (docs/model.md §11): the interpolant against SciPy's PCHIP, `simulate` with a reel
against the bodies integrated in an inertial frame here with the same rest length over time,
a constant schedule bit for bit the run without one, the energy balance with the reel's work,
and the refusals."""

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import PchipInterpolator

import ltsf_jax as lj
from ltsf_jax.physics.reel import Reel, ReelSchedule
from test_beads import inertial_chain
from test_eccentric import kepler_reference, to_inertial

P = lj.FormationParams()
L0, W = P.rest_length_m, P.orbit_rate_rad_s
ORBIT_S = 2.0 * math.pi / W


def test_the_reel_interpolant_is_scipys_pchip_and_holds_outside_its_knots():
    t = np.array([0.0, 1.0, 2.5, 3.0, 5.0])
    y = np.array([[1.0, 0.3], [2.0, 0.5], [2.2, 0.5], [1.5, 0.9], [1.5, 1.0]])
    reel = Reel.of(t, y)
    at = np.linspace(-1.0, 6.0, 701)
    for i in range(2):
        ref = PchipInterpolator(t, y[:, i])
        inside = (at >= t[0]) & (at <= t[-1])
        want = np.where(inside, ref(np.clip(at, t[0], t[-1])), np.where(at < t[0], y[0, i], y[-1, i]))
        rate = np.where(inside, ref.derivative()(np.clip(at, t[0], t[-1])), 0.0)
        np.testing.assert_allclose(np.asarray(reel.length(at, i)), want, rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.asarray(reel.rate(at, i)), rate, rtol=0, atol=1e-13)
    sched = ReelSchedule(t * 100.0, y * 1e3)  # the SI schedule: same curve in NumPy
    lengths, rates = sched.evaluate(at * 100.0)
    np.testing.assert_allclose(lengths[:, 1], 1e3 * np.asarray(reel.length(at, 1)), rtol=1e-14)
    np.testing.assert_allclose(rates[:, 0], 10.0 * np.asarray(reel.rate(at, 0)), rtol=1e-13, atol=1e-12)


def test_the_s_curve_is_its_closed_form_and_starts_and_stops_at_rest():
    T = 3000.0
    sched = ReelSchedule.smooth(0.5 * L0, L0, T)
    t = np.linspace(0.0, T, 1001)
    lengths, rates = sched.evaluate(t)
    np.testing.assert_allclose(lengths[:, 0], L0 * (0.75 - 0.25 * np.cos(np.pi * t / T)), rtol=3e-4)  # PCHIP, 33 knots: 0.9 m
    assert np.all(np.abs(rates[[0, -1], 0]) < 1e-3 * sched.peak_rate_m_s)  # measured 4.5e-4
    np.testing.assert_allclose(sched.peak_rate_m_s, np.pi * 0.5 * L0 / (2 * T), rtol=1e-3)


def test_a_reel_against_the_bodies_integrated_in_an_inertial_frame():
    """Retrieval to 0.9 L0 and deployment back along a four-knot schedule (mother free,
    spinning): every body within 1 µm of an inertial integration whose tethers follow SciPy's
    PCHIP of the same knots, over 0.05 orbit, through slack and taut phases."""
    times = np.array([0.0, 0.01, 0.03, 0.05]) * ORBIT_S
    lengths = np.array([1.0, 1.0, 0.9, 0.97]) * L0
    tr = lj.simulate(P, 1, 0.4, 3.0, orbits=0.05, reel=ReelSchedule(times, lengths), rtol=1e-12, atol=1e-13, n_save=26)
    rest = PchipInterpolator(times, lengths)
    segments = [(0, 1, rest, P.axial_stiffness_N), (0, 2, rest, P.axial_stiffness_N)]
    t = np.asarray(tr.t_s)
    r0, v0 = to_inertial(np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0]), kepler_reference(0.0, 0.0)[0], 0.0)
    ref = inertial_chain(r0, v0, t, np.full(3, P.mass_kg), segments)
    err = np.max(np.abs(np.asarray(tr.positions_m) - ref))
    assert err < 1e-6, err  # metres; measured 1.7e-8 (1.7e-6 at rtol 1e-11: the slack switch costs order)
    np.testing.assert_allclose(np.asarray(tr.rest_length_m[:, 0]), rest(t), rtol=1e-13)
    strain = np.asarray(tr.segment_strains)
    assert strain.max() > 0.0 and strain.min() < 0.0  # taut and slack phases both
    np.testing.assert_allclose(np.linalg.norm(np.asarray(tr.positions_m[0, 1] - tr.positions_m[0, 0])), L0)


def test_a_constant_schedule_is_the_run_without_a_reel_bit_for_bit():
    still = ReelSchedule((0.0, ORBIT_S), (L0, L0))
    a = lj.simulate(P, 1, 0.3, -1.0, orbits=0.2)
    b = lj.simulate(P, 1, 0.3, -1.0, orbits=0.2, reel=still)
    assert np.array_equal(np.asarray(a.positions_m), np.asarray(b.positions_m))
    assert np.array_equal(np.asarray(a.velocities_m_s), np.asarray(b.velocities_m_s))
    np.testing.assert_array_equal(np.asarray(b.rest_length_m), L0)
    np.testing.assert_array_equal(np.asarray(a.reel_rate_m_s), 0.0)



def test_the_static_stretch_start_of_a_short_reel_is_the_closed_form_and_rings_nothing():
    """Held at 5 % of L0 on the local vertical at rest: the tension balances the gravity
    gradient, ``kappa (d/l - 1) = 3 d``, so ``d = l / (1 - 3 l/kappa)`` (docs/model.md §4, §11);
    from there the strain holds, while the unstretched start swings through the whole static
    strain on the axial mode."""
    short = ReelSchedule((0.0, ORBIT_S), (0.05 * L0, 0.05 * L0))
    l, kappa = 0.05, P.kappa
    static = 1.0 / (1.0 - 3.0 * l / kappa) - 1.0  # the static strain, about 2.4e-5
    runs = {pre: lj.simulate(P, 1, 0.0, 0.0, orbits=0.01, reel=short, prestretch=pre, n_save=401) for pre in (1, 0)}
    strain = {pre: np.asarray(tr.segment_strains)[:, 0] for pre, tr in runs.items()}
    np.testing.assert_allclose(strain[1][0], static, rtol=3e-4)  # 7e-5: gravity exact, not Hill's 3d (O(d/R))
    assert np.ptp(strain[1]) < 1e-2 * static  # measured: 7e-4 of it, the solve's rtol 1e-8 on d
    assert np.ptp(strain[0]) > 1.5 * static  # the unstretched start rings: about twice it

@pytest.mark.parametrize("mother", ["free", pytest.param("held", marks=pytest.mark.slow)])  # held: 4 s more
def test_the_jacobi_integral_changes_by_the_reels_work(mother):
    """Exponential deployment (Kissel's rate law) from half length: ``J(t) - J(0)`` against
    minus the reel's work ``int P dt / m`` by quadrature of the saved samples."""
    sched = ReelSchedule.exponential(0.5 * L0, L0, 0.5 * W)
    tr = lj.simulate(P, 1, 0.3, 4.0, orbits=0.3, reel=sched, mother=mother, n_save=6001, rtol=1e-10, atol=1e-11)
    sep, rel = (np.asarray(a[0, 1] - a[0, 0]) for a in (tr.positions_m, tr.velocities_m_s))
    np.testing.assert_allclose(rel @ sep / np.linalg.norm(sep), 0.5 * W * 0.5 * L0, rtol=1e-3)  # out at the reel's rate
    J = np.asarray(tr.jacobi_m2_s2(P))
    work = cumulative_trapezoid(np.asarray(tr.reel_power_W).sum(1) / P.mass_kg, np.asarray(tr.t_s), initial=0.0)
    assert abs(work[-1]) > 0.3 * abs(J[0])  # the reel's work is a large part of the energy
    resid = np.max(np.abs(J - J[0] + work))
    assert resid < 1e-4 * abs(work[-1]), (resid, work[-1])


def test_the_batched_loop_with_a_reel_is_simulate_with_it():
    """Retrieval from L0 to 0.7 L0 under a spin (mother held, its two-problem layout): the loop's
    total rotation and least distance over rest length against the same run by `simulate`."""
    reel = ReelSchedule(np.array([0.0, 0.15, 0.3]) * ORBIT_S, np.array([1.0, 0.8, 0.7]) * L0)
    tight = dict(orbits=0.5, reel=reel, mother="held", rtol=1e-10, atol=1e-11)
    d = lj.diagnose(P, 1, 0.3, -2.5, **tight)
    tr = lj.simulate(P, 1, 0.3, -2.5, n_save=10001, **tight)
    alpha = np.asarray(tr.angle_rad)
    np.testing.assert_allclose(float(d.total_rotation), alpha[-1] - alpha[0], rtol=1e-8)  # measured 1e-11
    ratio = np.asarray(tr.tether_distances_m / tr.rest_length_m)[:, 0]
    np.testing.assert_allclose(float(d.min_distance_01), ratio.min(), atol=1e-4)  # steps against samples: 3e-5
    assert float(d.total_rotation) < -12.0  # spun up by the retrieval: over two turns in half an orbit


def test_a_maps_reel_is_in_its_attributes_and_reads_back():
    """A sweep's dataset records the reel (JSON text), and `map_settings` rebuilds the same schedule."""
    import xarray as xr  # the dataset of a sweep, without running one

    from ltsf_jax.analyses.schema import attributes, map_settings
    from ltsf_jax.solvers.record import resolve_loop

    reel = ReelSchedule.exponential(0.5 * L0, L0, 0.5 * W, max_rate_m_s=10.0)
    attrs = attributes(resolve_loop(P, 1, None, dict(reel=reel)), collapse_threshold=0.95, paired=False)
    assert isinstance(attrs["reel"], str)
    ds = xr.Dataset({"motion": (("theta0", "omega_ratio"), np.zeros((1, 1)))}, attrs=attrs)
    assert map_settings(ds, "test").options.reel == reel


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ReelSchedule((0.0, 10.0), (100.0, 0.0)), r"lengths_m must be finite and > 0 .* got 0.0 at knot 1"),
        (lambda: ReelSchedule((0.0, 10.0), (100.0, -5.0)), r"lengths_m must be finite and > 0"),
        (lambda: ReelSchedule((0.0, 10.0, 5.0), (1.0, 2.0, 3.0)), r"times_s must be strictly increasing, got 10.0 then 5.0"),
        (lambda: ReelSchedule((0.0, float("nan")), (1.0, 2.0)), r"times_s\[1\] must be finite"),
        (lambda: ReelSchedule((0.0, 10.0), (1.0, float("nan"))), r"lengths_m must be finite and > 0"),
        (lambda: ReelSchedule((0.0, 10.0), (100.0, 200.0), max_rate_m_s=5.0), r"reel rate reaches 10 m/s, above max_rate_m_s = 5"),
        (lambda: ReelSchedule((-1.0, 10.0), (1.0, 2.0)), r"times_s must start at >= 0"),
        (lambda: ReelSchedule((0.0,), (1.0,)), r"at least 2 times"),
        (lambda: ReelSchedule.exponential(100.0, 50.0, 1e-3), r"rate_per_s must carry start_m"),
        (lambda: lj.RunOptions(reel=ReelSchedule((0.0, 1.0), (1.0, 2.0)), beads=2), r"reel varies the rest length"),
        (lambda: lj.RunOptions(reel=[0.0, 1.0]), r"reel must be a ReelSchedule"),
        (lambda: lj.diagnose(P, 1, 0.0, 1.0, reel=ReelSchedule((0.0, 1.0), (L0, L0)), dtype="float32"), r"a reel .* adaptive solver in float64"),
        (lambda: lj.diagnose(P, 1, 0.0, 1.0, reel=ReelSchedule((0.0, 1.0), (L0, L0)), solver="blanes_moan4"), r"a reel .* adaptive solver"),
        (lambda: lj.poincare_map(P, 1, [0.0, 0.0, 0.0], reel=ReelSchedule((0.0, 1.0), (L0, L0))), r"reel"),
        (lambda: lj.chaos_indicators(P, 1, 0.1, 1.0, reel=ReelSchedule((0.0, 1.0), (L0, L0))), r"reel (makes|varies)"),
    ],
)
def test_bad_reels_are_one_line_errors(make, match):
    with pytest.raises(ValueError, match=match) as info:
        make()
    assert "\n" not in str(info.value)
