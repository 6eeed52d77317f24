"""Thrust on the sub-satellites (docs/model.md §12): `simulate` with a force program against
the bodies integrated in an inertial frame here with the same forces, a zero program bit for
bit the run without one, the energy balance with the thrust's work, the PWPF's pulses, and
the refusals."""

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import PchipInterpolator
from scipy.optimize import brentq

import ltsf_jax as lj
from ltsf_jax.analyses.spin_up import equivalent_spin
from ltsf_jax.physics.reel import ReelSchedule
from ltsf_jax.physics.thrust import ThrustSchedule
from test_beads import inertial_chain
from test_eccentric import kepler_reference, to_inertial

P = lj.FormationParams()
L0, W, M = P.rest_length_m, P.orbit_rate_rad_s, P.mass_kg
ORBIT_S = 2.0 * math.pi / W
UNIT_N = M * W**2 * L0  # the force that accelerates a sub-satellite by Omega^2 L0: 237.6 N
NORMAL = np.array([0.0, 0.0, -1.0])  # situation 1's n = +y of the orbital frame, in test_eccentric's inertial axes


def test_thrust_against_the_bodies_integrated_in_an_inertial_frame():
    """Radial and tangential forces, different on S1 and S2, along a PCHIP program (mother
    free, a pendulum-like start): every body within 1 µm of an inertial integration whose
    forces follow SciPy's PCHIP of the same knots along its own tether directions."""
    times = np.array([0.0, 0.01, 0.025, 0.04]) * ORBIT_S
    forces = np.array(
        [[[0.0, 300.0], [50.0, 300.0]], [[-40.0, 500.0], [0.0, 200.0]], [[20.0, -100.0], [10.0, 450.0]], [[0.0, 0.0], [0.0, 0.0]]]
    )
    sched = ThrustSchedule(times, forces, max_force_N=500.0)
    tr = lj.simulate(P, 1, 0.3, 0.5, orbits=0.05, thrust=sched, rtol=1e-12, atol=1e-13, n_save=26)
    curves = [[PchipInterpolator(times, forces[:, i, j]) for j in range(2)] for i in range(2)]

    def push(t, q):
        out = np.zeros((3, 3))
        if t > times[-1]:
            return out  # the thrusters are off after the program
        for b in (1, 2):
            e_r = (q[b] - q[0]) / np.linalg.norm(q[b] - q[0])
            e_t = np.cross(NORMAL, e_r) / np.linalg.norm(np.cross(NORMAL, e_r))
            out[b] = curves[b - 1][0](t) * e_r + curves[b - 1][1](t) * e_t
        return out

    t = np.asarray(tr.t_s)
    r0, v0 = to_inertial(np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0]), kepler_reference(0.0, 0.0)[0], 0.0)
    segments = [(0, b, L0, P.axial_stiffness_N) for b in (1, 2)]
    ref = inertial_chain(r0, v0, t, np.full(3, M), segments, push=push)
    err = np.max(np.abs(np.asarray(tr.positions_m) - ref))
    assert err < 1e-6, err  # metres
    moved = np.max(np.abs(np.asarray(lj.simulate(P, 1, 0.3, 0.5, orbits=0.05, n_save=26).positions_m) - ref))
    assert moved > 1e3 * max(err, 1e-9)  # the thrust moves the bodies far more than the agreement
    np.testing.assert_allclose(np.linalg.norm(np.asarray(tr.thrust_N[5, 1])), np.hypot(curves[1][0](t[5]), curves[1][1](t[5])), rtol=1e-12)


@pytest.mark.slow  # 8 s; thrust and the reel each against the inertial frame on a circular orbit run in the default set
def test_thrust_and_a_reel_together_on_an_eccentric_orbit_against_the_inertial_frame():
    """The terms compose: a tangential PCHIP program and a retrieval at once, from perigee of an
    orbit of eccentricity 0.05, against the inertial integration with the same forces and lengths."""
    e = 0.05
    p = lj.FormationParams(eccentricity=e)
    times = np.array([0.0, 0.01, 0.03, 0.05]) * ORBIT_S
    lengths, pushes = np.array([1.0, 0.97, 0.9, 0.95]) * L0, np.array([300.0, -200.0, 400.0, 0.0])
    reel = ReelSchedule(times, lengths)
    thrust = ThrustSchedule(times, np.stack([np.zeros(4), pushes], -1))
    tr = lj.simulate(p, 1, 0.3, 2.0, orbits=0.05, reel=reel, thrust=thrust, rtol=1e-12, atol=1e-13, n_save=26)
    tangential, rest = PchipInterpolator(times, pushes), PchipInterpolator(times, lengths)

    def push(t, q):
        out = np.zeros((3, 3))
        for b in (1, 2):
            e_r = (q[b] - q[0]) / np.linalg.norm(q[b] - q[0])
            e_t = np.cross(NORMAL, e_r) / np.linalg.norm(np.cross(NORMAL, e_r))
            out[b] = (tangential(t) if t <= times[-1] else 0.0) * e_t
        return out

    t = np.asarray(tr.t_s)
    r0, v0 = to_inertial(np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0]), kepler_reference(0.0, e)[0], e)
    segments = [(0, b, rest, P.axial_stiffness_N) for b in (1, 2)]
    ref = inertial_chain(r0, v0, t, np.full(3, M), segments, e=e, push=push)
    err = np.max(np.abs(np.asarray(tr.positions_m) - ref))
    assert err < 1e-6, err  # metres; measured 4.0e-8


def test_a_zero_program_is_the_run_without_thrust_bit_for_bit():
    idle = ThrustSchedule((0.0, ORBIT_S), np.zeros((2, 2)))
    a = lj.simulate(P, 1, 0.3, -1.0, orbits=0.2)
    b = lj.simulate(P, 1, 0.3, -1.0, orbits=0.2, thrust=idle)
    assert np.array_equal(np.asarray(a.positions_m), np.asarray(b.positions_m))
    assert np.array_equal(np.asarray(a.velocities_m_s), np.asarray(b.velocities_m_s))
    np.testing.assert_array_equal(np.asarray(a.thrust_N), 0.0)


@pytest.mark.parametrize("mother", ["free", pytest.param("held", marks=pytest.mark.slow)])  # held: 2 s more
def test_the_jacobi_integral_changes_by_the_thrusts_work(mother):
    """A tangential ramp above the gravity gradient's torque spins the formation up from rest:
    ``J(t) - J(0)`` against the thrust's work ``int F.v dt / m`` by quadrature of the samples."""
    sched = ThrustSchedule(np.array([0.0, 0.25, 0.5]) * ORBIT_S, [(0.0, -500.0), (20.0, -500.0), (0.0, 0.0)])
    tr = lj.simulate(P, 1, 0.0, 0.0, orbits=0.6, thrust=sched, mother=mother, n_save=4001, rtol=1e-10, atol=1e-11)
    J = np.asarray(tr.jacobi_m2_s2(P))
    work = cumulative_trapezoid(np.asarray(tr.thrust_power_W).sum(1) / M, np.asarray(tr.t_s), initial=0.0)
    assert work[-1] > 3.0 * abs(J[0])  # the thrust's work is most of the energy
    resid = np.max(np.abs(J - J[0] - work))
    assert resid < 1e-5 * work[-1], (resid, work[-1])
    assert float(tr.spin_ratio[-1]) < -3.0  # spun up, the way the orbit turns (F_t < 0)


def test_a_force_below_the_gravity_gradients_torque_only_tilts_a_pendulum():
    """The rigid line's ``alpha'' = -3 sin(alpha) cos(alpha) + a_t`` (``a_t = F_t/(m Omega^2 L0)``,
    held mother) is a pendulum in ``V = (3/2) sin^2(alpha) - a_t alpha``: from rest at 0, a constant
    ``a_t < 3/2`` swings the line out to the turning point ``(3/2) sin^2(alpha) = a_t alpha`` and back."""
    a_t = 0.6
    small = lj.FormationParams(rest_length_m=100.0, axial_stiffness_N=2e4)  # kappa as P's; L0/r_O 100 times less
    unit = small.mass_kg * W**2 * small.rest_length_m
    sched = ThrustSchedule((0.0, 2.0 * ORBIT_S), [(0.0, a_t * unit)] * 2)
    tr = lj.simulate(small, 1, 0.0, 0.0, orbits=1.0, thrust=sched, mother="held")
    alpha = np.asarray(tr.angle_rad)
    turn = brentq(lambda x: 1.5 * math.sin(x) ** 2 - a_t * x, 0.1, 1.0)
    # measured 2.1e-4 off (the stretch, 1/kappa); with P's L0 = 10 km 1.5e-3 (the field beyond its linear part, L0/r_O)
    np.testing.assert_allclose([alpha.min(), alpha.max()], [0.0, turn], atol=5e-4)


def test_the_pwpf_turns_a_program_into_on_off_pulses_of_the_same_mean():
    """A constant command through the hard PWPF: pulses of exactly ``-F_on`` held between
    switches, on for the modulator's static duty cycle (the closed form of docs/model.md §8),
    and the pulsed run spins up as a continuous force of the pulses' mean does (the rigid line's
    invariant ``w`` of docs/model.md §12.1 once the thrust has stopped)."""
    T = 0.25 * ORBIT_S
    smooth = ThrustSchedule((0.0, T), [(0.0, -450.0)] * 2)  # above the gravity gradient's 1.5 m Omega^2 L0
    modulator = lj.pwpf.PWPF(time_constant_s=20.0)  # an orbit's modulator: pulses of tens of seconds
    pulsed = smooth.pulsed(modulator, on_force_N=600.0, sample_s=1.0)
    assert pulsed.interpolation == "hold" and pulsed.max_force_N == 600.0
    values = np.unique(np.asarray(pulsed.forces_N))
    assert set(values) <= {-600.0, 0.0}, values
    grid = np.arange(0.0, T, 0.5)
    mean = pulsed.evaluate(grid)[:, :, 1].mean()
    duty = float(lj.pwpf.static_characteristics(modulator, 0.75).duty_cycle)  # docs/model.md §8's closed form
    np.testing.assert_allclose(mean, -600.0 * duty, rtol=0.02)
    assert T <= pulsed.duration_s < T + 1.0  # the pulses end at the first sample from the program's end on
    np.testing.assert_array_equal(pulsed.evaluate([pulsed.duration_s, T + 10.0]), 0.0)
    steady = ThrustSchedule((0.0, T), [(0.0, -600.0 * duty)] * 2)  # the pulses' mean force, continuous
    a = lj.simulate(P, 1, 0.0, 0.0, orbits=0.3, thrust=steady, mother="held")
    b = lj.simulate(P, 1, 0.0, 0.0, orbits=0.3, thrust=pulsed, mother="held")
    assert bool(b.success)
    w = [float(equivalent_spin(tr.angle_rad[-1], tr.spin_ratio[-1])) for tr in (a, b)]  # coasting: w holds
    assert w[0] < -2.0, w  # spun up
    np.testing.assert_allclose(w[1], w[0], rtol=0.03)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2, bodies=(1, 3)), r"bodies must name .*\(S0, the mother, has none\), got \(1, 3\)"),
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2, bodies=(0,)), r"bodies must name distinct sub-satellites"),
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, float("nan"))] * 2), r"forces_N must be finite, got nan at knot 0"),
        (lambda: ThrustSchedule((0.0, 2.0, 1.0), [(0.0, 1.0)] * 3), r"times_s must be strictly increasing"),
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, 600.0)] * 2, max_force_N=500.0), r"force reaches 600 N, above max_force_N = 500"),
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, 1.0, 2.0)] * 2), r"forces_N must be one \(radial, tangential\) pair"),
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2, interpolation="cubic"), r"interpolation"),
        (lambda: ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2).pulsed(lj.pwpf.PWPF(temperature=0.1), 10.0, 0.1), r"hard PWPF"),
        (lambda: lj.RunOptions(thrust=ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2), beads=2), r"thrust pushes each sub-satellite"),
        (lambda: lj.RunOptions(thrust=(0.0, 1.0)), r"thrust must be a ThrustSchedule"),
        (lambda: lj.sweep(P, 1, [0.0], [1.0], thrust=ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2)), r"thrust .* diffrax path only"),
        (lambda: lj.poincare_map(P, 1, [0.0, 0.0, 0.0], model="full", thrust=ThrustSchedule((0.0, 1.0), [(0.0, 1.0)] * 2)), r"varies in time with thrust"),
    ],
)
def test_bad_thrust_is_a_one_line_error(make, match):
    with pytest.raises(ValueError, match=match) as info:
        make()
    assert "\n" not in str(info.value)
