"""Eccentric orbits (docs/model.md §9) against references written here.

- Kepler's equation and O's orbit against scipy: a root finder, and the two-body problem
  integrated in an inertial frame.
- `simulate` at e = 0.06 against the three bodies and their tethers integrated in an
  inertial frame (scipy DOP853 at rtol 1e-12, as positions relative to O on its Kepler
  orbit, in inertial axes), transformed to the local frame: a taut run (free mother), a
  run with slack (held mother).
- e = 0: the varying-frame terms vanish exactly; the circular results are unchanged.
- The stroboscopic map: the forced libration of a dumbbell (alpha = -e sin nu to first
  order in e), the libration multiplier on a circular orbit, det DS = 1, finite
  differences.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import ltsf_jax as lj
from ltsf_jax.physics.dynamics import full_vector_field
from ltsf_jax.physics.orbit import (
    eccentric_anomaly,
    frame_motion,
    kepler_iterations,
    mean_of_true,
    true_anomaly,
)
from ltsf_jax.solvers.assembly import run_model
from ltsf_jax.solvers.integrate import solve
from ltsf_jax.solvers.record import solve_config

P = lj.FormationParams()
MU, N = P.mu_m3_s2, P.orbit_rate_rad_s
A = (MU / N**2) ** (1.0 / 3.0)


def kepler_reference(t, e, nu0=0.0):
    """O's true anomaly, radius, and inertial position and velocity at times ``t`` (s),
    from Kepler's equation solved by bracketing (independent of `ltsf_jax.physics.orbit`)."""
    E0 = 2.0 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(nu0 / 2))
    M0 = E0 - e * math.sin(E0)
    out = []
    for ti in np.atleast_1d(t):
        M = M0 + N * ti
        k = math.floor((M + math.pi) / (2 * math.pi))
        Mw = M - 2 * math.pi * k
        E = brentq(lambda E: E - e * math.sin(E) - Mw, -math.pi - 1, math.pi + 1, xtol=1e-15) + 2 * math.pi * k
        x, y = A * (math.cos(E) - e), A * math.sqrt(1 - e * e) * math.sin(E)
        Edot = N / (1 - e * math.cos(E))
        vx, vy = -A * math.sin(E) * Edot, A * math.sqrt(1 - e * e) * math.cos(E) * Edot
        nu = math.atan2(y, x) + 2 * math.pi * round((M - math.atan2(y, x)) / (2 * math.pi))
        out.append((nu, math.hypot(x, y), np.array([x, y, 0.0]), np.array([vx, vy, 0.0])))
    return out


def local_axes(nu):
    """Columns: the local x (horizontal, along the motion), y (orbit normal, -h), z (to the
    Earth) in the inertial frame of `kepler_reference` (orbit in its x-y plane, h = +Z)."""
    c, s = math.cos(nu), math.sin(nu)
    return np.array([[-s, 0.0, -c], [c, 0.0, -s], [0.0, -1.0, 0.0]])


def frame_rate(nu, e):
    return N * (1 + e * math.cos(nu)) ** 2 / (1 - e * e) ** 1.5


def to_inertial(r_loc, v_loc, ref, e):
    nu, _, R, V = ref
    Ax = local_axes(nu)
    w = np.array([0.0, -frame_rate(nu, e), 0.0])
    return R + r_loc @ Ax.T, V + (v_loc + np.cross(w, r_loc)) @ Ax.T


def to_local(r_in, v_in, ref, e):
    nu, _, R, V = ref
    Ax = local_axes(nu)
    w = np.array([0.0, -frame_rate(nu, e), 0.0])
    r_loc = (r_in - R) @ Ax
    return r_loc, (v_in - V) @ Ax - np.cross(w, r_loc)


def inertial_reference(r0, v0, t_eval, e, *, held, nu0=0.0, rtol=1e-12, params=P):
    """Three bodies, tension-only tethers S0-S1, S0-S2 and the Earth's point-mass gravity in
    the inertial frame. Integrated as positions relative to O on its Kepler orbit (inertial
    axes, no rotating frame): ``rho_i'' = g(R_O + rho_i) - g(R_O) + tethers``, which keeps
    the tether's metre-scale strain well resolved; a held mother stays at O."""
    m, L0, EA = params.mass_kg, params.rest_length_m, params.axial_stiffness_N
    g = lambda r: -MU * r / np.linalg.norm(r, axis=-1, keepdims=True) ** 3

    def rhs(t, s):
        q, v = s[:9].reshape(3, 3), s[9:].reshape(3, 3)
        R = kepler_reference(t, e, nu0)[0][2]
        a = g(R + q) - g(R)
        for b in (1, 2):
            sep = q[b] - q[0]
            d = np.linalg.norm(sep)
            pull = EA * max(d / L0 - 1.0, 0.0) / m * sep / d
            a[b] -= pull
            a[0] += pull
        if held:
            a[0] = 0.0
        return np.concatenate([v.ravel(), a.ravel()])

    _, _, R0, V0 = kepler_reference(0.0, e, nu0)[0]
    s0 = np.concatenate([(r0 - R0).ravel(), (v0 - V0).ravel()])
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), s0, method="DOP853", rtol=rtol, atol=rtol * 1e-2, t_eval=t_eval)
    assert sol.success
    out = sol.y.T.reshape(-1, 2, 3, 3)
    for i, t in enumerate(t_eval):
        _, _, R, V = kepler_reference(t, e, nu0)[0]
        out[i, 0] += R
        out[i, 1] += V
    return out


# ------------------------------------------------------------------------------------
# O's orbit
# ------------------------------------------------------------------------------------
def test_kepler_equation_against_a_root_finder():
    for e in (0.0, 0.01, 0.05, 0.3, 0.5, 0.8, 0.89):  # the edges of KEPLER_ITERATIONS
        M = np.linspace(-3 * math.pi, 3 * math.pi, 1801)
        E = np.asarray(eccentric_anomaly(M, e, kepler_iterations(e)))
        Mw = M - 2 * math.pi * np.round(M / (2 * math.pi))
        ref = np.array([brentq(lambda x: x - e * math.sin(x) - mw, -4, 4, xtol=1e-15) for mw in Mw])
        assert np.max(np.abs(E - ref)) < 1e-13, e
        nu = np.asarray(true_anomaly(M, e))
        assert np.max(np.abs(np.asarray(mean_of_true(nu, e)) - Mw)) < 1e-12  # the inverse


def test_frame_motion_against_the_two_body_problem():
    """radius, true anomaly and their rates of O against Kepler's problem integrated in
    the inertial frame (not through Kepler's equation)."""
    e, nu0 = 0.1, 2.0
    (_, r0, R0, V0), = kepler_reference(0.0, e, nu0)
    T = 2 * math.pi / N
    t = np.linspace(0.0, 1.3 * T, 27)
    sol = solve_ivp(lambda _, s: np.concatenate([s[3:], -MU * s[:3] / np.linalg.norm(s[:3]) ** 3]), (0, t[-1]),
                    np.concatenate([R0, V0]), method="DOP853", rtol=1e-13, atol=1e-6, t_eval=t)
    R, V = sol.y[:3].T, sol.y[3:].T
    rho = A / P.rest_length_m
    o = frame_motion(jnp.asarray(t * N), e, mean_of_true(nu0, e), rho)
    nu_ref = np.unwrap(np.arctan2(R[:, 1], R[:, 0]))
    r = np.linalg.norm(R, axis=1)
    h = np.cross(R, V)[:, 2]
    wrap = lambda x: (x + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(wrap(np.asarray(o.nu) - nu_ref))) < 1e-9
    assert np.max(np.abs(np.asarray(o.r_O) * P.rest_length_m - r) / r) < 1e-11
    assert np.max(np.abs(np.asarray(o.nu_dot) * N - h / r**2) / N) < 1e-10
    assert np.max(np.abs(np.asarray(o.r_O_dot) * P.rest_length_m * N - np.sum(R * V, 1) / r)) < 1e-6  # m/s
    assert abs(r[0] - A * (1 - e * e) / (1 + e * math.cos(nu0))) < 1e-6 * A


# ------------------------------------------------------------------------------------
# the local-frame model against the inertial frame
# ------------------------------------------------------------------------------------
def _compare_with_inertial(traj, e, held, nu0=0.0, rtol=1e-12):
    t = np.asarray(traj.t_s)
    r_loc, v_loc = np.asarray(traj.positions_m), np.asarray(traj.velocities_m_s)
    refs = kepler_reference(t, e, nu0)
    r0, v0 = to_inertial(r_loc[0], v_loc[0], refs[0], e)
    ref = inertial_reference(r0, v0, t, e, held=held, nu0=nu0, rtol=rtol)
    err_r = err_v = 0.0
    for i, rf in enumerate(refs):
        rl, vl = to_local(ref[i, 0], ref[i, 1], rf, e)
        err_r = max(err_r, np.max(np.abs(rl - r_loc[i])))
        err_v = max(err_v, np.max(np.abs(vl - v_loc[i])))
    d = np.asarray(traj.tether_distances_m)
    return err_r, err_v, d.min() / P.rest_length_m


def test_taut_free_mother_against_inertial_frame():
    e = 0.06  # 0.068: the paper's orbit's perigee 100 km up, the lowest FormationParams takes
    p = lj.FormationParams(eccentricity=e)
    traj = lj.simulate(p, 1, 0.3, -1.0, orbits=0.2, prestretch=True, rtol=1e-11, atol=1e-11, n_save=41)
    err_r, err_v, dmin = _compare_with_inertial(traj, e, held=False)
    assert bool(traj.success) and dmin > 1.0  # taut throughout
    assert err_r < 1e-5 and err_v < 1e-7, (err_r, err_v)  # m, m/s (L0 = 10 km); measured 7e-8 m, 6e-9 m/s


def test_slack_held_mother_against_inertial_frame():
    """S1 and S2 thrown inwards at 0.3 Omega L0 from apogee: the tethers go slack and snap
    taut again, several times within the horizon."""
    e, nu0 = 0.06, math.pi
    p = lj.FormationParams(eccentricity=e)
    opts = lj.RunOptions(mother="held", true_anomaly0_rad=nu0, solver="dopri8", rtol=1e-12, atol=1e-12, max_steps=200000)
    model = run_model(p, 1, opts)
    y0 = lj.initial_full(model, 0.2, -0.5, True)
    u = y0[0, 1] / jnp.linalg.norm(y0[0, 1])
    y0 = y0.at[1, 1].add(-0.3 * u).at[1, 2].add(0.3 * u)
    tau1 = 2 * math.pi * 0.25
    sol = solve(model, y0, jnp.asarray(tau1), 101, solve_config(opts), reduced=False)
    L0, W = p.rest_length_m, p.orbit_rate_rad_s
    traj = lj.Trajectory(t_s=sol.ts / W, positions_m=sol.ys[:, 0] * L0, velocities_m_s=sol.ys[:, 1] * L0 * W, result=sol.result,
                         success=jnp.array(True), num_steps=sol.stats["num_accepted_steps"], orbit_rate_rad_s=W, length_unit_m=L0,
                         situation=lj.get_situation(1), model="full", eccentricity=e, true_anomaly0_rad=nu0)
    # the reference at rtol 1e-13: at 1e-12, SciPy 1.17's DOP853 strays by 5e-4 m through the bounces
    err_r, err_v, dmin = _compare_with_inertial(traj, e, held=True, nu0=nu0, rtol=1e-13)
    d = np.asarray(traj.tether_distances_m)[:, 0] / L0
    assert dmin < 0.99 and np.count_nonzero(np.diff(np.sign(d - 1.0))) >= 6  # slack, taut, slack, ...
    assert err_r < 1e-5 and err_v < 1e-6, (err_r, err_v)  # m, m/s; measured 6e-7 m, 3e-8 m/s


def test_batched_loop_matches_diffrax_path_on_an_eccentric_orbit():
    """The loop and the diffrax path end in the same state on an eccentric orbit (a taut,
    pre-stretched start: slack bounces would part any two integrators; measured 3e-12 L0)."""
    p = lj.FormationParams(eccentricity=0.06)
    opts = dict(orbits=0.25, rtol=1e-10, atol=1e-10, true_anomaly0_rad=1.0, prestretch=True)
    traj = lj.simulate(p, 1, 0.3, -1.0, **opts)
    diag = lj.diagnose(p, 1, 0.3, -1.0, **opts)
    assert np.max(np.abs(np.asarray(diag.final_position) - np.asarray(traj.positions_m[-1]) / p.rest_length_m)) < 1e-8
    assert np.isnan(float(diag.jacobi_drift))  # no Jacobi integral on an eccentric orbit
    held = lj.diagnose(p, 2, 0.3, -1.0, **opts)  # the held mother's reduced layout
    traj2 = lj.simulate(p, 2, 0.3, -1.0, **opts)
    assert np.max(np.abs(np.asarray(held.final_position) - np.asarray(traj2.positions_m[-1]) / p.rest_length_m)) < 1e-8


# ------------------------------------------------------------------------------------
# e = 0
# ------------------------------------------------------------------------------------
def test_varying_frame_terms_vanish_at_zero_eccentricity():
    """The eccentric field forced on at e = 0 equals the circular field (round-off)."""
    model = lj.make_model(P.rho, P.kappa, 1)
    forced = dataclasses.replace(model, eccentric=True, kepler_iterations=2)
    y = jax.random.normal(jax.random.PRNGKey(0), (2, 3, 3)) + jnp.zeros((2, 3, 3)).at[0, 1, 2].set(1.0)
    for tau in (0.0, 1.3, 40.0):
        a, b = full_vector_field(tau, y, model), full_vector_field(tau, y, forced)
        assert float(jnp.max(jnp.abs(a - b))) < 1e-13 * float(jnp.max(jnp.abs(a)))


@pytest.mark.slow  # 11 s; the e = 0 identity is the test above
def test_tiny_eccentricity_is_continuous_with_the_circular_run():
    kw = dict(orbits=0.25, prestretch=True, rtol=1e-10, atol=1e-10)
    t0 = lj.simulate(P, 1, 0.3, -1.0, **kw)
    t1 = lj.simulate(lj.FormationParams(eccentricity=1e-10), 1, 0.3, -1.0, **kw)
    assert bool(t0.success) and float(jnp.min(t0.tether_distances_m)) > P.rest_length_m  # taut: no slack to amplify round-off
    assert float(jnp.max(jnp.abs(t1.positions_m - t0.positions_m))) < 1e-3  # m
    assert run_model(lj.FormationParams(eccentricity=1e-10), 1, lj.RunOptions()).eccentric  # the Kepler frame's path ran


# ------------------------------------------------------------------------------------
# the stroboscopic map
# ------------------------------------------------------------------------------------
def test_stroboscopic_fixed_points_against_theory():
    """e = 0: the equilibrium, multipliers exp(±2 pi i w) with w the frequencies of the
    linearised field; e = 0.01: the forced libration alpha' = -e cos nu to O(e)."""
    orb0 = lj.stroboscopic_orbit(P, 1, 0.0, 0.0)
    model = lj.make_model(P.rho, P.kappa, 1, mother="held")
    x = orb0.state / jnp.array([P.rest_length_m, P.rest_length_m * N] * 2)
    Jf = jax.jacfwd(lambda v: lj.reduced_vector_field(0.0, v, model))(x)
    w = np.sort(np.abs(np.linalg.eigvals(np.asarray(Jf)).imag))[::2]  # libration, then the tether's radial mode
    lam = np.exp(2j * np.pi * w)
    got = np.asarray(orb0.multipliers)
    assert bool(orb0.converged) and bool(orb0.taut)
    for l in lam:
        assert np.min(np.abs(got - l)) < 1e-7
        assert np.min(np.abs(got - np.conj(l))) < 1e-7
    assert abs(w[0] - math.sqrt(3.0)) < 0.01  # the pitch libration of a dumbbell, sqrt(3) Omega
    e = 0.01
    orb = lj.stroboscopic_orbit(lj.FormationParams(eccentricity=e), 1, 0.0, 0.0)
    a_dot, b = float(orb.state[1]) / (P.rest_length_m * N), float(orb.state[2]) / P.rest_length_m
    assert bool(orb.converged) and abs(float(orb.state[0])) < 1e-6
    assert abs(a_dot / b - (-e)) < 0.05 * e  # alpha = -e sin nu: alpha'(perigee) = -e
    assert float(orb.determinant_error) < 1e-7 and float(orb.lambda_max) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.slow  # 25 s; det DS = 1 and the multipliers check DS in the default set
def test_stroboscopic_jacobian_against_finite_differences():
    p = lj.FormationParams(eccentricity=0.05)
    x0 = jnp.array([0.0, -0.5, 10003.6, 0.0])  # taut over the period: no kink for the differences to cross
    m = lj.stroboscopic_map(p, 1, x0, true_anomaly0_rad=0.7)
    assert bool(m.success)
    h = jnp.array([0.1, 1e-4, 0.1, 1e-4])  # m, m/s
    fd = []
    for k in range(4):
        dx = jnp.zeros(4).at[k].set(h[k])
        plus, minus = lj.stroboscopic_map(p, 1, jnp.stack([x0 + dx, x0 - dx]), true_anomaly0_rad=0.7).image
        fd.append((plus - minus) / (2 * h[k]))
    fd = jnp.stack(fd, axis=1)
    scale = jnp.abs(m.jacobian).max(axis=1, keepdims=True)
    assert float(jnp.max(jnp.abs(fd - m.jacobian) / scale)) < 1e-6


# ------------------------------------------------------------------------------------
# bad input, and analyses that need a circular orbit
# ------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [-0.1, 0.9, 1.2, float("nan"), "0.1"])
def test_bad_eccentricity(bad):
    with pytest.raises(ValueError, match="eccentricity"):
        lj.FormationParams(eccentricity=bad)
    with pytest.raises(ValueError, match="eccentricity"):
        lj.DimensionlessGroups(eccentricity=bad)


def test_analyses_that_need_a_circular_orbit_say_so():
    p = lj.FormationParams(eccentricity=0.05)
    with pytest.raises(ValueError, match="circular orbit.*stroboscopic"):
        lj.poincare_map(p, 1, jnp.array([0.0, 1e4, 0.0]))
    with pytest.raises(ValueError, match="circular orbit"):
        lj.periodic_orbit(p, 1, 0.0, -1.0)
    with pytest.raises(ValueError, match="circular orbit"):
        lj.poincare_points(p, 1, 0.0, -1.0)
    with pytest.raises(ValueError, match="blanes_moan4.*circular orbit"):
        lj.sweep(p, 1, [0.0], [-1.0], solver="blanes_moan4")
    with pytest.raises(ValueError, match="true_anomaly0_rad"):
        lj.RunOptions(true_anomaly0_rad=float("inf"))
    with pytest.raises(ValueError, match="eccentricity cannot be a parameter axis"):
        lj.sweep_to_store(P, 1, [0.0], [-1.0], "/tmp/never.zarr", param_axes={"eccentricity": [0.0, 0.1]})


@pytest.mark.slow  # 6 s; the eccentric loop runs in the default set above
def test_sweep_records_the_orbit():
    p = lj.FormationParams(eccentricity=0.05)
    ds = lj.sweep(p, 1, [0.0, 0.5], [-1.0, -3.0], orbits=0.5, true_anomaly0_rad=math.pi, progress=False)
    assert ds.attrs["param_eccentricity"] == 0.05 and ds.attrs["true_anomaly0_rad"] == pytest.approx(math.pi)
    assert np.all(np.asarray(ds["status"]) == 0) and np.all(np.isnan(np.asarray(ds["jacobi_drift"])))


def test_testbed_keeps_the_eccentricity_and_refuses_to_fly_it():
    from ltsf_jax.testbed.similarity import PAPER_TESTBED

    p = lj.FormationParams(eccentricity=0.05)
    tb = lj.testbed_for(p, **PAPER_TESTBED)
    assert tb.groups.eccentricity == 0.05  # a dimensionless group, kept by similarity
    with pytest.raises(ValueError, match="Testbed needs a circular orbit.*plant"):
        lj.Testbed(tb)


@pytest.mark.slow  # 25 s of compile and tangent flow
def test_chaos_indicators_follow_the_time_on_an_eccentric_orbit():
    """MEGNO on the time-periodic flow: small near the forced libration (a stable periodic
    orbit), large from a start in the irregular band of the e = 0.05 map."""
    p = lj.FormationParams(eccentricity=0.05)
    c = lj.chaos_indicators(p, 1, np.array([0.0, 0.0]), np.array([0.0, 1.5]), orbits=20, prestretch=True)
    assert bool(np.all(c.success))
    assert float(c.megno[0]) < 0.5 and float(c.megno[1]) > 4.0, c.megno
