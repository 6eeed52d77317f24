"""J2 and drag (docs/model.md §13): `simulate` against the bodies and O integrated in an inertial
frame here (SciPy, J2 and the drag law written out again), the identity with today's model when
both are off, the exponential atmosphere against its closed form, NRLMSIS against the values its
own tests give, the batched loop against `simulate`, and the refusals."""

import dataclasses
import importlib.util
import math
import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr
from scipy.integrate import solve_ivp

import ltsf_jax as lj
from ltsf_jax.analyses.schema import attributes, map_settings
from ltsf_jax.physics.atmosphere import ExponentialAtmosphere, Msis, altitude_m
from ltsf_jax.physics.dynamics import full_field_components
from ltsf_jax.physics.environment import orbit_start
from ltsf_jax.physics.local_frame import orbiting_field_components
from ltsf_jax.physics.situations import get_situation
from ltsf_jax.solvers.assembly import run_model
from ltsf_jax.solvers.options import RunOptions
from ltsf_jax.solvers.record import resolve_loop

MU, RE, J2, WE, FLAT = 3.986004418e14, 6378137.0, 1.08262668e-3, 7.292115e-5, 1.0 / 298.257223563
ISS = math.radians(51.6)


def j2_acc(R):
    r2 = R @ R
    z2 = R[2] ** 2 / r2
    c = -1.5 * J2 * MU * RE**2 / r2**2.5
    return c * R * np.array([1 - 5 * z2, 1 - 5 * z2, 3 - 5 * z2])


def density_300_350(R):
    """Vallado's band 300-350 km, ``2.418e-11 exp(-(h - 300 km)/53.628 km)``, at the altitude
    above the ellipsoid to first order in the flattening."""
    r = np.linalg.norm(R)
    h = r - RE * (1 - FLAT * (R[2] / r) ** 2)
    assert 300e3 <= h < 350e3, h
    return 2.418e-11 * math.exp(-(h - 300e3) / 53628.0)


def drag_acc(R, V, ballistic):
    u = V - np.cross([0.0, 0.0, WE], R)
    return -ballistic * density_300_350(R) * np.linalg.norm(u) * u


def accelerations(p: lj.FormationParams):
    """O's acceleration and each body's but for its tethers, inertial, SI."""
    m, A, C = map(np.array, (p.masses_kg, p.drag_areas_m2, p.drag_coefficients))
    B = C * A / (2 * m)
    B_orbit = (C * A).sum() / (2 * m.sum())

    def one(R, V, b):
        a = -MU * R / np.linalg.norm(R) ** 3
        if p.j2:
            a = a + j2_acc(R)
        if p.drag:
            a = a + drag_acc(R, V, B_orbit if b is None else B[b])
        return a

    return one


def frame_of(R, V, a):
    """Columns x, y, z of the local frame, and its rate (in its components): independent of
    `ltsf_jax.physics.local_frame`."""
    h = np.cross(R, V)
    r, H = np.linalg.norm(R), np.linalg.norm(h)
    z, y = -R / r, -h / H
    return np.stack([np.cross(y, z), y, z], axis=1), np.array([0.0, -H / r**2, -r * (a @ h) / H**2])


def inertial_reference(p: lj.FormationParams, tr: lj.Trajectory, t_eval):
    """The bodies and O in the inertial frame from ``tr``'s start: O under its own field,
    the bodies as positions and velocities relative to O (inertial axes), tension-only tethers."""
    acc = accelerations(p)
    m, L, EA = np.array(p.masses_kg), np.array(p.rest_lengths_m), np.array(p.axial_stiffnesses_N)
    R0, V0 = np.asarray(tr.orbit_position_m[0]), np.asarray(tr.orbit_velocity_m_s[0])
    C, w = frame_of(R0, V0, acc(R0, V0, None))
    r, v = np.asarray(tr.positions_m[0]), np.asarray(tr.velocities_m_s[0])
    q0, u0 = r @ C.T, (v + np.cross(w, r)) @ C.T

    def rhs(t, s):
        R, V, q, u = s[:3], s[3:6], s[6:15].reshape(3, 3), s[15:].reshape(3, 3)
        aO = acc(R, V, None)
        a = np.stack([acc(R + q[b], V + u[b], b) - aO for b in range(3)])
        for b in (1, 2):
            d = q[b] - q[0]
            n = np.linalg.norm(d)
            T = EA[b - 1] * max(n / L[b - 1] - 1.0, 0.0)
            a[b] -= T * d / n / m[b]
            a[0] += T * d / n / m[0]
        return np.concatenate([V, aO, u.ravel(), a.ravel()])

    s0 = np.concatenate([R0, V0, q0.ravel(), u0.ravel()])
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), s0, method="DOP853", rtol=1e-12, atol=1e-9, t_eval=t_eval)
    assert sol.success
    return sol.y[:3].T, sol.y[6:15].T.reshape(-1, 3, 3)


def compare_with_inertial(p, orbits=0.15):
    tr = lj.simulate(
        p,
        1,
        0.3,
        0.5,
        orbits=orbits,
        mother="free",
        control="none",
        solver="dopri8",
        rtol=1e-12,
        atol=1e-13,
        n_save=7,
    )
    assert bool(tr.success)
    t = np.asarray(tr.t_s)
    R_ref, q_ref = inertial_reference(p, tr, t)
    R, V = np.asarray(tr.orbit_position_m), np.asarray(tr.orbit_velocity_m_s)
    q = np.stack(
        [np.asarray(tr.positions_m[k]) @ frame_of(R[k], V[k], np.zeros(3))[0].T for k in range(len(t))]
    )
    return tr, np.abs(R - R_ref).max(), np.abs(q - q_ref).max()


CASES = {
    "j2": dict(altitude=400e3, j2=True, argument_of_latitude_rad=0.3),
    "drag": dict(
        altitude=320e3,
        drag_area_m2=(400.0, 200.0, 800.0),
        drag_coefficient=(2.2, 2.0, 2.4),
        mass_kg=(20e3, 15e3, 25e3),  # unequal bodies: each its own ballistic factor, O the formation's
    ),
    "both": dict(altitude=320e3, j2=True, argument_of_latitude_rad=1.0, drag_area_m2=(400.0, 200.0, 800.0)),
}


@pytest.mark.parametrize(
    "case", [*(c for c in CASES if c != "both"), pytest.param("both", marks=pytest.mark.slow)]
)  # both together: 6 s, slow; each alone in the default set
def test_against_an_inertial_integration(case):
    """Inclined 51.6 deg (the turning air blows across the plane), free mother, spinning: the
    bodies relative to O and O itself within 10 um of SciPy's inertial integration over 0.15
    orbit (measured 1.2e-7 to 2.9e-7 m for the bodies, 1e-8 m for O), while J2 and drag move the
    bodies by metres from a Kepler frame's run. Drag at 320 km keeps every body in one band of
    Vallado's table, written out in the reference."""
    kw = dict(CASES[case])
    altitude = kw.pop("altitude")
    p = lj.FormationParams.at_altitude(altitude, inclination_rad=ISS, **kw)
    tr, err_O, err_bodies = compare_with_inertial(p)
    assert err_O < 1e-5 and err_bodies < 1e-5, (err_O, err_bodies)  # m
    kepler = lj.simulate(
        lj.FormationParams.at_altitude(altitude, mass_kg=p.mass_kg),
        1,
        0.3,
        0.5,
        orbits=0.15,
        mother="free",
        control="none",
        n_save=7,
    )
    assert np.abs(np.asarray(kepler.positions_m - tr.positions_m)).max() > 1.0  # J2 and drag act: metres


def test_off_is_todays_model():
    """J2 off and no drag area: the very same run as the paper's, whatever the inclination; and
    the local frame's field with both terms on at zero strength is the Kepler frame's to round-off."""
    a = lj.simulate(lj.FormationParams(), 1, 0.3, 0.5, orbits=0.2)
    b = lj.simulate(lj.FormationParams(inclination_rad=0.7, drag_coefficient=3.0), 1, 0.3, 0.5, orbits=0.2)
    assert np.array_equal(np.asarray(a.positions_m), np.asarray(b.positions_m)) and b.orbit_position_m is None
    p = lj.FormationParams(j2=True, inclination_rad=0.9, argument_of_latitude_rad=0.4, drag_area_m2=1.0)
    model = run_model(p, get_situation(1), RunOptions(mother="free", control="none"))
    env = model.environment
    zero = eqx.tree_at(lambda e: (e.j2, e.ballistic, e.ballistic_orbit), env, (0.0, 0.0 * env.ballistic, 0.0))
    zero = eqx.tree_at(
        lambda e: e.orbit0, zero, orbit_start(zero, model.rho, 0.9, 0.4)
    )  # circular: speed rho
    model = eqx.tree_at(lambda m: m.environment, model, zero)
    c = tuple(jnp.asarray(u) for u in np.random.default_rng(0).normal(size=18))
    kepler = full_field_components(0.0, c, model)
    local = orbiting_field_components(0.0, c + tuple(zero.orbit0.reshape(-1)), model)
    assert max(abs(float(x - y)) for x, y in zip(kepler, local[:18])) < 1e-12 * max(
        abs(float(x)) for x in kepler
    )


def test_exponential_atmosphere_is_its_closed_form():
    """Vallado's bands typed out here (base km, kg/m^3, scale height km), at their bases and inside."""
    rows = {
        (250, 7.248e-11, 45.546),
        (300, 2.418e-11, 53.628),
        (400, 3.725e-12, 58.515),
        (600, 1.454e-13, 71.835),
    }
    atmosphere = ExponentialAtmosphere()
    for base, rho, scale in rows:
        for dh in (0.0, 17.3, 49.9):
            got = float(atmosphere.density_kg_m3((base + dh) * 1e3))
            assert got == pytest.approx(rho * math.exp(-dh / scale), rel=1e-14)
    R = np.array([(RE + 400e3) * math.cos(0.5), 0.0, (RE + 400e3) * math.sin(0.5)])
    expected = np.linalg.norm(R) - RE * (1 - FLAT * math.sin(0.5) ** 2)
    assert float(altitude_m(R)) == pytest.approx(expected, rel=1e-15)


def test_msis_against_its_own_reference():
    """pymsis's test: 2010-01-01 12:00 UTC, longitude 0, latitude 0, 200 km, F10.7 = F10.7a =
    150, Ap 3: mass density 2.466441e-10 kg/m^3 (NRLMSIS 2.1)."""
    pytest.importorskip("pymsis")
    msis = Msis(epoch_utc="2010-01-01T12:00", f107=150.0, f107a=150.0, ap=3.0)
    theta = msis.sidereal_angle0_rad  # longitude 0 at the epoch
    R = (RE + 200e3) * np.array([math.cos(theta), math.sin(theta), 0.0])
    assert float(msis.points(200e3, R, 0.0)) == pytest.approx(2.466441e-10, rel=1e-5)


def test_missing_extra_and_bad_input(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymsis", None)
    with pytest.raises(ImportError, match=r"pip install 'ltsf_jax\[msis\]'"):
        Msis()
    monkeypatch.undo()
    pytest.importorskip("pymsis")
    for name in ("f107", "f107a", "ap"):
        with pytest.raises(ValueError, match=name):
            Msis(**{name: math.nan})
    with pytest.raises(ValueError, match="epoch_utc"):
        Msis(epoch_utc="yesterday")
    for kw, name in (
        (dict(drag_area_m2=(1.0, -1.0, 1.0)), "drag_area_m2"),
        (dict(drag_coefficient=-2.2), "drag_coefficient"),
        (dict(inclination_rad=4.0), "inclination_rad"),
    ):
        with pytest.raises(ValueError, match=name):
            lj.FormationParams(**kw)
    with pytest.raises(ValueError, match="altitude_m"):
        lj.FormationParams.at_altitude(105e3, drag_area_m2=1.0)


def test_loop_against_simulate_and_refusals():
    """The batched loop (sweeps, critical values) integrates O with the bodies as `simulate`
    does; a map's attributes give the environment back; the autonomous analyses refuse; nothing
    is conserved (NaN Jacobi)."""
    p = lj.FormationParams.at_altitude(
        320e3,
        j2=True,
        inclination_rad=ISS,
        drag_area_m2=(400.0, 200.0, 800.0),
        atmosphere=ExponentialAtmosphere(),
    )
    starts = dict(orbits=0.2, rtol=1e-10, atol=1e-11)
    tr = lj.simulate(p, 1, 0.3, 0.5, **starts)
    d = lj.diagnose(p, 1, 0.3, 0.5, **starts)
    np.testing.assert_allclose(
        np.asarray(d.final_position) * p.rest_length_m, np.asarray(tr.positions_m[-1]), rtol=0, atol=1e-6
    )  # m; measured 1.9e-9 (a sweep of the same start, whose lanes run this loop vmapped: 1.8e-9)
    assert np.isnan(np.asarray(tr.jacobi_m2_s2(p))).all() and np.isnan(float(d.jacobi_drift))
    record = resolve_loop(p, 1, RunOptions())
    grid = xr.Dataset({"motion": (("theta0", "omega_ratio"), np.zeros((1, 1)))})
    grid.attrs.update(attributes(record, collapse_threshold=0.95, paired=False))
    assert map_settings(grid, "test").params == p
    if importlib.util.find_spec("pymsis"):
        msis = dataclasses.replace(p, atmosphere=Msis(f107=70.0, ap=12.0))
        grid.attrs.update(
            attributes(resolve_loop(msis, 1, RunOptions()), collapse_threshold=0.95, paired=False)
        )
        assert map_settings(grid, "test").params == msis
    with pytest.raises(ValueError, match="J2 or drag"):
        lj.poincare_map(p, 1, 0.3, 0.5)
    with pytest.raises(ValueError, match="float64"):
        lj.diagnose(p, 1, 0.3, 0.5, dtype="float32")


def test_command_line(capsys):
    """The environment's flags build the parameters (``--altitude-km`` sets Omega); a bad value is
    refused naming its field, before anything runs."""
    from ltsf_jax.interface import cli
    from ltsf_jax.interface.flags import params_of

    flags = ["--altitude-km", "400", "--j2", "--inclination", "0.9", "--drag-area-m2", "20,10,10"]
    p = params_of(cli.build_parser().parse_args(["simulate", *flags]))
    assert p == lj.FormationParams.at_altitude(
        400e3, j2=True, inclination_rad=0.9, drag_area_m2=(20.0, 10.0, 10.0)
    )
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--drag-area-m2", "1,-1,1"])
    assert "drag_area_m2" in capsys.readouterr().err
    assert cli.main(["simulate", "--altitude-km", "105", "--drag-area-m2", "1"]) == 2
    assert "altitude_m" in capsys.readouterr().err


def test_frame_rate_against_finite_differences():
    """The local frame's ``omega`` and ``omega'`` against central differences of its axes and of
    ``omega`` along O's orbit (SciPy steps O's field, J2 and drag, by +-h)."""
    from ltsf_jax.physics.environment import orbit_acceleration
    from ltsf_jax.physics.local_frame import local_frame

    p = lj.FormationParams.at_altitude(
        320e3, j2=True, inclination_rad=ISS, argument_of_latitude_rad=0.8, drag_area_m2=(400.0, 0.0, 0.0)
    )
    env = run_model(p, get_situation(1), RunOptions()).environment
    flow = lambda t, s: np.concatenate(
        [s[3:], np.array(orbit_acceleration(t, tuple(s[:3]), tuple(s[3:]), env))]
    )
    s0, h = np.asarray(env.orbit0).reshape(-1), 1e-4  # truncation h^2/6 |omega|^3: 1.7e-9
    frames = []
    for t in (-h, 0.0, h):
        s = (
            s0
            if t == 0.0
            else solve_ivp(flow, (0.0, t), s0, method="DOP853", rtol=1e-13, atol=1e-12).y[:, -1]
        )
        f = local_frame(t, tuple(s[:3]), tuple(s[3:]), env)
        frames.append(
            (
                np.array([[float(u) for u in axis] for axis in f.axes]).T,
                np.array([float(w) for w in f.omega]),
                f,
            )
        )
    (C_m, w_m, _), (C, w, f0), (C_p, w_p, _) = frames
    skew = C.T @ (C_p - C_m) / (2 * h)  # C^T C' = [omega]_x in the frame's components
    np.testing.assert_allclose([skew[2, 1], skew[0, 2], skew[1, 0]], w, rtol=0, atol=1e-8)
    np.testing.assert_allclose((w_p - w_m) / (2 * h), [float(u) for u in f0.omega_dot], rtol=0, atol=1e-8)
    assert abs(w[2]) > 1e-4 and abs(float(f0.omega_dot[2])) > 1e-4  # the plane turns, and not evenly


@pytest.mark.slow  # 35 s: a gradient search through the solve with O's orbit
def test_taut_boundary_by_gradient_under_j2_and_drag():
    """`critical_omega` (Newton on the smooth indicator, forward mode through the solve with O's
    orbit in the state) under J2 and drag converges, its root checked against the classes nearby."""
    p = lj.FormationParams.at_altitude(400e3, j2=True, drag_area_m2=20.0, inclination_rad=ISS)
    r = lj.critical_omega(p, 1, orbits=1.0, theta0=0.0, sign=-1, boundaries=("spinning",))
    assert r.spinning.converged and 1.0 < r.spinning.value < 3.0, r


def test_orbit_decay_against_king_hele():
    """O's loss of radius over one orbit at 320 km against the first-order decay of a circular
    orbit, ``Delta a = -(2/n)(2 pi/n) B <rho |v_air| v_air,t>`` averaged over the orbit (the air's
    turn and the ellipsoid's altitude included)."""
    p = lj.FormationParams.at_altitude(320e3, drag_area_m2=20.0, inclination_rad=ISS)
    tr = lj.simulate(p, 1, 0.0, 0.0, orbits=1.0, prestretch=True, n_save=3)
    r = np.linalg.norm(np.asarray(tr.orbit_position_m), axis=1)
    a, n, i = p.orbit_radius_m, p.orbit_rate_rad_s, ISS
    v = a * n
    u = np.linspace(0.0, 2 * np.pi, 721)[:-1]
    R = a * np.stack([np.cos(u), np.cos(i) * np.sin(u), np.sin(i) * np.sin(u)], axis=1)
    t_hat = np.stack([-np.sin(u), np.cos(i) * np.cos(u), np.sin(i) * np.cos(u)], axis=1)
    air = v * t_hat - np.cross([0.0, 0.0, WE], R)
    rho = np.array([density_300_350(x) for x in R])
    B = p.drag_coefficient * 20.0 / (2 * p.mass_kg)
    expected = (
        -(2 / n)
        * (2 * np.pi / n)
        * B
        * np.mean(rho * np.linalg.norm(air, axis=1) * np.sum(air * t_hat, axis=1))
    )
    assert r[-1] - r[0] == pytest.approx(expected, rel=1e-3), (
        r[-1] - r[0],
        expected,
    )  # measured 8e-5: -8.4710 m


def test_held_mother_and_a_reel_under_j2_and_drag():
    """With the mother held and a reel schedule, under J2 and drag, unequal bodies: S0 stays at O,
    each tether's rest length follows the schedule, and the run differs from the Kepler frame's."""
    from ltsf_jax.physics.reel import ReelSchedule

    reel = ReelSchedule(times_s=(0.0, 2000.0), lengths_m=(9000.0, 10000.0))
    kw = dict(orbits=0.3, mother="held", reel=reel, prestretch=True, n_save=5)
    p = lj.FormationParams.at_altitude(
        320e3, j2=True, inclination_rad=ISS, drag_area_m2=(0.0, 400.0, 100.0), mass_kg=(40e3, 20e3, 10e3)
    )
    tr = lj.simulate(p, 1, 0.2, 0.0, **kw)
    assert bool(tr.success) and np.abs(np.asarray(tr.positions_m[:, 0])).max() == 0.0
    t = np.asarray(tr.t_s)
    np.testing.assert_allclose(
        np.asarray(tr.rest_length_m[:, 0]), np.interp(t, (0.0, 2000.0), (9000.0, 1e4)), rtol=1e-12
    )
    kepler = lj.simulate(lj.FormationParams.at_altitude(320e3, mass_kg=p.mass_kg), 1, 0.2, 0.0, **kw)
    assert np.abs(np.asarray(kepler.positions_m - tr.positions_m)).max() > 1.0
