"""Poincaré sections and the exact map Jacobian (docs/model.md §6).

References are independent of the code under test: scipy's DOP853 with event location on
a right-hand side written here in SI from docs/model.md §1 (naive Newtonian gravity, no Battin
form, no L0 unit), and central finite differences of the map.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ltsf_jax as lj
from ltsf_jax.analyses import poincare as pc
from ltsf_jax.analyses import section as sec
from ltsf_jax.solvers.solve import SolveConfig
from ltsf_jax.physics.initial import equilibrium_length
from ltsf_jax.solvers import events as ev

# one set of settings for the crossing tests, so that they share compilations
CROSS = dict(orbits=2.0, max_points=8, rtol=1e-12, atol=1e-12)
FD_SETTINGS = dict(jacobian=False, rtol=1e-13, atol=1e-13, solver=diffrax.Dopri8())


def _start_si(params, theta0, omega_ratio, d0=1.0):
    """docs/model.md §4 start of S1 in situation 1, SI ``(x, z, x', z')``; ``d0`` in units of L0."""
    d, w0 = d0 * params.rest_length_m, omega_ratio * params.orbit_rate_rad_s
    return np.array([d * np.sin(theta0), d * np.cos(theta0), w0 * d * np.cos(theta0), -w0 * d * np.sin(theta0)])


def _reference_rhs(params):
    """Situation 1, reduced model (S0 held), from docs/model.md §1 in SI: ``s = (x, z, x', z')`` of S1."""
    m, L0, EA, W, mu = params.mass_kg, params.rest_length_m, params.axial_stiffness_N, params.orbit_rate_rad_s, params.mu_m3_s2
    rO = (mu / W**2) ** (1 / 3)

    def rhs(t, s):
        x, z, vx, vz = s
        rel_x, rel_z = x, z - rO
        r3 = (rel_x**2 + rel_z**2) ** 1.5
        d = np.hypot(x, z)
        tm = EA / m * (d / L0 - 1.0) if d > L0 else 0.0
        ax = -mu * rel_x / r3 + W**2 * x + 2 * W * vz - tm * x / d
        az = -mu * rel_z / r3 + W**2 * (z - rO) - 2 * W * vx - tm * z / d
        return [vx, vz, ax, az]

    return rhs


def reference_crossings(params, s0, orbits, direction=-1):
    """`_reference_rhs` from ``s0`` (SI); scipy DOP853 events: crossing times (s) and ``(x', z, z')``."""

    def event(t, s):
        return s[0]

    event.direction = direction
    T = orbits * 2 * np.pi / params.orbit_rate_rad_s
    sol = solve_ivp(_reference_rhs(params), (0, T), list(s0), method="DOP853", rtol=1e-13, atol=[1e-9, 1e-9, 1e-12, 1e-12], events=event)
    t_ev, s_ev = sol.t_events[0], sol.y_events[0]
    keep = s_ev[:, 1] > 0
    return t_ev[keep], s_ev[keep][:, [2, 1, 3]]  # (x', z, z')


@pytest.mark.parametrize(
    "prestretch, tol", [pytest.param(False, 1e-5, marks=pytest.mark.slow), (True, 1e-9)]  # False: 9 s, a grazing start
)
def test_crossings_match_independent_reference(params, prestretch, tol):
    """Situation 1, reduced model, 2 orbits, against scipy DOP853 events at rtol 1e-13.

    Unstretched start: the tether grazes slack at every radial bounce, which amplifies
    integration errors along the run (both solvers converge to each other slowly as the
    tolerance shrinks), and round-off too: scaling the gravity by 1 ± 2^-52 moves the
    largest point error between 3e-8 and 2.5e-6 of its scale (measured), so 1e-5 (times
    in units of 1/Omega, measured 2e-6 s = 4e-9/Omega). Pre-stretched (taut): 1e-9.
    """
    theta0, w = 0.3, -0.8
    got = sec.poincare_points(params, 1, theta0, w, prestretch=prestretch, **CROSS)
    d0 = 1.0
    if prestretch:
        model = lj.make_model(params.rho, params.kappa, 1, mother="held")
        d0 = float(equilibrium_length(model, theta0, w))
    t_ref, p_ref = reference_crossings(params, _start_si(params, theta0, w, d0), CROSS["orbits"])
    n = int(got.count)
    assert bool(got.success) and bool(got.complete)
    assert n == len(t_ref) >= 3
    t = np.asarray(got.t_s[:n])
    p = np.asarray(got.points[:n])
    # times in the orbit's own unit 1/Omega (~540 s), to the same tolerance as the points
    assert np.max(np.abs(t - t_ref)) * params.orbit_rate_rad_s < tol
    scale = np.array([params.rest_length_m * params.orbit_rate_rad_s, params.rest_length_m, params.rest_length_m * params.orbit_rate_rad_s])
    assert np.max(np.abs(p - p_ref) / scale) < tol
    assert np.all(np.isnan(np.asarray(got.t_s[n:])))
    # located far better than the 1/256-orbit sample grid the crossings are detected on
    assert np.max(np.abs(t - t_ref)) < 1e-6 * (2 * np.pi / params.orbit_rate_rad_s / 256)


def test_restart_and_refine_agree(params):
    a = sec.poincare_points(params, 1, 0.3, -0.8, method="refine", prestretch=True, **CROSS)
    b = sec.poincare_points(params, 1, 0.3, -0.8, method="restart", prestretch=True, **CROSS)
    assert int(a.count) == int(b.count) >= 3
    n = int(a.count)
    np.testing.assert_allclose(np.asarray(a.t_s[:n]), np.asarray(b.t_s[:n]), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(a.points[:n]), np.asarray(b.points[:n]), rtol=1e-9, atol=1e-8)
    assert bool(a.success) and bool(b.success)


@pytest.mark.slow  # 9 s
def test_vmap_equals_loop(params):
    th = np.array([0.3, -0.2, 0.0])
    w = np.array([-0.8, -2.5, -4.0])
    batch = sec.poincare_points(params, 1, th, w, **CROSS)
    assert batch.points.shape == (3, CROSS["max_points"], 3) and batch.count.shape == (3,)
    for i in range(3):
        one = sec.poincare_points(params, 1, th[i], w[i], **CROSS)
        assert int(one.count) == int(batch.count[i])
        n = int(one.count)
        np.testing.assert_allclose(np.asarray(batch.t_s[i, :n]), np.asarray(one.t_s[:n]), rtol=1e-12)
        np.testing.assert_allclose(np.asarray(batch.points[i, :n]), np.asarray(one.points[:n]), rtol=1e-10, atol=1e-9)


def test_max_points_caps_and_flags(params):
    got = sec.poincare_points(params, 1, 0.0, -6.0, **CROSS)  # ~12 crossings in 2 orbits
    assert int(got.count) == CROSS["max_points"] and not bool(got.complete) and bool(got.success)
    assert np.all(np.isfinite(np.asarray(got.t_s)))


@pytest.mark.slow
def test_both_directions_is_the_union(params):
    kw = dict(CROSS, max_points=16)
    both = sec.poincare_points(params, 1, 0.3, -0.8, direction=0, **kw)
    down = sec.poincare_points(params, 1, 0.3, -0.8, direction=-1, **kw)
    up = sec.poincare_points(params, 1, 0.3, -0.8, direction=1, **kw)
    n = int(both.count)
    assert n == int(down.count) + int(up.count)
    t_union = np.sort(np.concatenate([np.asarray(down.t_s[: int(down.count)]), np.asarray(up.t_s[: int(up.count)])]))
    np.testing.assert_allclose(np.asarray(both.t_s[:n]), t_union, rtol=0, atol=1e-6)
    d = np.asarray(both.directions[:n])
    assert set(d.tolist()) == {-1, 1}


@pytest.mark.slow
def test_full_model_matches_reduced_with_mother_held(params):
    """docs/model.md §5: with the mother held the full and reduced models agree (situation 2)."""
    kw = dict(CROSS, prestretch=True)
    red = sec.poincare_points(params, 2, 0.2, -1.0, model="reduced", **kw)
    full = sec.poincare_points(params, 2, 0.2, -1.0, model="full", **kw)
    n = int(red.count)
    assert n == int(full.count) >= 2
    np.testing.assert_allclose(np.asarray(full.t_s[:n]), np.asarray(red.t_s[:n]), rtol=0, atol=1e-5)
    np.testing.assert_allclose(np.asarray(full.points[:n]), np.asarray(red.points[:n]), rtol=1e-8, atol=1e-7)


# ----------------------------------------------------------------------------------------
# DP against central finite differences
# ----------------------------------------------------------------------------------------
def _scales(params):
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    return np.array([L0 * W, L0, L0 * W])  # situation 1 section coordinates (x', z, z')


def _central_fd(params, point, h, **kw):
    """Central differences of P with step ``h`` in the L0 unit (h L0 in m, h L0 Omega in m/s)."""
    s = _scales(params)
    pts = np.array([point + sign * h * s[j] * np.eye(3)[j] for j in range(3) for sign in (1, -1)])
    res = pc.poincare_map(params, 1, pts, **{**FD_SETTINGS, **kw})
    assert bool(np.all(res.success))
    im = np.asarray(res.image).reshape(3, 2, 3)
    return np.stack([(im[j, 0] - im[j, 1]) / (2 * h * s[j]) for j in range(3)], axis=1)


def _scaled_error(params, A, B):
    """Max-norm relative error of two Jacobians in the L0 unit (unit-consistent)."""
    s = _scales(params)
    a = A * s[None, :] / s[:, None]
    b = B * s[None, :] / s[:, None]
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


def _taut_point(params):
    """Section point of the pre-stretched start theta0 = 0, omega0 = -0.5 Omega."""
    model = lj.make_model(params.rho, params.kappa, 1, mother="held")
    xi = np.asarray(lj.initial_reduced(model, 0.0, -0.5, prestretch=True))
    return sec.section_matrix(params, 1) @ xi


def test_jacobian_matches_finite_differences_taut(params):
    """Taut case (pre-stretched, no slack): DP to 1e-6 of central differences, h = 1e-6 L0.

    The map is strongly curved along ``z`` (a 1e-4 L0 step excites the tether's radial
    mode nonlinearly; FD error there is ~3e-5), so the step is small and the map is
    computed with Dopri8 at rtol 1e-13 for the differences.
    """
    x = _taut_point(params)
    DP = np.asarray(pc.poincare_jacobian(params, 1, x))
    FD = _central_fd(params, x, 1e-6)
    assert _scaled_error(params, DP, FD) < 1e-6
    # the map is defined on the section only: it must land on a = 0 with b > 0
    m = pc.poincare_map(params, 1, x)
    assert bool(m.success) and float(m.image[1]) > 0


@pytest.mark.slow
def test_jacobian_jacfwd_and_step_agree_on_taut_orbit(params):
    x = _taut_point(params)
    ref = np.asarray(pc.poincare_jacobian(params, 1, x))
    step = np.asarray(pc.poincare_jacobian(params, 1, x, kink="step"))
    fwd = np.asarray(pc.poincare_jacobian(params, 1, x, kink="step", tangent="jacfwd", rtol=1e-13, atol=1e-13))
    assert _scaled_error(params, step, ref) < 1e-8  # no switch on a taut orbit
    assert _scaled_error(params, fwd, ref) < 1e-6


def _slack_point(params):
    """First crossing of the unstretched start theta0 = 0.3, omega0 = -0.8 Omega: the next
    return has slack/taut switches at the tether's radial bounces."""
    r = sec.poincare_points(params, 1, 0.3, -0.8, **CROSS)
    return np.asarray(r.points[0])


@pytest.mark.slow
def test_jacobian_with_slack_switches(params):
    """Slack case: kink events vs stepping through (module docstring), against FD.

    Measured: FD of this map converges slowly (near-grazing bounces make it strongly
    curved): its error is 2e-3 at h = 1e-6 and 2.3e-5 at h = 1e-7. DP with kink events
    and DP stepping through agree to 3e-9 (the Dopri8 tangent is under error control, so
    steps across a switch are rejected until small); both agree with FD(h = 1e-7) to 2.3e-5.
    """
    x = _slack_point(params)
    FD = _central_fd(params, x, 1e-7)
    events = np.asarray(pc.poincare_jacobian(params, 1, x, kink="events"))
    step = np.asarray(pc.poincare_jacobian(params, 1, x, kink="step"))
    assert _scaled_error(params, events, FD) < 1e-4
    assert _scaled_error(params, step, events) < 1e-7


@pytest.mark.slow
def test_batched_jacobian_equals_loop(params):
    x = _taut_point(params)
    pts = np.stack([x, x * np.array([1.2, 1.0, 1.0])])
    batch = np.asarray(pc.poincare_jacobian(params, 1, pts))
    for i in range(2):
        one = np.asarray(pc.poincare_jacobian(params, 1, pts[i]))
        np.testing.assert_allclose(batch[i], one, rtol=1e-10, atol=1e-14)


# ----------------------------------------------------------------------------------------
# inputs
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(direction=2), "direction"),
        (dict(max_points=0), "max_points"),
        (dict(model="half"), "model"),
        (dict(method="guess"), "method"),
        (dict(orbits=-1.0), "orbits"),
        (dict(rtol=0.0), "rtol"),
        (dict(smoothing=-1e-3), "smoothing"),
    ],
)
def test_points_bad_inputs(params, kwargs, name):
    with pytest.raises(ValueError, match=name):
        sec.poincare_points(params, 1, 0.0, -1.0, **kwargs)


def test_bad_situation_and_point(params):
    with pytest.raises(ValueError, match="situation"):
        sec.poincare_points(params, 4, 0.0, -1.0)
    with pytest.raises(ValueError, match="theta0"):
        sec.poincare_points(params, 1, np.nan, -1.0)
    with pytest.raises(ValueError, match="point"):
        pc.poincare_jacobian(params, 1, np.zeros(4))
    with pytest.raises(ValueError, match="direction"):
        pc.poincare_jacobian(params, 1, np.ones(3), direction=0)
    with pytest.raises(ValueError, match="kink"):
        pc.poincare_jacobian(params, 1, np.ones(3), tangent="jacfwd")
    with pytest.raises(ValueError, match="mother"):
        sec.poincare_points(params, 1, 0.0, -1.0, model="reduced", mother="free")


def test_section_matrix_round_trip(params):
    for s in (1, 2, 3):
        M = sec.section_matrix(params, s)
        assert M.shape == (3, 4) and np.all(M[:, 0] == 0)
        np.testing.assert_allclose(M @ np.linalg.pinv(M), np.eye(3), atol=1e-12)
    # situation 3: (x', y, y') = (a', -b, -b') since e_b = -y
    M3 = sec.section_matrix(params, 3)
    assert M3[1, 2] == -params.rest_length_m


# A slack start on the section (a Newton iterate of `periodic_orbit` at omega0/Omega = -1.72)
# whose return crosses the slack/taut kink 30 times before the next crossing.
_SLACK_X = np.array([float.fromhex(h) for h in ("-0x1.b8ce43cbe5674p+0", "0x1.ff737ee670665p-1", "0x1.19d73ec49eccfp-57")])


def _slack_reference(params, tau_end):
    """scipy on docs/model.md §1 in SI from `_SLACK_X`: kink times and direction -1 crossings, in tau."""
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    xp, z, zp = sec.section_matrix(params, 1)[:, 1:] @ _SLACK_X  # SI (x', z, z') on x = 0

    def kink(t, s):
        return np.hypot(s[0], s[1]) - L0

    def section(t, s):
        return s[0]

    section.direction = -1
    ref = solve_ivp(_reference_rhs(params), (0, tau_end / W), [0.0, z, xp, zp], method="DOP853", rtol=1e-13,
                    atol=[1e-9, 1e-9, 1e-12, 1e-12], events=[kink, section])
    return ref.t_events[0] * W, ref.t_events[1][1:] * W  # the start itself is a crossing


def _slack_segment(params, kink_events, args):
    model = lj.make_model(params.rho, params.kappa, 1, mother="held")
    system = ev.EventSystem(model, True, 3, kink_events)
    state = (sec.embed_section_point(jnp.asarray(_SLACK_X)), jnp.asarray(sec.SECTION_EMBEDDING))
    s_sec = ev.sign_after(system, ev.section_value, state, jnp.asarray(True))
    k_sign = ev.sign_after(system, ev.tether_strain, state, jnp.asarray(False)) if kink_events else jnp.asarray(1.0)
    config = SolveConfig(diffrax.Dopri8(), 1e-11, 1e-11, 20000)
    sol = jax.jit(lambda: ev.segment(system, 0.0, state, 8 * np.pi, args(s_sec, k_sign), config))()
    return sol, system


def test_steps_across_a_kink_do_not_stall(params):
    """Integrating through the kinks (``kink="step"``) from `_SLACK_X`, the controller once
    crept up to a kink at tau = 5.1166 in steps that ended at 3 ulps of tau (2.7e-15) and
    were rejected until max_steps. With the step floor of `_segment` the solve reaches the
    next crossing, at scipy's time (this bouncing orbit's own reference moves by 5e-7
    between DOP853 tolerances 1e-12 and 3e-14, hence the tolerance)."""
    sol, _ = _slack_segment(params, False, lambda s_sec, k: (1.0, s_sec, k))
    assert sol.result == diffrax.RESULTS.event_occurred
    _, crossings = _slack_reference(params, 7.0)
    np.testing.assert_allclose(float(sol.ts[-1]), crossings[0], rtol=1e-6)


def test_kink_events_from_a_crossing_stop_at_every_kink(params):
    """From a start on a crossing of the recorded direction (a < 0 just after it), every
    kink of the return ends a segment: 30 kinks (scipy), the opposite crossing and the
    return make 32 segments, and the first segment ends at the first kink."""
    kinks, crossings = _slack_reference(params, 7.0)
    kinks = kinks[kinks < crossings[0]]  # those of the return
    model = lj.make_model(params.rho, params.kappa, 1, mother="held")
    c = ev.restart_loop(ev.EventSystem(model, True, 0, True), 0.0, sec.embed_section_point(jnp.asarray(_SLACK_X)), 8 * np.pi,
                         SolveConfig(diffrax.Dopri8(), 1e-11, 1e-11, 20000), direction=jnp.asarray(-1.0), both=False,
                         max_points=1, max_segments=1000, skip_start=True)
    assert kinks.size == 30 and int(c.count) == 1 and not bool(c.failed)
    assert int(c.n_segments) == kinks.size + 2
    np.testing.assert_allclose(float(c.t_buf[0]), crossings[0], rtol=1e-6)
    sol, system = _slack_segment(params, True, lambda s_sec, k: (-1.0, 1.0, k))  # the armed first segment
    assert sol.result == diffrax.RESULTS.event_occurred
    np.testing.assert_allclose(float(sol.ts[-1]), kinks[0], rtol=1e-9)
    assert abs(float(ev.tether_strain(system, jax.tree_util.tree_map(lambda u: u[-1], sol.ys)))) < 1e-10
