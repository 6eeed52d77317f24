"""`simulate` / `simulate_dimensionless` against an independent reference (docs/model.md §1-§5).

The reference is scipy's DOP853 (rtol 1e-12) on a right-hand side written here, in SI,
straight from docs/model.md §1: three bodies, gravity + centrifugal in a cancellation-free form
derived here (``Omega^2 [d (1 - (1+s)^-3/2) - y e_y]``, ``d = r - R``, with
``1 - (1+s)^-3/2 = -expm1(-1.5 log1p(s))``), Coriolis, tension-only tethers. Nothing of
``ltsf_jax``'s right-hand side is imported for it.

What the numbers say (measured on the paper's parameters; see each test):

* No slack (pre-stretched start): `simulate` (Tsit5, rtol = atol = 1e-10) and DOP853
  agree to 8.9e-8 m (spinning) and 1.25e-6 m (pendulum) after a full orbit.
* Unstretched start (slack bounces), 0.1 orbit: 9.2e-5 m (spinning, dips 12 m below L0)
  and 4.4e-7 m (pendulum, touches L0 at each radial minimum).
* The tension switch caps the convergence order: with fixed steps, Tsit5's observed order
  is ~5 without slack and ~1.2-3.3 (mean 1.8) with slack, a step straddling ``d = L0``
  having an O(h^2) local error; softplus smoothing of 1e-4 strain restores ~5. Adaptive
  steps recover the asymptotic rate in accepted steps (error-vs-steps slope -5.6 with and
  without slack: the controller rejects its way through each switch) but at a 2e4 times
  larger error constant (3.0e-4 m vs 1.3e-8 m at rtol 1e-10); even two DOP853 runs at
  rtol 1e-12 and 1e-13 differ by 3.5e-6 m with slack instead of 4.4e-10 m without.
* Mother free, slack bounces, irregular case (theta0 = 0, omega0 = -1.6 Omega): the
  antisymmetric state is unstable (e-folding 0.0136 orbit, ~1.25 tether periods), so
  `simulate` at rtol 1e-10 and DOP853 at 1e-12 part: 0.43 mm at 0.1 orbit, 1 m at 0.20
  orbit, 5.1 m at a quarter orbit. With the mother held, the same start stays within 4 mm.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ltsf_jax as lj

KW = dict(rtol=1e-10, atol=1e-10, n_save=2001, max_steps=2**18)


# --------------------------------------------------------------------------------------
# Independent SI reference
# --------------------------------------------------------------------------------------
def make_rhs_si(params, mother_held=False):
    W, L0, rO = params.orbit_rate_rad_s, params.rest_length_m, params.orbit_radius_m
    W2, k_over_m = W * W, params.axial_stiffness_N / (params.mass_kg * L0)

    def rhs(t, Y):
        r, v = Y[:9].reshape(3, 3), Y[9:].reshape(3, 3)
        x, y, z = r[:, 0], r[:, 1], r[:, 2]
        s = (x * x + y * y + z * z - 2.0 * rO * z) / (rO * rO)
        k = -np.expm1(-1.5 * np.log1p(s))  # 1 - (1+s)^(-3/2)
        a = np.empty((3, 3))
        a[:, 0] = W2 * k * x + 2.0 * W * v[:, 2]
        a[:, 1] = W2 * (k - 1.0) * y
        a[:, 2] = W2 * k * (z - rO) - 2.0 * W * v[:, 0]
        for i in (1, 2):
            sep = r[i] - r[0]
            d = math.sqrt(sep @ sep)
            if d > L0:
                f = k_over_m * (d - L0) / d * sep
                a[i] -= f
                a[0] += f
        if mother_held:
            a[0] = 0.0
        return np.concatenate([v.ravel(), a.ravel()])

    return rhs


def reference(params, tr, *, mother_held=False, rtol=1e-12, atol=1e-9):
    """DOP853 from the trajectory's own t = 0 state, sampled at its times (SI)."""
    Y0 = np.concatenate([np.asarray(tr.positions_m[0]).ravel(), np.asarray(tr.velocities_m_s[0]).ravel()])
    t = np.asarray(tr.t_s)
    sol = solve_ivp(make_rhs_si(params, mother_held), (t[0], t[-1]), Y0, method="DOP853", t_eval=t, rtol=rtol, atol=atol)
    assert sol.success
    return sol.y[:9].T.reshape(-1, 3, 3), sol.y[9:].T.reshape(-1, 3, 3)


def spec_initial_state(params, situation, theta0, omega_ratio, d0=None):
    """docs/model.md §4 in SI: S0 at rest at the origin, S1 at d0 (sin a e_a + cos a e_b), S2 = -S1,
    v1 = omega0 d0 (cos a e_a - sin a e_b), v2 = -v1."""
    sit = lj.get_situation(situation)
    ea, eb = np.array(sit.e_a), np.array(sit.e_b)
    d0 = params.rest_length_m if d0 is None else d0
    w0 = omega_ratio * params.orbit_rate_rad_s
    r1 = d0 * (math.sin(theta0) * ea + math.cos(theta0) * eb)
    v1 = w0 * d0 * (math.cos(theta0) * ea - math.sin(theta0) * eb)
    return np.stack([0 * r1, r1, -r1]), np.stack([0 * v1, v1, -v1])


def tidal_si(params, r):
    W, rO = params.orbit_rate_rad_s, params.orbit_radius_m
    x, y, z = r
    s = (x * x + y * y + z * z - 2.0 * rO * z) / rO**2
    k = -math.expm1(-1.5 * math.log1p(s))
    return W * W * np.array([k * x, (k - 1.0) * y, k * (z - rO)])


def max_err(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max())


# --------------------------------------------------------------------------------------
# Initial conditions (docs/model.md §4)
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("situation", [1, 2, 3])
@pytest.mark.parametrize("theta0,omega", [(0.0, 0.0), (0.7, -2.5), (-1.2, 4.0)])
def test_unstretched_initial_state_is_spec4(params, situation, theta0, omega):
    model = lj.make_model(params.rho, params.kappa, situation)
    y0 = np.asarray(lj.initial_full(model, theta0, omega))
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    r, v = spec_initial_state(params, situation, theta0, omega)
    np.testing.assert_allclose(y0[0] * L0, r, rtol=0, atol=1e-12 * L0)
    np.testing.assert_allclose(y0[1] * L0 * W, v, rtol=0, atol=1e-12 * L0 * W)


@pytest.mark.parametrize("situation", [1, 2, 3])
@pytest.mark.parametrize("theta0,omega", [(0.0, 0.0), (0.4, -3.0), (-0.9, 2.0)])
def test_prestretch_is_static_radial_balance(params, situation, theta0, omega):
    """Pre-stretched d0: tension/m = d0 w0^2 + u . (tidal + Coriolis) at S1 (docs/model.md §4)."""
    model = lj.make_model(params.rho, params.kappa, situation)
    y0 = np.asarray(lj.initial_full(model, theta0, omega, True))
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    r1, v1 = y0[0, 1] * L0, y0[1, 1] * L0 * W
    d0 = np.linalg.norm(r1)
    r, v = spec_initial_state(params, situation, theta0, omega, d0)
    np.testing.assert_allclose(y0[0] * L0, r, rtol=0, atol=1e-9)
    np.testing.assert_allclose(y0[1] * L0 * W, v, rtol=0, atol=1e-12)
    u = r1 / d0
    coriolis = np.array([2 * W * v1[2], 0.0, -2 * W * v1[0]])
    outward = d0 * (omega * W) ** 2 + u @ (tidal_si(params, r1) + coriolis)
    tension = params.axial_stiffness_N / params.mass_kg * (d0 / L0 - 1.0)
    assert tension == pytest.approx(outward, rel=1e-10, abs=1e-15)


def test_prestretch_leaves_radial_mode_quiet(params):
    """Unstretched start: radial oscillation with an amplitude of the static stretch
    (peak-to-peak 7.1 m, radial start, mother held); pre-stretched: 0.06 m (the libration
    and Coriolis coupling only)."""
    un = lj.simulate(params, 1, 0.0, 0.0, orbits=0.25, mother="held", **KW)
    pre = lj.simulate(params, 1, 0.0, 0.0, orbits=0.25, mother="held", prestretch=True, **KW)
    assert np.ptp(np.asarray(un.tether_distances_m)) > 5.0
    assert np.ptp(np.asarray(pre.tether_distances_m)) < 0.1


# --------------------------------------------------------------------------------------
# The Trajectory object
# --------------------------------------------------------------------------------------
def test_trajectory_fields(params):
    tr = lj.simulate(params, 1, 0.2, -1.0, orbits=0.5, **KW)
    n = KW["n_save"]
    assert tr.t_s.shape == (n,) and tr.positions_m.shape == (n, 3, 3) and tr.velocities_m_s.shape == (n, 3, 3)
    assert tr.positions_m.dtype == jnp.float64
    assert bool(tr.success) and tr.result == diffrax.RESULTS.successful
    assert float(tr.t_s[0]) == 0.0
    assert float(tr.t_s[-1]) == pytest.approx(0.5 * params.orbital_period_s, rel=1e-14)
    assert int(tr.num_steps) > 0
    r, v = spec_initial_state(params, 1, 0.2, -1.0)
    np.testing.assert_allclose(np.asarray(tr.positions_m[0]), r, atol=1e-9)
    np.testing.assert_allclose(np.asarray(tr.velocities_m_s[0]), v, atol=1e-12)
    # Derived views.
    d = np.linalg.norm(np.asarray(tr.positions_m[:, 1:] - tr.positions_m[:, :1]), axis=-1)
    np.testing.assert_allclose(np.asarray(tr.tether_distances_m), d, rtol=1e-14)
    assert float(tr.angle_rad[0]) == pytest.approx(0.2, abs=1e-14)
    assert float(tr.spin_ratio[0]) == pytest.approx(-1.0, abs=1e-12)


def test_failed_solve_is_reported_not_raised(params):
    tr = lj.simulate(params, 1, 0.0, -3.0, orbits=1.0, rtol=1e-10, atol=1e-10, n_save=2001, max_steps=16)
    assert not bool(tr.success)
    assert tr.result != diffrax.RESULTS.successful


# --------------------------------------------------------------------------------------
# Bad inputs
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("situation", [0, 4, -1, 1.5, "x", None, float("nan")])
def test_unknown_situation(params, situation):
    with pytest.raises(ValueError, match="situation"):
        lj.simulate(params, situation, 0.0, 0.0)


@pytest.mark.parametrize("orbits", [0.0, -1.0, float("nan"), float("inf"), "abc"])
def test_bad_orbits(params, orbits):
    with pytest.raises(ValueError, match="orbits"):
        lj.simulate(params, 1, 0.0, 0.0, orbits=orbits)


@pytest.mark.parametrize("name", ["theta0", "omega_ratio"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), None])
def test_bad_initial_condition(params, name, bad):
    args = {"theta0": 0.0, "omega_ratio": 0.0, name: bad}
    with pytest.raises(ValueError, match=name):
        lj.simulate(params, 1, args["theta0"], args["omega_ratio"])
    with pytest.raises(ValueError, match=name):
        lj.simulate_dimensionless(params.groups, 1, args["theta0"], args["omega_ratio"])


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(model="bogus"), "model"),
        (dict(mother="bogus"), "mother"),
        (dict(control="bogus"), "control"),
        (dict(n_save=1), "n_save"),
        (dict(rtol=-1e-8), "rtol"),
        (dict(atol=float("nan")), "atol"),
        (dict(max_steps=0), "max_steps"),
        (dict(smoothing=-1e-6), "smoothing"),
        (dict(model="reduced", mother="free"), "mother"),
    ],
)
def test_bad_options(params, kwargs, name):
    with pytest.raises(ValueError, match=name):
        lj.simulate(params, 1, 0.0, 0.0, **kwargs)


def test_bad_inputs_in_dimensionless_entry(params):
    with pytest.raises(ValueError, match="orbits"):
        lj.simulate_dimensionless(params.groups, 1, 0.0, 0.0, orbits=-2.0)
    with pytest.raises(ValueError, match="situation"):
        lj.simulate_dimensionless(params.groups, 7, 0.0, 0.0)


# --------------------------------------------------------------------------------------
# Dimensionless form (docs/model.md §2)
# --------------------------------------------------------------------------------------
def _similar_params(params, mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=0.45):
    """A different SI system with the same groups (K_bar, L0_bar; r_bar = 1)."""
    l_r = rest_length_m / params.L0_bar
    return lj.FormationParams(
        mass_kg=mass_kg,
        rest_length_m=rest_length_m,
        axial_stiffness_N=params.K_bar * mass_kg * orbit_rate_rad_s**2 * l_r,
        orbit_rate_rad_s=orbit_rate_rad_s,
        mu_m3_s2=orbit_rate_rad_s**2 * l_r**3,
    )


# (theta0, omega_ratio, prestretch, orbits, tolerance in units of L0). The two SI sets have
# rho, kappa equal to 1-2 ulp; the solves then match to round-off (measured 9e-14 L0 over
# an orbit without slack, 3e-15 L0 over 0.1 orbit with slack). Over 0.25 orbit with slack
# bounces and the mother free, the ulp-level difference changes the step sequence (1338 vs
# 1361 steps) and the instability of test_mother_free_slack_... amplifies it to 2e-7 L0
# (2 mm): equal to integration tolerance, not to round-off.
SIMILARITY_CASES = [
    (0.0, -3.0, True, 1.0, 1e-11),
    (0.3, -0.5, False, 0.1, 1e-12),
    (0.3, -0.5, False, 0.25, 2e-6),
]


@pytest.mark.parametrize("theta0,omega,prestretch,orbits,tol", SIMILARITY_CASES)
def test_equal_groups_give_equal_dimensionless_trajectories(params, theta0, omega, prestretch, orbits, tol):
    other = _similar_params(params)
    for a, b in zip((params.r_bar, params.K_bar, params.L0_bar), (other.r_bar, other.K_bar, other.L0_bar)):
        assert a == pytest.approx(b, rel=1e-14)
    assert other.orbit_rate_rad_s != params.orbit_rate_rad_s and other.mass_kg != params.mass_kg
    t1 = lj.simulate(params, 1, theta0, omega, orbits=orbits, prestretch=prestretch, **KW)
    t2 = lj.simulate(other, 1, theta0, omega, orbits=orbits, prestretch=prestretch, **KW)
    assert bool(t1.success) and bool(t2.success)
    l1, l2 = params.reference_length_m, other.reference_length_m
    W1, W2 = params.orbit_rate_rad_s, other.orbit_rate_rad_s
    assert max_err(t1.t_s * W1, t2.t_s * W2) < 1e-12
    # Positions in units of l_r are ~1e-3 (L0_bar); compare in units of L0.
    scale = params.L0_bar
    assert max_err(t1.positions_m / l1, t2.positions_m / l2) < tol * scale
    assert max_err(t1.velocities_m_s / (W1 * l1), t2.velocities_m_s / (W2 * l2)) < 100 * tol * scale  # velocity errors carry the tether frequency, ~92 Omega


@pytest.mark.parametrize("theta0,omega,prestretch,orbits,tol", SIMILARITY_CASES)
def test_dimensionless_run_rescaled_equals_si_run(params, theta0, omega, prestretch, orbits, tol):
    """Measured: 1.1e-13 L0 (no slack, 1 orbit), 2.3e-15 L0 (slack, 0.1 orbit), 1.2e-7 L0
    (slack, 0.25 orbit, same amplification as above)."""
    tr = lj.simulate(params, 1, theta0, omega, orbits=orbits, prestretch=prestretch, **KW)
    dl = lj.simulate_dimensionless(params.groups, 1, theta0, omega, orbits=orbits, prestretch=prestretch, **KW)
    assert bool(dl.success)
    l_r, W, L0 = params.reference_length_m, params.orbit_rate_rad_s, params.rest_length_m
    assert max_err(dl.tau / W, tr.t_s) < 1e-12 * float(tr.t_s[-1])
    assert max_err(dl.positions * l_r, tr.positions_m) < tol * L0
    assert max_err(dl.velocities * (W * l_r), tr.velocities_m_s) < 100 * tol * L0 * W


# --------------------------------------------------------------------------------------
# Independent reference integrator
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "theta0,omega,pos_tol",
    [
        (0.0, -3.0, 1e-6),  # spinning; measured 8.9e-8 m (Tsit5 rtol 1e-10 vs DOP853 rtol 1e-12)
        (0.5, -0.5, 1e-5),  # pendulum; measured 1.25e-6 m
    ],
)
def test_matches_dop853_full_orbit_prestretched(params, theta0, omega, pos_tol):
    tr = lj.simulate(params, 1, theta0, omega, orbits=1.0, prestretch=True, **KW)
    d = np.asarray(tr.tether_distances_m)
    assert d.min() > params.rest_length_m  # no slack anywhere on this run
    P, V = reference(params, tr)
    assert max_err(tr.positions_m, P) < pos_tol
    assert max_err(tr.velocities_m_s, V) < pos_tol * params.tether_frequency_rad_s
    assert np.abs(P[:, 0]).max() > 1.0  # the mother is free and does move (tens of metres)


@pytest.mark.parametrize(
    "theta0,omega,half_tol,pos_tol",
    [
        # spinning, slack dips to 12 m below L0: the bounces amplify the rtol-1e-10 error
        # ~250x from 0.05 to 0.1 orbit. Measured 9.6e-6 / 2.4e-3 m (4.7e-6 / 1.2e-3 before a
        # round-off change of the gravity, 2026-12-16); DOP853 at 1e-12 vs 1e-13: 1.7e-4 m.
        (0.0, -3.0, 5e-5, 1e-2),
        (0.3, -0.5, 1e-5, 1e-5),  # pendulum, touches slack at each radial minimum; measured 2.2e-7 / 4.4e-7 m
    ],
)
def test_matches_dop853_short_horizon_unstretched(params, theta0, omega, half_tol, pos_tol):
    """Positions against DOP853 at 0.05 orbit (the first half of the saved times) and 0.1 orbit."""
    tr = lj.simulate(params, 1, theta0, omega, orbits=0.1, **KW)
    P, V = reference(params, tr)
    half = len(P) // 2 + 1
    assert max_err(tr.positions_m[:half], P[:half]) < half_tol
    assert max_err(tr.positions_m, P) < pos_tol


@pytest.mark.parametrize(
    "mother, solver, dtype, bound_m, bound_m_s",
    [("free", "tsit5", "float64", 1e-3, 1e-5), ("held", "tsit5", "float64", 1e-3, 1e-5),  # 12 in-plane / 2 x 4 held-pair
     ("free", "blanes_moan4", "float64", 1e-3, 1e-5),
     pytest.param("free", "tsit5", "float32", 0.2, 3e-3, marks=pytest.mark.slow),  # 9 s; float32's accuracy: test_float32
     pytest.param("held", "tsit5", "float32", 0.2, 3e-3, marks=pytest.mark.slow),
     pytest.param("free", "blanes_moan4", "float32", 0.2, 3e-3, marks=pytest.mark.slow)],
)
def test_sweep_final_state_matches_dop853(params, mother, solver, dtype, bound_m, bound_m_s):
    """The state where each batched run ends (`sweep`'s ``final_position``,
    ``final_velocity``, rebuilt from the loop's reduced layouts) against DOP853 from the
    same start: pre-stretched, taut starts of situation 1 over a quarter orbit, at the
    sweep's defaults (Tsit5 rtol 1e-8, float32: 1e-6; the splitting at 1024 steps per
    orbit). Measured (2026-12-18): float64 positions within 5.3e-6 / 2.9e-6 / 1.5e-4 m,
    velocities within 3.7e-7 / 1.2e-7 / 3.3e-7 m/s; float32 within 0.023 / 0.033 / 0.081 m
    and 5.4e-4 / 5.7e-4 / 9.9e-4 m/s (float32 resolves 1.2 mm of a 10 km tether). A wrong
    axis, body or unit is off by kilometres, and the free mother moves 30 m."""
    th, om = np.array([0.3, -0.6, 0.0]), np.array([-0.5, 0.4, -3.0])
    ds = lj.sweep(params, 1, th, om, paired=True, orbits=0.25, prestretch=True, mother=mother, solver=solver, dtype=dtype,
                  progress=False)
    assert np.all(ds.status.values == 0)
    np.testing.assert_allclose(ds.final_time.values, 0.5 * math.pi, rtol=1e-12)
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    model = lj.make_model(params.rho, params.kappa, 1)
    for k in range(th.size):
        y0 = np.asarray(lj.initial_full(model, th[k], om[k], True))
        Y0 = np.concatenate([(y0[0] * L0).ravel(), (y0[1] * L0 * W).ravel()])
        sol = solve_ivp(make_rhs_si(params, mother == "held"), (0.0, 0.5 * math.pi / W), Y0, method="DOP853", rtol=1e-12, atol=1e-9)
        pos, vel = sol.y[:9, -1].reshape(3, 3), sol.y[9:, -1].reshape(3, 3)
        point = ds.isel(point=k)
        assert float(np.abs(point.final_position.transpose("body", "axis").values * L0 - pos).max()) < bound_m
        assert float(np.abs(point.final_velocity.sel(body=["S0", "S1", "S2"], axis=["x", "y", "z"]).values * L0 * W - vel).max()) < bound_m_s
    s0_moved_m = float(np.abs(ds.final_position.sel(body="S0")).max()) * L0
    assert s0_moved_m > 10.0 if mother == "free" else s0_moved_m == 0.0


def test_mother_free_slack_trajectories_part_within_a_quarter_orbit(params):
    """Irregular case: the same start, two accurate integrators, metres apart at T/4.

    Measured (Tsit5 rtol 1e-10 vs DOP853 rtol 1e-12): 4.3e-4 m at 0.1 orbit, 0.68 m at
    0.2, 5.1 m at 0.25 (first above 1 mm at 0.105 orbit, 1 m at 0.202): growth by 1570
    in 0.1 orbit, an e-folding time of 0.0136 orbit (78 s, 1.25 tether periods). Tighter
    runs only delay it: Tsit5 at 1e-12 vs DOP853 at 1e-12 differ by 4 cm at 0.25 orbit,
    DOP853 at 1e-12 vs 1e-13 by 16 cm. Mother held, same start: 4.2e-3 m at 0.25 orbit.
    """
    th, w = 0.0, -1.6
    free = lj.simulate(params, 1, th, w, orbits=0.25, **KW)
    P, _ = reference(params, free)
    e = np.linalg.norm(np.asarray(free.positions_m) - P, axis=-1).max(axis=1)
    frac = np.asarray(free.t_s) / params.orbital_period_s
    assert np.asarray(free.tether_distances_m).min() < params.rest_length_m - 10.0  # real slack
    assert e[frac <= 0.1].max() < 1e-2
    assert e[-1] > 1.0
    # Exponential, not secular: two decades of growth between 0.1 and 0.2 orbit at least.
    i1, i2 = np.searchsorted(frac, 0.1), np.searchsorted(frac, 0.2)
    assert e[i2] > 100 * e[i1]
    held = lj.simulate(params, 1, th, w, orbits=0.25, mother="held", **KW)
    Ph, _ = reference(params, held, mother_held=True)
    assert max_err(held.positions_m, Ph) < 3e-2


# --------------------------------------------------------------------------------------
# Convergence order and the tension switch
# --------------------------------------------------------------------------------------
@eqx.filter_jit
def _fixed_step(model, y0, tau1, n):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, a: lj.full_vector_field(t, y, a)), diffrax.Tsit5(), 0.0, tau1, tau1 / n, y0,
        args=model, stepsize_controller=diffrax.ConstantStepSize(), max_steps=40000, saveat=diffrax.SaveAt(t1=True),
    ).ys[0]


def _observed_orders(params, prestretch, smoothing, Ns):
    """Self-convergence of fixed-step Tsit5 on the library's field, mother held,
    theta0 = 0, omega0 = -3 Omega, a quarter orbit: orders log2(e_N / e_2N)."""
    model = lj.make_model(params.rho, params.kappa, 1, mother="held", smoothing=smoothing)
    y0 = lj.initial_full(model, 0.0, -3.0, prestretch)
    tau1 = jnp.asarray(2 * math.pi * 0.25)
    ys = [np.asarray(_fixed_step(model, y0, tau1, jnp.asarray(float(n)))) for n in Ns]
    e = np.array([np.abs(ys[i] - ys[i + 1])[0].max() for i in range(len(Ns) - 1)]) * params.rest_length_m
    return e, np.log2(e[:-1] / e[1:])


def test_tension_switch_caps_convergence_order(params):
    """Fixed steps expose the order directly.

    Measured successive differences (m) and orders:
    no slack, N = 250..2000: 2.4e-5, 3.6e-7, 1.6e-8 m, orders 6.1, 4.5 (mean 5.3;
    round-off, 1e-10 m, is reached by N = 4000);
    slack, N = 1000..32000: 0.14, 0.061, 6.3e-3, 2.0e-3, 8.5e-4 m, orders 1.2, 3.3, 1.7,
    1.2 (mean 1.8): a step straddling ``d = L0`` has a local error O(h^2);
    slack with softplus smoothing 1e-4 strain, N = 1000..8000: 6.4e-5, 5.7e-7, 2.2e-8 m,
    orders 6.8, 4.7 (mean 5.8).
    """
    e, _ = _observed_orders(params, True, 0.0, [250, 500, 1000, 2000])
    smooth_order = math.log2(e[0] / e[-1]) / (len(e) - 1)
    assert smooth_order > 4.0, (e, smooth_order)
    e, _ = _observed_orders(params, False, 0.0, [1000, 2000, 4000, 8000, 16000, 32000])
    slack_order = math.log2(e[0] / e[-1]) / (len(e) - 1)
    assert slack_order < 2.5, (e, slack_order)
    assert e[-1] > 1e-4  # still 0.85 mm apart at 32000 steps per quarter orbit
    e, _ = _observed_orders(params, False, 1e-4, [1000, 2000, 4000, 8000])
    smoothed_order = math.log2(e[0] / e[-1]) / (len(e) - 1)
    assert smoothed_order > 4.0, (e, smoothed_order)


@pytest.mark.slow
def test_adaptive_error_vs_rtol_with_and_without_slack(params):
    """Adaptive Tsit5 against DOP853 (rtol 1e-13), mother held, a quarter orbit.

    Measured, rtol = atol in 1e-6 .. 1e-10 (accepted steps 201..1274 / 292..1574):
    no slack (pre-stretched spin): error 4.4e-4 .. 1.3e-8 m, slope vs rtol 1.13, vs
    accepted steps -5.6;
    slack (unstretched spin): error 4.1 m .. 3.0e-4 m, slope vs rtol 1.03, vs accepted
    steps -5.6 too: the controller finds each switch by rejected steps (not counted),
    so the asymptotic rate survives, but the error is 2e4 times larger at rtol 1e-10.
    The reference itself: DOP853 rtol 1e-12 vs 1e-13 differ by 4.4e-10 m (no slack) and
    3.5e-6 m (slack). (With n_save = 101 instead of 2001, the slack slope was -4.6.)
    """
    rtols = [1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
    out = {}
    for pre in (True, False):
        base = lj.simulate(params, 1, 0.0, -3.0, orbits=0.25, mother="held", prestretch=pre, **KW)
        P12, _ = reference(params, base, mother_held=True, rtol=1e-12, atol=1e-10)
        P13, _ = reference(params, base, mother_held=True, rtol=1e-13, atol=1e-10)
        rows = []
        for rt in rtols:
            tr = lj.simulate(params, 1, 0.0, -3.0, orbits=0.25, mother="held", prestretch=pre,
                             rtol=rt, atol=rt, n_save=KW["n_save"], max_steps=KW["max_steps"])
            rows.append((rt, int(tr.num_steps), max_err(tr.positions_m, P13)))
        out[pre] = (np.array(rows), max_err(P12, P13))
    smooth, slack = out[True][0], out[False][0]
    steps_slope = lambda r: np.polyfit(np.log(r[:, 1]), np.log(r[:, 2]), 1)[0]
    assert steps_slope(smooth) < -4.5
    assert slack[-1, 2] > 100 * smooth[-1, 2]
    assert out[False][1] > 1000 * out[True][1]


def test_a_trajectory_that_cannot_fit_in_memory_is_refused_at_once(params):
    with pytest.raises(ValueError, match=r"n_save = 1000000000 samples need ~.* of memory, more than half the"):
        lj.simulate(params, 1, 0.0, -1.0, orbits=0.01, n_save=10**9)
