"""Out of the plane (docs/model.md §4, §5.1, §6.2): tilted starts against the three bodies
integrated in 3-D in an inertial frame, the tilt's diagnostics, the refusals, and the
out-of-plane multipliers of in-plane periodic orbits against finite differences of an
inertial-frame flow written here and against the rigid line's Hill equation."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk
from test_eccentric import A, MU, N, inertial_reference, kepler_reference, to_inertial, to_local

import ltsf_jax as lj
from ltsf_jax.physics.dynamics import full_vector_field, line_to_full, line_vector_field, make_model


@pytest.mark.parametrize("situation, mother, control", [(1, "free", "ideal"), (2, "held", "none")])
def test_a_tilted_start_against_the_inertial_frame(situation, mother, control):
    """From a start tilted 0.05 rad out of the plane and turning out of it at 0.02 Omega,
    `simulate` (rotating frame, L0 unit) and DOP853 on the three bodies in the inertial
    frame (their own right-hand side) agree within 1 mm over 0.3 orbit (measured 2e-8 m); the tilt is the
    one asked for at the start and moves on its own after it."""
    p = lj.FormationParams()
    W = p.orbit_rate_rad_s
    tr = lj.simulate(p, situation, 0.3, -1.0, orbits=0.3, prestretch=True, mother=mother, control=control,
                     tilt0_rad=0.05, tilt_rate0=0.02, rtol=1e-11, atol=1e-11, n_save=31)
    assert bool(tr.success)
    tilt = np.asarray(tr.tilt_rad)
    assert tilt[0] == pytest.approx([0.05, -0.05], abs=1e-12)  # S0->S2 points the other way
    assert np.abs(np.abs(tilt[-1]) - 0.05).max() > 1e-3
    t = np.asarray(tr.t_s)
    refs = kepler_reference(t, 0.0)
    r0, v0 = to_inertial(np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0]), refs[0], 0.0)
    ref = inertial_reference(r0, v0, t, 0.0, held=mother == "held", rtol=1e-12)
    err = max(np.abs(to_local(ref[i, 0], ref[i, 1], refs[i], 0.0)[0] - np.asarray(tr.positions_m[i])).max()
              for i in range(t.size))
    assert err < 1e-3, err  # m
    # the tilted start's velocity: in-plane spin omega0 about the line's normal plus the out-of-plane rate
    rel_v = np.asarray(tr.velocities_m_s[0, 1] - tr.velocities_m_s[0, 0]) / (p.rest_length_m * W)
    d = np.linalg.norm(np.asarray(tr.positions_m[0, 1] - tr.positions_m[0, 0])) / p.rest_length_m
    assert np.linalg.norm(rel_v) / d == pytest.approx(math.hypot(1.0, 0.02), rel=1e-12)


def test_tilts_that_make_no_sense_are_refused():
    p = lj.FormationParams()
    for kw, match in [
        (dict(tilt0_rad=1.6), r"tilt0_rad must lie in the open interval \(-pi/2, pi/2\)"),
        (dict(tilt0_rad=float("nan")), "tilt0_rad must be finite"),
        (dict(tilt_rate0=float("inf")), "tilt_rate0 must be finite"),
        (dict(tilt0_rad=0.1, model="reduced"), "the reduced 4-state model does not have"),
    ]:
        with pytest.raises(ValueError, match=match):
            lj.RunOptions(**kw)
    with pytest.raises(ValueError, match="the ideal control holds at zero.*use control='none'"):
        lj.simulate(p, 2, 0.0, -1.0, orbits=0.1, tilt0_rad=0.1)
    with pytest.raises(ValueError, match="cannot start out of the plane"):
        tb = lj.testbed_for(p, mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=0.45)
        lj.testbed.simulate_testbed(tb, 1, 0.0, -1.0, orbits=0.1, tilt0_rad=0.1)


@pytest.mark.slow  # 15 s; the tilted start against the inertial frame and the multipliers run in the default set
def test_a_sweep_records_how_far_each_run_left_the_plane(params):
    """``max_tilt``: the loop's largest tilt over every step; against the trajectory's tilt
    sampled densely (a lower bound, within 1e-3 of it), 0 exactly for an in-plane sweep,
    and the flag of `left_the_plane` at a threshold."""
    th, om = np.array([0.0, 0.4]), np.array([-0.5, -2.5])
    kw = dict(orbits=1.0, paired=True, progress=False, prestretch=True)
    flat = lj.sweep(params, 1, th, om, **kw)
    assert np.all(flat.max_tilt.values == 0.0) and flat.attrs["tilt0_rad"] == 0.0
    ds = lj.sweep(params, 1, th, om, tilt0_rad=1e-3, **kw)
    assert ds.attrs["tilt0_rad"] == 1e-3 and np.all(ds.max_tilt.values >= 1e-3 - 1e-15)
    for k in range(th.size):
        tr = lj.simulate(params, 1, th[k], om[k], orbits=1.0, prestretch=True, tilt0_rad=1e-3, n_save=4001)
        sampled = float(np.abs(np.asarray(tr.tilt_rad)).max())
        assert sampled <= float(ds.max_tilt[k]) * (1 + 1e-6) and float(ds.max_tilt[k]) < sampled * (1 + 1e-3)
    assert not np.any(lj.left_the_plane(ds.max_tilt, 0.1)) and np.all(lj.left_the_plane(ds.max_tilt, 1e-4))
    with pytest.raises(ValueError, match="threshold_rad must lie in"):
        lj.left_the_plane(ds.max_tilt, 2.0)


def test_the_line_model_is_the_full_model_with_the_mother_held_and_s2_mirrored():
    """At tilted states, S1's acceleration in the line model equals the full model's with
    the mother held and no control (S2 = -S1 there); in the orbital plane its
    out-of-plane component vanishes (the plane is invariant)."""
    rng = np.random.default_rng(1)
    s = rng.normal(size=(64, 6)) * 0.3 + np.array([0.2, 0.1, 1.0, 0.0, 0.0, 0.0])
    for sit in (1, 2, 3):
        model = make_model(1.1e-3, 8400.0, sit, mother="held", control="none")
        line = np.asarray(jax.vmap(lambda u: line_vector_field(0.0, u, model))(s))
        full = np.asarray(jax.vmap(lambda u: full_vector_field(0.0, line_to_full(u), model))(s))
        np.testing.assert_allclose(line[:, 3:], full[:, 1, 1], rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(line[:, :3], s[:, 3:])
    flat = s.copy()
    flat[:, [1, 4]] = 0.0
    model = make_model(1.1e-3, 8400.0, 1, mother="held", control="none")
    assert np.all(np.asarray(jax.vmap(lambda u: line_vector_field(0.0, u, model))(flat))[:, 4] == 0.0)


def held_mother_flow(r1, v1, T, *, rtol=1e-12):
    """S1 on its tether to a mother held on the circular orbit, in the inertial frame (its
    position relative to O, inertial axes), from local-frame states ``r1, v1`` (rows) to
    the local-frame states after ``T`` seconds. Point-mass gravity, tension-only tether."""
    m, L0, EA = P.mass_kg, P.rest_length_m, P.axial_stiffness_N
    ref0 = kepler_reference(0.0, 0.0)[0]
    k = r1.shape[0]

    def rhs(t, y):
        q, v = y[: 3 * k].reshape(k, 3), y[3 * k :].reshape(k, 3)
        R = A * np.array([math.cos(N * t), math.sin(N * t), 0.0])
        g = lambda r: -MU * r / np.linalg.norm(r, axis=-1, keepdims=True) ** 3
        d = np.linalg.norm(q, axis=-1, keepdims=True)
        acc = g(R + q) - g(R) - EA / m * np.maximum(d / L0 - 1.0, 0.0) * q / d
        return np.concatenate([v.ravel(), acc.ravel()])

    rel = [to_inertial(r, v, ref0, 0.0) for r, v in zip(r1, v1)]
    y0 = np.concatenate([np.ravel([r - ref0[2] for r, _ in rel]), np.ravel([v - ref0[3] for _, v in rel])])
    sol = solve_ivp(rhs, (0.0, T), y0, method="DOP853", rtol=rtol, atol=1e-6)
    assert sol.success
    refT = kepler_reference(T, 0.0)[0]
    q, v = sol.y[: 3 * k, -1].reshape(k, 3), sol.y[3 * k :, -1].reshape(k, 3)
    return [to_local(qi + refT[2], vi + refT[3], refT, 0.0) for qi, vi in zip(q, v)]


P = lj.FormationParams()


@pytest.mark.slow  # 12 s; the multipliers against the rigid line run in the default set
def test_out_of_plane_jacobian_against_finite_differences_of_an_inertial_flow():
    """At the periodic orbits of omega0/Omega = -1.5 (out-of-plane unstable) and -2.5
    (elliptic), `out_of_plane_jacobian` against central differences (1 m, 1 mm/s) of
    the held-mother flow integrated in the inertial frame over one period: agreement
    to 1e-5 in the internal unit (measured 9e-7); det M = 1."""
    W = P.orbit_rate_rad_s
    po = lj.periodic_orbit(P, 1, np.zeros(2), np.array([-1.5, -2.5]))
    assert np.all(np.asarray(po.converged)) and np.all(np.asarray(po.taut))
    for k in range(2):
        dvx, z, dz = np.asarray(po.point[k])
        h = np.array([1.0, 1e-3])  # m, m/s
        r = np.tile([0.0, 0.0, z], (4, 1))
        v = np.tile([dvx, 0.0, dz], (4, 1))
        r[:2, 1] = [h[0], -h[0]]
        v[2:, 1] = [h[1], -h[1]]
        ends = held_mother_flow(r, v, float(po.period_s[k]))
        yT = np.array([[e[0][1], e[1][1]] for e in ends])  # (y, y') after one period
        fd = np.stack([(yT[0] - yT[1]) / (2 * h[0]), (yT[2] - yT[3]) / (2 * h[1])], axis=1)
        M = np.asarray(po.out_of_plane_jacobian[k])
        scale = np.array([[1.0, W], [1.0 / W, 1.0]])  # back to the internal unit
        np.testing.assert_allclose(M * scale, fd * scale, atol=1e-5)
        assert np.linalg.det(M) == pytest.approx(1.0, abs=1e-9)
    assert float(po.out_of_plane_lambda_max[0]) > 1.5 and int(po.out_of_plane_stability[0]) == lj.Stability.UNSTABLE
    assert float(po.out_of_plane_lambda_max[1]) == pytest.approx(1.0, abs=1e-6)


def rigid_line_trace(w0):
    """Trace of the rigid line's out-of-plane monodromy (docs/model.md §6.2): the in-plane
    angle ``alpha'' = -3 sin(alpha) cos(alpha)`` from ``alpha = 0`` at ``alpha' = w0``, the
    tilt ``psi'' + [(alpha' - 1)^2 + 3 cos^2(alpha)] psi = 0`` (units of Omega), over one
    return to ``alpha = 0 (mod 2 pi)``: a libration's period ``4 K(w0^2/3)/sqrt(3)``, a
    spin's ``alpha`` reaching ``2 pi sign(w0)``."""
    def rhs(t, s):
        q = (s[1] - 1.0) ** 2 + 3.0 * math.cos(s[0]) ** 2
        return [s[1], -3.0 * math.sin(s[0]) * math.cos(s[0]), s[3], -q * s[2], s[5], -q * s[4]]

    if abs(w0) < math.sqrt(3.0):
        T, events = 4.0 * ellipk(w0**2 / 3.0) / math.sqrt(3.0), None
    else:
        T, events = 10.0, lambda t, s: s[0] - 2.0 * math.pi * math.copysign(1.0, w0)
        events.terminal = True
    sol = solve_ivp(rhs, (0.0, T), [0.0, w0, 1.0, 0.0, 0.0, 1.0], method="DOP853", rtol=1e-12, atol=1e-13,
                    events=events)
    y = sol.y[:, -1]
    assert abs(math.remainder(y[0], 2.0 * math.pi)) < 1e-9
    return y[2] + y[5]


def test_the_rigid_line_against_its_equations_integrated_here():
    """`rigid_line_multipliers` (diffrax, the period from the AGM) against the rigid line's
    equations integrated here (scipy, the period from scipy's ``ellipk`` or an event)."""
    w = np.array([-6.0, -2.5, -1.86, -1.5, -1.0, -0.3, 0.0, 0.7, 1.2, 1.8, 4.0])
    M, lam = lj.rigid_line_multipliers(w)
    mine = np.asarray(M[:, 0, 0] + M[:, 1, 1])
    np.testing.assert_allclose(mine, [rigid_line_trace(x) for x in w], atol=1e-8)
    np.testing.assert_allclose(np.asarray(lam.sum(axis=-1).real), mine, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(np.asarray(M)), 1.0, atol=1e-9)


def test_out_of_plane_multipliers_approach_the_rigid_line():
    """The paper's tether (tether frequency 92 Omega) against the rigid line in Hill's
    field: the trace ``lambda + 1/lambda`` of the out-of-plane block within 0.02 (the tether's
    stretch and the field's O(L0/r_O) terms, measured 1e-3 to 1.3e-2), hence the same
    verdict, for both signs of omega0: the libration at 1.5 and the slow spin at 1.86
    leave the plane, the others stay."""
    w = np.array([-1.0, -1.5, -1.86, -2.5, 4.0])
    curve = lj.lambda_max_curve(P, 1, w)
    assert np.all(np.asarray(curve.converged)) and np.all(np.asarray(curve.taut))
    trace = np.asarray(curve.out_of_plane_multipliers.sum(axis=-1).real)
    rigid = np.array([rigid_line_trace(x) for x in w])
    np.testing.assert_allclose(trace, rigid, atol=0.02)
    unstable = np.asarray(curve.out_of_plane_lambda_max) > 1.0 + 1e-6
    np.testing.assert_array_equal(unstable, np.abs(rigid) > 2.0)
    np.testing.assert_array_equal(unstable, [False, True, True, False, False])


def test_out_of_plane_multipliers_where_the_plane_is_not_invariant_are_refused():
    with pytest.raises(ValueError, match=r"periodic_orbit\(out_of_plane=True\): .*situation 1 only \(got situation 2"):
        lj.periodic_orbit(P, 2, 0.0, -2.5, out_of_plane=True)
