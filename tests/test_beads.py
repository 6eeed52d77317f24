"""Tethers with mass as bead chains (docs/model.md §10): `simulate` against the bodies and
beads integrated in an inertial frame here, the massless limit, the tension along a
massive tether hanging on the local vertical against its closed form, the Jacobi integral,
and the refusals."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ltsf_jax as lj
from ltsf_jax.physics.beads import graph_vector_field
from ltsf_jax.physics.graph import bead_chain
from test_eccentric import MU, N, kepler_reference, to_inertial, to_local

P = lj.FormationParams()
M_KG = 2000.0  # a tenth of a satellite per tether


def chain_by_hand(beads, tether_kg, m=P.mass_kg, L=P.rest_length_m, EA=P.axial_stiffness_N):
    """The lumping of docs/model.md §10, written out: masses of S0, S1, S2 and the beads
    (each tether's from S0 outward), segments (near, far, rest length, EA)."""
    masses = [m, m, m] + [tether_kg / beads] * (2 * beads)
    segments = []
    for i in (0, 1):
        nodes = [0, *range(3 + i * beads, 3 + (i + 1) * beads), 1 + i]
        segments += [(a, b, L / (beads + 1), EA) for a, b in zip(nodes[:-1], nodes[1:])]
    return np.array(masses), segments


def inertial_chain(r0, v0, t_eval, masses, segments, rtol=1e-12, e=0.0, nu0=0.0, push=None):
    """Point masses joined by tension-only springs (a rest length, or a function of time) and
    the Earth's point-mass gravity, in the inertial frame, as positions relative to O on its Kepler orbit of eccentricity ``e``
    (inertial axes), starting at true anomaly ``nu0``; ``push(t, q)``: more forces on the bodies (N, (n, 3)), or none."""
    n = len(masses)
    g = lambda r: -MU * r / np.linalg.norm(r, axis=-1, keepdims=True) ** 3

    def rhs(t, s):
        q, v = s[: 3 * n].reshape(n, 3), s[3 * n :].reshape(n, 3)
        R = kepler_reference(t, e, nu0)[0][2]
        a = g(R + q) - g(R)
        for near, far, rest, ea in segments:
            rest = rest(t) if callable(rest) else rest  # a reel's length over time (test_reel)
            sep = q[far] - q[near]
            d = np.linalg.norm(sep)
            f = ea * max(d / rest - 1.0, 0.0) * sep / d
            a[near] += f / masses[near]
            a[far] -= f / masses[far]
        if push is not None:  # thrust (test_thrust)
            a += push(t, q) / np.asarray(masses)[:, None]
        return np.concatenate([v.ravel(), a.ravel()])

    R0, V0 = kepler_reference(0.0, e, nu0)[0][2:]
    s0 = np.concatenate([(r0 - R0).ravel(), (v0 - V0).ravel()])
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), s0, method="DOP853", rtol=rtol, atol=rtol * 1e-2, t_eval=t_eval)
    assert sol.success
    out = []
    for k, t in enumerate(t_eval):
        ref = kepler_reference(t, e, nu0)[0]
        q, v = sol.y[: 3 * n, k].reshape(n, 3) + ref[2], sol.y[3 * n :, k].reshape(n, 3) + ref[3]
        out.append(to_local(q, v, ref, e)[0])
    return np.array(out)


def test_simulate_with_beads_against_the_chain_integrated_in_an_inertial_frame():
    """Two beads per tether of a tenth of a satellite each, the mother free, a spin from an
    unstretched start: every body and bead within 1 µm of the inertial reference over 0.05 orbit."""
    p = lj.FormationParams(tether_mass_kg=M_KG)
    tr = lj.simulate(p, 1, 0.4, -1.5, orbits=0.05, beads=2, rtol=1e-11, atol=1e-12, n_save=6)
    masses, segments = chain_by_hand(2, M_KG)
    np.testing.assert_allclose(tr.masses_kg, masses, rtol=1e-15)
    assert [(a, b) for a, b, _, _ in tr.segments] == [(a, b) for a, b, _, _ in segments]
    np.testing.assert_allclose([s[2:] for s in tr.segments], [s[2:] for s in segments], rtol=1e-15)
    t = np.asarray(tr.t_s)
    r0, v0 = to_inertial(np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0]), kepler_reference(0.0, 0.0)[0], 0.0)
    ref = inertial_chain(r0, v0, t, masses, segments)
    err = np.max(np.abs(np.asarray(tr.positions_m) - ref))
    assert err < 1e-6, err  # metres; measured 4-5e-9
    assert float(np.max(tr.segment_tensions_N)) > 0.0  # the chain went taut
    movie = lj.plotting.animate(tr)  # drawn through its beads: one line per segment, the beads as dots
    lines = movie.figure.axes[0].lines
    assert len(lines) == len(segments) + 2 + 3 + 1  # segments, two trails, three satellites, the beads
    beads_at_start = np.asarray(tr.positions_m[0, 3:]) @ np.asarray(tr.situation.basis).T / 1e3  # km, in the plane
    np.testing.assert_allclose(lines[-1].get_xydata(), beads_at_start, atol=1e-12)


@pytest.mark.slow  # 6 s; the circular orbit's comparison runs in the default set, the eccentric frame's terms in test_eccentric
def test_simulate_with_beads_on_an_eccentric_orbit_against_the_inertial_chain():
    """The same chain on an orbit of eccentricity 0.05 from its apogee's side (true anomaly 2):
    every bead under the frame's eccentric terms, within 1 µm of the inertial reference over
    0.05 orbit."""
    e, nu0 = 0.05, 2.0
    p = lj.FormationParams(tether_mass_kg=M_KG, eccentricity=e)
    tr = lj.simulate(p, 1, 0.4, -1.5, orbits=0.05, beads=2, rtol=1e-11, atol=1e-12, n_save=6, true_anomaly0_rad=nu0)
    masses, segments = chain_by_hand(2, M_KG)
    t = np.asarray(tr.t_s)
    ref0 = kepler_reference(0.0, e, nu0)[0]
    r0, v0 = to_inertial(np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0]), ref0, e)
    ref = inertial_chain(r0, v0, t, masses, segments, e=e, nu0=nu0)
    err = np.max(np.abs(np.asarray(tr.positions_m) - ref))
    assert err < 1e-6, err  # metres; measured 4-5e-9


def test_the_graph_field_of_massless_tethers_is_the_full_model():
    """The bead-chain field on a graph without beads (three bodies, two segments) equals
    the full model's field at random states (mother free: S0 takes both reactions)."""
    rng = np.random.default_rng(3)
    y = jnp.asarray(rng.normal(size=(32, 2, 3, 3)) * 0.3 + np.array([0.0, 0.0, 1.0]))
    for mother in ("free",):
        model = lj.make_model(P.rho, P.kappa, 1, mother=mother)
        graph = bead_chain(None, (0.0, 0.0), 0)
        with_graph = lj.make_model(P.rho, P.kappa, 1, mother=mother, graph=graph)
        full = jax.vmap(lambda u: lj.full_vector_field(0.0, u, model))(y)
        chain = jax.vmap(lambda u: graph_vector_field(0.0, u, with_graph))(y)
        np.testing.assert_allclose(chain, full, rtol=1e-13, atol=1e-13)


@pytest.mark.slow  # 8 s, three compiled solves; the inertial comparison and the field's identity run in the default set
def test_the_massless_limit_converges_to_the_massless_tether():
    """S1's path over a tenth of an orbit approaches the massless run's in proportion to
    the tethers' mass (1 bead per tether; measured 18 mm at 1 %, 1.8 mm at 0.1 %)."""
    kw = dict(orbits=0.1, n_save=21, prestretch=True, max_steps=20_000)  # one budget: one compiled solve
    massless = np.asarray(lj.simulate(P, 1, 0.3, -1.0, **kw).positions_m[:, 1])
    gaps = []
    for ratio in (1e-2, 1e-3):
        p = lj.FormationParams(tether_mass_kg=ratio * P.mass_kg)
        gaps.append(float(np.max(np.abs(np.asarray(lj.simulate(p, 1, 0.3, -1.0, beads=1, **kw).positions_m[:, 1]) - massless))))
    assert 8 < gaps[0] / gaps[1] < 12 and gaps[0] < 0.05, gaps  # metres, on a 10 km tether


def hanging_tensions(beads, tether_kg):
    """The closed form of a chain hanging on the local vertical in equilibrium, in the
    linear gravity gradient ``3 Omega^2 z`` of a held mother: segment ``k``'s tension is the
    gradient's pull on everything beyond it, ``3 Omega^2 (m1 z1 + sum_{j >= k} m_b z_j)``,
    with the nodes at their unstretched places (the strain's correction is O(1e-4))."""
    L, m = P.rest_length_m, P.mass_kg
    z = L * np.arange(1, beads + 2) / (beads + 1)
    node_mass = np.array([tether_kg / beads] * beads + [m])
    return 3 * N**2 * np.cumsum((node_mass * z)[::-1])[::-1]


def test_the_tension_along_a_hanging_massive_tether_is_the_closed_form_and_stays():
    """Pre-stretched start on the local vertical (theta0 = 0, at rest), mother held, 8 beads of
    a tether of a tenth of a satellite: the start's tensions are the closed form's (and the
    continuous tether's, ``3 Omega^2 (m1 L + lambda (L^2 - s^2)/2)``, to the lumping's
    O(1/beads)); over a quarter orbit the mean tension stays the start's."""
    p = lj.FormationParams(tether_mass_kg=M_KG)
    tr = lj.simulate(p, 1, 0.0, 0.0, orbits=0.25, beads=8, mother="held", prestretch=True, n_save=51)
    T = np.asarray(tr.segment_tensions_N)[:, :9]  # the tether S0-S1, from S0 outward
    closed = hanging_tensions(8, M_KG)
    np.testing.assert_allclose(T[0], closed, rtol=2e-3)
    s = P.rest_length_m * (np.arange(9) + 0.5) / 9  # segment midpoints
    continuous = 3 * N**2 * (P.mass_kg * P.rest_length_m + M_KG / P.rest_length_m * (P.rest_length_m**2 - s**2) / 2)
    assert np.max(np.abs(T[0] / continuous - 1)) < 0.01
    assert T[0, 0] / T[0, -1] == pytest.approx(1 + M_KG / (2 * P.mass_kg), rel=0.01)  # the root carries half the tether more
    np.testing.assert_allclose(T.mean(axis=0), T[0], rtol=1e-3)


@pytest.mark.slow  # 4 s; the inertial comparison runs in the default set
def test_the_jacobi_integral_is_conserved_with_beads():
    p = lj.FormationParams(tether_mass_kg=M_KG)
    tr = lj.simulate(p, 1, 0.3, -2.0, orbits=0.1, beads=2, prestretch=True, n_save=21)
    J = np.asarray(tr.jacobi_m2_s2(p))
    assert bool(tr.success) and np.max(np.abs(J - J[0])) < 1e-7 * abs(J[0]), np.max(np.abs(J - J[0])) / abs(J[0])


def test_the_batched_loop_with_beads_against_the_simulated_trajectory():
    """`diagnose` with 2 beads per tether (the default splitting, and Tsit5) against the
    diagnostics read off `simulate`'s densely saved trajectory (itself checked against the
    inertial chain above): a spin from the unstretched start whose segments go slack and
    taut again, the mother free, a tenth of an orbit (beyond, slack bounces make the two
    solves part by a metre by 0.2 orbit, as any two solves of this sensitive motion do).
    The slack measure is the tethers' own: the share of the time with any segment shorter than its rest length."""
    p = lj.FormationParams(tether_mass_kg=M_KG)
    kw = dict(orbits=0.1, beads=2)
    tr = lj.simulate(p, 1, 0.4, 1.0, n_save=2001, rtol=1e-10, atol=1e-11, **kw)
    L = P.rest_length_m
    d = np.linalg.norm(np.asarray(tr.positions_m[:, 1:3] - tr.positions_m[:, :1]), axis=-1) / L
    slack = np.any(np.asarray(tr.segment_strains) < 0.0, axis=1)
    alpha = np.asarray(tr.angle_rad)
    assert 0.1 < slack.mean() < 0.9  # slack and taut in turn
    split = lj.diagnose(p, 1, 0.4, 1.0, **kw)
    tsit5 = lj.diagnose(p, 1, 0.4, 1.0, solver="tsit5", rtol=1e-10, atol=1e-11, **kw)
    # Tsit5 to its tolerance (the loop sees every step, the samples may miss a minimum by 5e-4);
    # the splitting's step h omega_max = 1.5 resolves the chain's fastest waves coarsely
    for diag, dist_tol, angle_tol, slack_tol in ((tsit5, 5e-4, 1e-6, 0.01), (split, 2e-4, 2e-5, 0.03)):
        assert int(diag.status) == 0
        for got, sampled in ((diag.min_distance_01, d[:, 0].min()), (diag.min_distance_02, d[:, 1].min())):
            assert sampled - dist_tol < float(got) < sampled + (1e-6 if diag is tsit5 else dist_tol)
        assert float(diag.max_abs_angle) == pytest.approx(np.abs(alpha).max(), abs=angle_tol)
        assert float(diag.slack_fraction) == pytest.approx(slack.mean(), abs=slack_tol)
    # the splitting's step, by hand (docs/model.md §10): a bead of M/2 between two segments of
    # EA/(L/3) is the fastest body, omega_max^2 = 2 kappa (3 + 3)/(0.1/2), at h omega_max = 1.5
    steps_per_orbit = 1024 * math.ceil(2 * math.pi * math.sqrt(2 * P.kappa * 6 / 0.05) / 1.5 / 1024)
    assert int(split.num_steps) == math.ceil(0.1 * steps_per_orbit)


@pytest.mark.parametrize("make, match", [
    (lambda: lj.FormationParams(tether_mass_kg=-1.0), "tether_mass_kg must be finite and >= 0"),
    (lambda: lj.FormationParams(tether_mass_kg=(1.0, math.nan)), r"tether_mass_kg\[1\] must be finite and >= 0"),
    (lambda: lj.RunOptions(beads=-1), "beads must be an integer >= 0"),
    (lambda: lj.RunOptions(beads=2.5), "beads must be an integer >= 0"),
    (lambda: lj.RunOptions(beads=1000), r"beads must be in \[0, 256\]"),
    (lambda: lj.RunOptions(beads=2, model="reduced"), "which the reduced 4-state model does not have"),
    (lambda: lj.simulate(P, 1, 0.0, -1.0, beads=2), "beads = 2 needs a mass on both tethers"),
    (lambda: lj.simulate(lj.FormationParams(tether_mass_kg=(10.0, 0.0)), 1, 0.0, -1.0, beads=2), "needs a mass on both"),
    (lambda: lj.simulate(lj.FormationParams(tether_mass_kg=10.0), 1, 0.0, -1.0), "needs beads >= 1"),
    (lambda: lj.sweep(lj.FormationParams(tether_mass_kg=10.0), 1, [0.0], [-1.0], beads=2, dtype="float32"), "float64"),
    (lambda: lj.diagnose(lj.FormationParams(tether_mass_kg=10.0), 1, 0.0, -1.0, beads=2, steps_per_orbit=4096),
     r"steps_per_orbit = 4096 steps the tethers' fastest mode .* use steps_per_orbit >= \d+"),
    (lambda: lj.critical_omega(lj.FormationParams(tether_mass_kg=10.0), 1, beads=2), "method='bisection'"),
    (lambda: lj.periodic_orbit(lj.FormationParams(tether_mass_kg=10.0), 1, 0.0, -1.0, beads=2), "beads"),
])
def test_bad_bead_settings_are_one_line_errors(make, match):
    with pytest.raises(ValueError, match=match) as err:
        make()
    assert "\n" not in str(err.value)


@pytest.mark.slow  # 8 s, a compiled map; the loop with beads runs in the default set (against the simulated trajectory)
def test_maps_and_stores_with_beads_from_the_command_line(tmp_path, capsys):
    """``ltsf domain --tether-mass-kg --beads``: the map records its beads, solver and steps
    (the splitting at the chain's step by default), a store resumes with the same flags and
    refuses other beads before computing."""
    import xarray as xr

    from ltsf_jax.interface import cli

    store = str(tmp_path / "beads.zarr")
    flags = ["domain", "--orbits", "0.01", "--theta0=-1:1:2", "--omega=-3:3:2", "--quiet", "--tether-mass-kg", "2000", "--beads", "1"]
    assert cli.main([*flags, "--store", store]) == 0
    ds = xr.open_zarr(store)
    assert ds.attrs["beads"] == 1 and ds.attrs["param_tether_mass_kg"] == 2000.0
    assert ds.attrs["solver"] == "blanes_moan4" and ds.attrs["steps_per_orbit"] > 1024
    assert int((ds["status"] == 0).sum()) == 4
    capsys.readouterr()
    assert cli.main([*flags, "--store", store]) == 0
    assert "nothing to compute" in capsys.readouterr().out
    assert cli.main([*flags[:-1], "2", "--store", store]) == 2
    assert "--beads 1 (this run: 2)" in capsys.readouterr().err
