"""Model physics (docs/model.md §1, §3, §5, §6): conservation, full vs reduced, theory limits, symmetry.

Everything is checked against quantities computed here, independently of the code under
test: the Jacobi integral is rebuilt in SI from the saved states with a potential derived
here (and checked against mpmath), frequencies are fitted from zero crossings of simulated
runs and compared with the rigid-dumbbell limits of docs/model.md §7 and with a linearisation of a
right-hand side written in this file.

All runs share one solver configuration (``KW``) so that each (situation, model, mother)
compiles once per test session.
"""

from __future__ import annotations

import math

import diffrax
import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest
from scipy.optimize import brentq

import ltsf_jax as lj
from ltsf_jax.physics import dynamics

KW = dict(rtol=1e-10, atol=1e-10, n_save=2001, max_steps=2**18)


# --------------------------------------------------------------------------------------
# Independent helpers
# --------------------------------------------------------------------------------------
def potential_si(params, r):
    """``U(r) - U(0)`` per unit mass (m^2/s^2) of gravity + centrifugal, cancellation-free.

    With ``q = |r|^2 - 2 r_O z``, ``s = q/r_O^2``, ``w = sqrt(1+s)`` and ``mu = Omega^2 r_O^3``:
    ``-mu/|r-R| + mu/r_O - Omega^2 (x^2 + z^2 - 2 r_O z)/2
      = Omega^2 [y^2/2 - r_O^2 (1/w - 1 + s/2)]`` and
    ``1/w - 1 + s/2 = (w-1)^2 (w+2)/(2w) = s^2 (w+2) / (2 w (1+w)^2)``.
    """
    W, rO = params.orbit_rate_rad_s, params.orbit_radius_m
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    q = x * x + y * y + z * z - 2.0 * rO * z
    s = q / rO**2
    w = np.sqrt(1.0 + s)
    return W**2 * (0.5 * y * y - q * q * (2.0 + w) / (2.0 * rO**2 * w * (1.0 + w) ** 2))


def jacobi_si(params, tr):
    """Jacobi integral per unit mass (m^2/s^2) from a Trajectory's SI states (docs/model.md §6)."""
    P, V = np.asarray(tr.positions_m), np.asarray(tr.velocities_m_s)
    L0 = params.rest_length_m
    d = np.linalg.norm(P[:, 1:] - P[:, :1], axis=-1)
    elastic = 0.5 * params.axial_stiffness_N / (params.mass_kg * L0) * np.sum(np.maximum(d - L0, 0.0) ** 2, axis=1)
    return 0.5 * np.sum(V * V, axis=(1, 2)) + potential_si(params, P).sum(axis=1) + elastic


def upward_crossings(t, s):
    i = np.nonzero((s[:-1] < 0.0) & (s[1:] >= 0.0))[0]
    return t[i] - s[i] * (t[i + 1] - t[i]) / (s[i + 1] - s[i])


def crossing_frequency(t, s):
    """Angular frequency from the first and last upward zero crossings (linear interpolation)."""
    c = upward_crossings(np.asarray(t), np.asarray(s))
    assert len(c) >= 4, len(c)
    return 2.0 * math.pi * (len(c) - 1) / (c[-1] - c[0])


def tidal_l0(r, rho):
    """Gravity + centrifugal in the L0 unit, written as ``Omega^2 [d (1 - (1+s)^-3/2) - y e_y]``
    with ``d = r - R`` and ``1 - (1+s)^-3/2 = -expm1(-1.5 log1p(s))`` (no cancellation)."""
    x, y, z = r
    s = (x * x + y * y + z * z - 2.0 * rho * z) / rho**2
    k = -math.expm1(-1.5 * math.log1p(s))
    return np.array([k * x, k * y - y, k * (z - rho)])


def held_rhs(X, rho, kappa, suppressed):
    """S1 alone, S0 fixed at the origin (L0 unit, tau = Omega t); optional ideal constraint."""
    r, v = X[:3], X[3:]
    d = math.sqrt(r @ r)
    a = tidal_l0(r, rho) + np.array([2.0 * v[2], 0.0, -2.0 * v[0]]) - kappa * max(d - 1.0, 0.0) * r / d
    if suppressed is not None:
        a[suppressed] = 0.0
    return np.concatenate([v, a])


def linear_frequencies(params, plane, suppressed):
    """Small-oscillation frequencies (units of Omega) of S1 about its radial equilibrium
    ``(0, 0, z_eq)``, mother held, from a central-difference Jacobian of `held_rhs`."""
    rho, kappa = params.rho, params.kappa
    z_eq = brentq(lambda z: tidal_l0(np.array([0.0, 0.0, z]), rho)[2] - kappa * (z - 1.0), 1.0, 1.1, xtol=1e-15)
    X0 = np.array([0.0, 0.0, z_eq, 0.0, 0.0, 0.0])
    J = np.zeros((6, 6))
    h = 1e-6
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        J[:, j] = (held_rhs(X0 + e, rho, kappa, suppressed) - held_rhs(X0 - e, rho, kappa, suppressed)) / (2 * h)
    idx = [plane[0], plane[1], 3 + plane[0], 3 + plane[1]]
    ev = np.linalg.eigvals(J[np.ix_(idx, idx)])
    assert np.abs(ev.real).max() < 1e-6  # a centre: purely imaginary pairs
    return np.sort(np.abs(ev.imag))[::2]


def hill_dumbbell_frequencies(kappa):
    """Linear Hill + elastic tether, S1 about S0 on the radial line (L0 unit):
    ``x'' = 2z' - 3x``, ``z'' = -2x' - (kappa - 3) dz`` gives
    ``lam^2 + (kappa + 4) lam + 3 (kappa - 3) = 0`` for ``lam = -w^2``."""
    b, c = kappa + 4.0, 3.0 * (kappa - 3.0)
    disc = math.sqrt(b * b - 4.0 * c)
    return math.sqrt(2.0 * c / (b + disc)), math.sqrt((b + disc) / 2.0)  # (libration, radial)


# --------------------------------------------------------------------------------------
def test_own_potential_helper_against_mpmath(params):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(20, 3)) * params.rest_length_m * 10.0 ** rng.uniform(-3, 0.5, (20, 1))
    got = potential_si(params, pts)
    W = params.orbit_rate_rad_s
    with mpmath.workdps(40):
        rO = mpmath.mpf(params.orbit_radius_m)
        mu = mpmath.mpf(W) ** 2 * rO**3

        def u(x, y, z):
            return -mu / mpmath.sqrt(x * x + y * y + (z - rO) ** 2) - mpmath.mpf(W) ** 2 * (x * x + (z - rO) ** 2) / 2

        ref = np.array([float(u(*map(mpmath.mpf, p)) - u(0, 0, 0)) for p in pts])
    assert np.all(np.abs(got - ref) <= 1e-14 * W**2 * np.sum(pts * pts, axis=1))


# --------------------------------------------------------------------------------------
# Jacobi integral (docs/model.md §6): conserved without control and with the ideal constraints
# --------------------------------------------------------------------------------------
# Drift max_t |J(t) - J(0)| over 10 orbits, in units of (Omega L0)^2 = 118.8 m^2/s^2,
# at rtol = atol = 1e-10 (KW). Measured: S1 spinning 1.8e-10, S1 pendulum 6.6e-11,
# S1 unstretched pendulum 2.6e-8, S2 spinning 1.6e-10, S2 pendulum 3.6e-11, S3 spinning
# 2.8e-10 (|J| itself is 3..10 in these units). At the package defaults (rtol 1e-8,
# atol 1e-9) the prestretched runs drift 6e-10 .. 1.6e-8, the unstretched S1 pendulum
# 3.6e-7 and an unstretched S3 spin (+3 Omega) 2.5e-6.
JACOBI_CASES = [
    # situation, theta0, omega_ratio, prestretch, bound, motion
    (1, 0.0, -3.0, True, 1e-8, "spinning"),
    (1, 0.5, -0.5, True, 1e-8, "pendulum"),
    (1, 0.5, 0.0, False, 1e-7, "pendulum, unstretched (slack touches)"),
    (2, 0.0, -3.0, True, 1e-8, "spinning"),
    (2, 0.5, -0.5, True, 1e-8, "pendulum"),
    (3, 0.0, -3.0, True, 1e-8, "spinning"),
]


@pytest.mark.parametrize("situation,theta0,omega,prestretch,bound,motion", JACOBI_CASES)
def test_jacobi_drift_ten_orbits(params, situation, theta0, omega, prestretch, bound, motion):
    tr = lj.simulate(params, situation, theta0, omega, orbits=10.0, prestretch=prestretch, **KW)
    assert bool(tr.success)
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    d = np.asarray(tr.tether_distances_m)
    assert d.min() >= 0.95 * L0  # no collapse: the case is what it claims to be
    if motion.startswith("spinning"):
        assert abs(float(tr.angle_rad[-1] - tr.angle_rad[0])) > 2 * math.pi
    else:
        assert np.abs(np.asarray(tr.angle_rad)).max() < math.pi / 2
    J = jacobi_si(params, tr)
    drift = np.abs(J - J[0]).max() / (W * L0) ** 2
    assert drift < bound, drift
    # The library's own Jacobi integral is the same function of the state.
    J_lib = np.asarray(tr.jacobi_m2_s2(params))
    assert np.abs(J_lib - J).max() < 1e-12 * (W * L0) ** 2 + 1e-12 * np.abs(J).max()
    if situation in (2, 3):  # the ideal constraint really keeps the motion in the plane
        axis = lj.get_situation(situation).suppressed_axis
        assert np.abs(np.asarray(tr.positions_m)[:, :, axis]).max() == 0.0
        assert np.abs(np.asarray(tr.positions_m)[:, 0]).max() == 0.0  # mother held


def test_jacobi_drift_shrinks_with_tolerance(params):
    """The drift is integration error, not a modelling defect: it falls with rtol."""
    kw = dict(KW, rtol=1e-8, atol=1e-8)
    loose = lj.simulate(params, 1, 0.5, -0.5, orbits=10.0, prestretch=True, **kw)
    tight = lj.simulate(params, 1, 0.5, -0.5, orbits=10.0, prestretch=True, **KW)
    d_loose = np.ptp(jacobi_si(params, loose))
    d_tight = np.ptp(jacobi_si(params, tight))
    assert d_tight < 0.3 * d_loose, (d_tight, d_loose)  # measured 7.8e-9 vs 6.4e-8 m^2/s^2


# --------------------------------------------------------------------------------------
# Mother held: full 18-state model vs reduced 4-state model (docs/model.md §5)
# --------------------------------------------------------------------------------------
# S1's equation is the same in both models once S0 is held; the runs differ only by the
# step sequences (the full model's error norm also sees S2). Measured over 2 orbits at
# rtol = atol = 1e-10, prestretched: |dS1| 1.2e-7 m (spinning), 5e-7..7e-7 m (pendulum),
# i.e. ~1e-11 L0; velocities 2e-9..7e-8 m/s.
# Situation 3 only spinning: without a fast spin its tether collapses (docs/model.md §7).
@pytest.mark.parametrize(
    "situation,theta0,omega", [(1, 0.0, -3.0), (1, 0.5, -0.5), (2, 0.0, -3.0), (2, 0.5, -0.5), (3, 0.0, -3.0)]
)
def test_full_and_reduced_agree_with_mother_held(params, situation, theta0, omega):
    full = lj.simulate(params, situation, theta0, omega, orbits=2.0, mother="held", prestretch=True, **KW)
    red = lj.simulate(params, situation, theta0, omega, orbits=2.0, model="reduced", prestretch=True, **KW)
    assert bool(full.success) and bool(red.success)
    F, R = np.asarray(full.positions_m), np.asarray(red.positions_m)
    FV, RV = np.asarray(full.velocities_m_s), np.asarray(red.velocities_m_s)
    assert np.all(F[:, 0] == 0.0)
    assert np.abs(F[:, 1] - R[:, 1]).max() < 2e-6
    assert np.abs(FV[:, 1] - RV[:, 1]).max() < 5e-7
    # The reduced trajectory fills S0 = 0 and S2 = -S1 by construction.
    assert np.all(R[:, 0] == 0.0) and np.all(R[:, 2] == -R[:, 1])


@pytest.mark.parametrize("situation", [1, 2])
def test_full_s2_is_reduced_run_from_mirrored_start(params, situation):
    """Exact gravity is not odd, so the full model's S2 is *not* -S1; it is the reduced
    model's S1 started at ``theta0 + pi`` (unstretched: then S2(0) = -S1(0) exactly).

    Measured over 0.25 orbit (slack bounces, rtol 1e-10): |S2 - mirrored| 2e-5 / 1.2e-5 m,
    |S1 - reduced| 3.5e-6 / 7.5e-6 m (situations 1 / 2), while |S1 + S2| reaches 10.5 / 13.5 m.
    """
    th, w = 0.3, -0.5
    full = lj.simulate(params, situation, th, w, orbits=0.25, mother="held", **KW)
    red = lj.simulate(params, situation, th, w, orbits=0.25, model="reduced", **KW)
    mir = lj.simulate(params, situation, th + math.pi, w, orbits=0.25, model="reduced", **KW)
    F = np.asarray(full.positions_m)
    assert np.abs(F[:, 1] - np.asarray(red.positions_m)[:, 1]).max() < 1e-3
    assert np.abs(F[:, 2] - np.asarray(mir.positions_m)[:, 1]).max() < 1e-3
    assert np.abs(F[:, 1] + F[:, 2]).max() > 1.0  # the reduced model's S2 = -S1 is approximate


# --------------------------------------------------------------------------------------
# Theory limits (docs/model.md §1, §7)
# --------------------------------------------------------------------------------------
def test_inplane_libration_frequency_situation1(params):
    """Small libration about the local vertical at ``sqrt(3) Omega`` (rigid dumbbell).

    Mother free (the situation's default). The formation is not exactly at equilibrium
    at the origin (gravity is not odd), so its centre drifts along-track (1.8 km in 5
    orbits) and the local vertical turns by ``X/r_O`` (2.6e-4 rad): the angle is taken
    against the local vertical at the centre of mass. Measured (A = 0.005 rad, 5 orbits):
    ``w/sqrt(3) - 1 = -2.6e-4``; against the elastic Hill dumbbell (Coriolis-coupled
    radial mode, `hill_dumbbell_frequencies`, ``sqrt(3)(1 - 3.5/kappa)``) with the
    pendulum amplitude correction ``(1 - A^2/4)``: -1.3e-5.
    """
    A = 0.005
    tr = lj.simulate(params, 1, A, 0.0, orbits=5.0, prestretch=True, **KW)
    P, W = np.asarray(tr.positions_m), params.orbit_rate_rad_s
    rel = P[:, 1] - P[:, 0]
    cm = P.mean(axis=1)
    angle = np.arctan2(rel[:, 0], rel[:, 2]) - np.arctan2(-cm[:, 0], params.orbit_radius_m - cm[:, 2])
    w = crossing_frequency(np.asarray(tr.t_s), angle) / W
    assert abs(w / math.sqrt(3.0) - 1.0) < 1e-3, w
    w_theory = hill_dumbbell_frequencies(params.kappa)[0] * (1.0 - A * A / 4.0)
    assert abs(w / w_theory - 1.0) < 5e-5, (w, w_theory)


def test_inplane_libration_frequency_situation1_mother_held(params):
    """With S0 held, S1 alone: linear theory with exact gravity (``held_rhs``) predicts
    1.73414 Omega (+1.2e-3 above sqrt(3): the O(L0/r_O) tidal curvature no longer cancels
    between S1 and S2). Measured agreement after the (1 - A^2/4) correction: 2e-8."""
    A = 0.005
    tr = lj.simulate(params, 1, A, 0.0, orbits=5.0, mother="held", prestretch=True, **KW)
    w = crossing_frequency(np.asarray(tr.t_s), np.asarray(tr.angle_rad)) / params.orbit_rate_rad_s
    w_lin = linear_frequencies(params, plane=(0, 2), suppressed=None)[0]
    assert abs(w / math.sqrt(3.0) - 1.0) < 2e-3
    assert abs(w / (w_lin * (1 - A * A / 4)) - 1.0) < 1e-6, (w, w_lin)


def test_out_of_plane_frequency_situation2(params):
    """Out-of-plane libration (situation 2, ideal constraint, mother held) at ``2 Omega``.

    Linear theory with exact gravity gives 2.00216 Omega (the held mother's O(L0/r_O)
    offset ``2 (1 + 0.75 L0/r_O)``); the elastic correction vanishes here (no Coriolis in
    the y-z plane). Measured: ``w/2 - 1 = 1.08e-3``, vs linear theory 3e-8.
    """
    A = 0.005
    tr = lj.simulate(params, 2, A, 0.0, orbits=5.0, prestretch=True, **KW)
    w = crossing_frequency(np.asarray(tr.t_s), np.asarray(tr.angle_rad)) / params.orbit_rate_rad_s
    assert abs(w / 2.0 - 1.0) < 2e-3, w
    w_lin = linear_frequencies(params, plane=(1, 2), suppressed=0)[0]
    assert abs(w_lin / 2.0 - 1.0 - 0.75 * params.L0_bar) < 1e-5
    assert abs(w / (w_lin * (1 - A * A / 4)) - 1.0) < 1e-6, (w, w_lin)


def test_tether_radial_frequency_mother_held(params):
    """Radial tether mode ``sqrt(EA/(m L0))`` with the mother held.

    Unstretched radial start (theta0 = 0, no spin): the tether oscillates between L0 and
    L0 + 7.14 m about its static stretch (2 x 3.57 m). Leading order 0.1 rad/s; the Coriolis
    coupling to the along-track libration lifts it to ``w^2 ~ kappa + 1`` (Hill quartic).
    Measured over 0.5 orbit (46 periods): ``w/sqrt(EA/(m L0)) - 1 = 6.0e-5``; vs the
    quartic 2.2e-7; vs the exact-gravity linearisation 7.3e-7.
    """
    tr = lj.simulate(params, 1, 0.0, 0.0, orbits=0.5, mother="held", **KW)
    d = np.asarray(tr.tether_distances_m)[:, 0]
    w = crossing_frequency(np.asarray(tr.t_s), d - 0.5 * (d.min() + d.max()))
    w_t = math.sqrt(params.axial_stiffness_N / (params.mass_kg * params.rest_length_m))
    assert abs(w / w_t - 1.0) < 2e-4, w / w_t - 1
    w_quartic = hill_dumbbell_frequencies(params.kappa)[1] * params.orbit_rate_rad_s
    assert abs(w / w_quartic - 1.0) < 2e-6, w / w_quartic - 1
    w_lin = linear_frequencies(params, plane=(0, 2), suppressed=None)[1] * params.orbit_rate_rad_s
    assert abs(w / w_lin - 1.0) < 2e-6
    # Amplitude: the unstretched start excites the mode by its static stretch (docs/model.md §4).
    stretch = 3.0 * params.rest_length_m / (params.kappa - 3.0)  # kappa (d-1) = 3 d
    assert d.max() - params.rest_length_m == pytest.approx(2 * stretch, rel=2e-2)


# --------------------------------------------------------------------------------------
# Symmetry: a symmetric start stays antisymmetric in the linearised field
# --------------------------------------------------------------------------------------
def hill_linear(x, y, z, rho):
    """Linearised gravity + centrifugal (Hill): ``(0, -y, 3 z)`` in units of Omega^2 L0 (odd)."""
    return jnp.zeros_like(x), -y, 3.0 * z


def _library_field_solver():
    """Adaptive Tsit5 on the library's full vector field, traced afresh (so that it sees
    whatever gravity `dynamics.tidal_components` is at the time of the first call)."""

    @jax.jit
    def run(model, y0, tau1):
        term = diffrax.ODETerm(lambda t, y, a: dynamics.full_vector_field(t, y, a))
        return diffrax.diffeqsolve(
            term, diffrax.Tsit5(), 0.0, tau1, None, y0, args=model,
            saveat=diffrax.SaveAt(ts=jnp.linspace(0.0, tau1, 41)),
            stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-9), max_steps=2**18,
        ).ys

    return lambda model, y0, orbits: np.asarray(run(model, y0, jnp.asarray(2.0 * math.pi * orbits)))


def test_linearised_field_keeps_antisymmetry(params, monkeypatch):
    """Library field with odd (linearised) gravity: S0 stays at the origin and S2 = -S1.

    Measured over 10 orbits, prestretched (no slack): |S0| <= 8.7e-9 m, |S1 + S2| <=
    1.7e-8 m (round-off). With slack bounces the antisymmetric state is *unstable*: a
    1e-9 m seed on S0 gives |S1 + S2| = 3.7e-6 m at 0.25 orbit and 0.3 m at 0.5 orbit
    (without a seed, XLA round-off alone reaches 0.4 m at 0.5 orbit and 1.2 m at one
    orbit): the mechanism that makes mother-free trajectories of two accurate integrators
    part (test_simulate). With the exact gravity, which is not odd, the asymmetry is
    physical: |S1 + S2| reaches 650 m within an orbit for the prestretched pendulum.
    """
    L0 = params.rest_length_m
    model = lj.make_model(params.rho, params.kappa, 1)
    monkeypatch.setattr(dynamics, "tidal_components", hill_linear)
    solve = _library_field_solver()
    for th, w in [(0.3, 0.0), (0.0, -3.0)]:
        ys = solve(model, lj.initial_full(model, th, w, True), 10.0) * L0
        assert np.abs(ys[:, 0, 0]).max() < 1e-7
        assert np.abs(ys[:, 0, 1] + ys[:, 0, 2]).max() < 1e-7
    # Slack start with a 1e-9 m seed: amplification.
    y0 = lj.initial_full(model, 0.3, -0.5, False).at[0, 0, 2].add(1e-9 / L0)
    ys = solve(model, y0, 1.0) * L0
    assert np.abs(ys[-1, 0, 1] + ys[-1, 0, 2]).max() > 1e-3
    monkeypatch.undo()
    ys = _library_field_solver()(model, lj.initial_full(model, 0.3, 0.0, True), 1.0) * L0
    assert np.abs(ys[:, 0, 1] + ys[:, 0, 2]).max() > 1.0


def test_vector_field_is_odd_only_with_linear_gravity(params, monkeypatch):
    """Pointwise: f(-P y) = -P f(y) (P swaps S1, S2) holds for the Hill field, and fails by
    the second-order tidal term, O(|r|^2 / r_O) (units Omega^2 L0), for the exact one."""
    model = lj.make_model(params.rho, params.kappa, 1)
    rng = np.random.default_rng(7)
    y = jnp.asarray(rng.normal(size=(2, 3, 3)) * np.array([1.0, 0.0, 1.0]))
    perm = lambda y: y[:, jnp.array([0, 2, 1])]
    lhs = dynamics.full_vector_field(0.0, -perm(y), model)
    rhs = -perm(dynamics.full_vector_field(0.0, y, model))
    quad = float(jnp.sum(y[0] ** 2, axis=-1).max()) / params.rho
    viol = float(jnp.abs(lhs - rhs).max())
    assert 0.1 * quad < viol < 30 * quad, (viol, quad)
    monkeypatch.setattr(dynamics, "tidal_components", hill_linear)
    lhs = dynamics.full_vector_field(0.0, -perm(y), model)
    rhs = -perm(dynamics.full_vector_field(0.0, y, model))
    assert float(jnp.abs(lhs - rhs).max()) < 1e-14
