"""Asymmetric formations (docs/model.md §9.2): a mass per body, a rest length and a
stiffness per tether, against independent references (an SI right-hand side of its own
under scipy's DOP853, the centre of mass's closed-form Hill motion, the held-mother
limit) and against today's equal-body results."""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ltsf_jax as lj
from ltsf_jax.interface import cli, flags
from ltsf_jax.physics.dynamics import Bodies
from ltsf_jax.solvers.integrate import solve
from ltsf_jax.solvers.record import run_model
from ltsf_jax.solvers.solve import SolveConfig

ASYM = dict(mass_kg=(20000.0, 1000.0, 1500.0), rest_length_m=(10000.0, 8000.0), axial_stiffness_N=(2e6, 1.5e6))


def si_rhs(params, mother_held=False):
    """Three bodies of masses m_b, tethers i = 1, 2 from S0 with rest length L_i and
    stiffness EA_i, tension-only; gravity and the rotating frame as in test_simulate
    (written here again, from the SPEC's SI equations)."""
    W, rO = params.orbit_rate_rad_s, params.orbit_radius_m
    m, L, EA = np.array(params.masses_kg), np.array(params.rest_lengths_m), np.array(params.axial_stiffnesses_N)

    def rhs(t, Y):
        r, v = Y[:9].reshape(3, 3), Y[9:].reshape(3, 3)
        x, y, z = r[:, 0], r[:, 1], r[:, 2]
        s = (x * x + y * y + z * z - 2.0 * rO * z) / (rO * rO)
        k = -np.expm1(-1.5 * np.log1p(s))  # 1 - (1+s)^(-3/2)
        a = np.empty((3, 3))
        a[:, 0] = W * W * k * x + 2.0 * W * v[:, 2]
        a[:, 1] = W * W * (k - 1.0) * y
        a[:, 2] = W * W * k * (z - rO) - 2.0 * W * v[:, 0]
        for i in (1, 2):
            sep = r[i] - r[0]
            d = math.sqrt(sep @ sep)
            force = EA[i - 1] * max(d / L[i - 1] - 1.0, 0.0) * sep / d  # pulls S_i towards S0
            a[i] -= force / m[i]
            a[0] += force / m[0]
        if mother_held:
            a[0] = 0.0
        return np.concatenate([v.ravel(), a.ravel()])

    return rhs


def test_per_body_and_per_tether_values_are_validated():
    p = lj.FormationParams(**ASYM)
    assert p.masses_kg == ASYM["mass_kg"] and p.ratios == (20.0, 1.5, 0.8, 0.75)
    assert p.length_unit_m == 10000.0 and p.kappa == pytest.approx(2e6 / (1000.0 * p.orbit_rate_rad_s**2 * 1e4), rel=1e-15)
    assert lj.FormationParams(mass_kg=(2e4, 2e4, 2e4)).ratios is None
    for kw, match in [(dict(mass_kg=(1.0, 2.0)), r"mass_kg must be one number or 3 numbers \(one per body S0, S1, S2\), got 2"),
                      (dict(mass_kg=(1.0, -2.0, 3.0)), r"mass_kg\[1\] must be finite and > 0"),
                      (dict(rest_length_m=(1e4, float("nan"))), r"rest_length_m\[1\] must be finite"),
                      (dict(axial_stiffness_N=(1e6, "x")), r"axial_stiffness_N\[1\] must be a number")]:
        with pytest.raises(ValueError, match=match):
            lj.FormationParams(**kw)
    with pytest.raises(SystemExit) as exit_:
        cli.main(["simulate", "--mass-kg", "1,2"])
    assert exit_.value.code == 2
    args = cli.build_parser().parse_args(["simulate", "--mass-kg", "20000,1000,1500", "--rest-length-m", "10000,8000"])
    params = flags.params_of(args)
    assert params.masses_kg == (20000.0, 1000.0, 1500.0) and params.rest_lengths_m == (10000.0, 8000.0)


def test_analyses_that_assume_equal_bodies_refuse():
    p = lj.FormationParams(**ASYM)
    with pytest.raises(ValueError, match="model='reduced' assumes equal bodies and tethers"):
        lj.simulate(p, 2, 0.0, -1.0, model="reduced", orbits=0.1)
    with pytest.raises(ValueError, match="poincare_map assumes equal bodies and tethers"):
        lj.poincare_map(p, 2, jnp.zeros(3))
    with pytest.raises(ValueError, match="Testbed assumes equal bodies"):
        lj.Testbed(lj.testbed_for(p, mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=0.45))
    with pytest.raises(ValueError, match="parameter axes need equal bodies"):
        lj.sweep_to_store(p, 1, [0.0], [1.0], "/nonexistent/never-written.zarr", param_axes={"m": [1.0, 2.0]})


def test_equal_values_through_the_general_path_are_todays_results(params):
    """The asymmetric code path with all ratios 1 against the paper's path: full field,
    Jacobi integral, unstretched initial states (free mother: the centre-of-mass shift is
    0) and a batched run's diagnostics agree to round-off. The pre-stretched starts differ
    by the tidal field's asymmetry between the two sides, O(L0/r_O) of the stretch: the
    general path balances each tether at its own place, the paper's mirrors S1's."""
    for situation, mother in ((1, "free"), (2, "held")):
        plain = lj.make_model(params.rho, params.kappa, situation, mother=mother)
        general = eqx.tree_at(lambda m: m.bodies, plain, Bodies.of((1.0, 1.0, 1.0, 1.0)), is_leaf=lambda x: x is None)
        for prestretch, atol in ((False, 1e-15), (True, 2e-6)):  # pre-stretched: measured 6e-7 L0 (6 mm) of a 3.6 m stretch
            y0 = lj.initial_full(plain, 0.4, -2.0, prestretch)
            np.testing.assert_allclose(lj.initial_full(general, 0.4, -2.0, prestretch), y0, rtol=0, atol=atol)
        y = y0 * (1.0 + 1e-3 * jnp.arange(18.0).reshape(2, 3, 3))  # stretched, asymmetric state
        np.testing.assert_allclose(lj.full_vector_field(0.0, y, general), lj.full_vector_field(0.0, y, plain), rtol=1e-13, atol=1e-12)
        assert float(lj.jacobi_integral(y, general)) == pytest.approx(float(lj.jacobi_integral(y, plain)), rel=1e-14)
    asym_equal = lj.FormationParams(mass_kg=(params.mass_kg,) * 3, rest_length_m=(params.rest_length_m,) * 2)
    a = lj.diagnose(asym_equal, 1, 0.3, -1.0, orbits=0.5)
    b = lj.diagnose(params, 1, 0.3, -1.0, orbits=0.5)
    assert float(a.total_rotation) == float(b.total_rotation)


@pytest.mark.parametrize("mother", ["free", pytest.param("held", marks=pytest.mark.slow)])  # held: 8 s more
def test_full_model_matches_an_independent_si_reference(mother):
    """`simulate` (diffrax, full model) and the batched loop's final state against DOP853
    on `si_rhs`, from the pre-stretched taut starts of situation 1 over a quarter orbit:
    metres of a wrong mass or length, where the measured errors (2026-12-18) are 0.4 µm
    (simulate, rtol 1e-10) and 7 µm (the loop, rtol 1e-8)."""
    p = lj.FormationParams(**ASYM)
    L1, W = p.length_unit_m, p.orbit_rate_rad_s
    th, om = np.array([0.3, -0.6]), np.array([-0.5, -1.2])  # taut runs: a slack bounce parts any two integrators
    ds = lj.sweep(p, 1, th, om, paired=True, orbits=0.25, prestretch=True, mother=mother, progress=False)
    assert np.all(ds.slack_fraction.values == 0.0)
    for k in range(th.size):
        tr = lj.simulate(p, 1, th[k], om[k], orbits=0.25, prestretch=True, mother=mother, rtol=1e-10, atol=1e-10, n_save=11)
        Y0 = np.concatenate([np.asarray(tr.positions_m[0]).ravel(), np.asarray(tr.velocities_m_s[0]).ravel()])
        sol = solve_ivp(si_rhs(p, mother == "held"), (0.0, 0.5 * math.pi / W), Y0, method="DOP853", rtol=1e-12, atol=1e-9,
                        t_eval=np.asarray(tr.t_s))
        assert sol.success
        pos = sol.y[:9].T.reshape(-1, 3, 3)
        assert float(np.abs(np.asarray(tr.positions_m) - pos).max()) < 1e-3
        final = ds.isel(point=k).final_position.transpose("body", "axis").values * L1
        assert float(np.abs(final - pos[-1]).max()) < 1e-3
    d = np.asarray(tr.tether_distances_m)
    assert d[0, 1] / d[0, 0] == pytest.approx(0.8, rel=1e-3)  # each tether at its own (pre-stretched) length


@pytest.mark.parametrize("formation", [dict(rest_length_m=(1e4, 5e3)), dict(mass_kg=(2e4, 2e4, 4e4))], ids=["L2=L1/2", "m2=2m1"])
@pytest.mark.parametrize("mother", ["free", "held"])
def test_the_prestretched_equilibrium_start_holds_each_tether_still(formation, mother):
    """From the pre-stretched start at the equilibrium (``theta0 = 0``, ``omega0 = 0``) the
    tethers keep their length: integrated by DOP853 on the independent `si_rhs` over 0.05
    orbit, each tether's strain swings by at most 2 % of its mean. Balancing each tether as
    if S0 were held swung them by 39-85 % with the mother free (measured 2026-12-18);
    the coupled balance with the mother's recoil leaves 4e-5 %."""
    p = lj.FormationParams(**formation)
    W = p.orbit_rate_rad_s
    y0 = lj.initial_full(run_model(p, 1, lj.RunOptions(mother=mother)), 0.0, 0.0, prestretch=True)
    y0 = np.asarray(y0) * np.array([p.length_unit_m, p.length_unit_m * W])[:, None, None]
    sol = solve_ivp(si_rhs(p, mother == "held"), (0.0, 0.1 * math.pi / W), y0.ravel(), method="DOP853", rtol=1e-11,
                    atol=1e-8, t_eval=np.linspace(0.0, 0.1 * math.pi / W, 801))
    assert sol.success
    r = sol.y[:9].T.reshape(-1, 3, 3)
    strain = np.linalg.norm(r[:, 1:] - r[:, :1], axis=-1) / np.array(p.rest_lengths_m) - 1.0
    assert np.all(strain > 0)
    swing = (strain.max(0) - strain.min(0)) / strain.mean(0)
    assert swing.max() < 0.02, swing


@pytest.mark.parametrize("formation", [dict(rest_length_m=(1e4, 5e3)), dict(mass_kg=(2e4, 2e4, 4e4))], ids=["L2=L1/2", "m2=2m1"])
def test_the_tension_margin_is_the_tension_the_tethers_carry(formation):
    """The taut-boundary indicator's tension margin (`analyses.boundary.tension_margin`) is
    the tension that holds both lengths, mother's recoil included: along a taut swing from
    the pre-stretched start (free mother, half an orbit) it matches each tether's actual
    tension ``EA_i (d_i/L_i - 1)`` over ``m_i`` within 2 % of its peak (measured 2026-12-18:
    0.7-1.1 %, the tether's radial breathing; leaving the recoil out was off by 21-34 %)."""
    from ltsf_jax.analyses.boundary import tension_margin

    p = lj.FormationParams(**formation)
    options = lj.RunOptions(prestretch=True, mother="free", rtol=1e-10, atol=1e-11)
    tr = lj.simulate(p, 1, 0.3, -0.8, options, orbits=0.5, n_save=501)
    L, W = p.length_unit_m, p.orbit_rate_rad_s
    ys = jnp.stack([tr.positions_m / L, tr.velocities_m_s / (L * W)], axis=1)
    margin = np.asarray(tension_margin(tr.t_s * W, ys, run_model(p, 1, options)))
    force_scale = p.masses_kg[1] * W * W * L  # the margin's unit, Omega^2 L0, times m1
    actual = np.stack([EA * (d / Li - 1.0) * p.masses_kg[1] / (m * force_scale) for EA, d, Li, m in
                       zip(p.axial_stiffnesses_N, np.asarray(tr.tether_distances_m).T, p.rest_lengths_m, p.masses_kg[1:])], -1)
    assert np.all(actual > 0)
    assert np.all(np.abs(margin - actual).max(0) < 0.02 * actual.max(0))


def test_free_formations_centre_of_mass_follows_hill():
    """With gravity effectively linear (a 10 m formation, rho ~ 7e5) the centre of mass of
    a free asymmetric formation moves as one point under Hill's equations, whatever the
    tethers do: started with a drift velocity (u, 0, w), ``x = -3 u tau + 4 u sin tau +
    2 w (1 - cos tau)``, ``z = -2 u (1 - cos tau) + w sin tau``. The mother itself moves
    by ~10 % of a tether length."""
    p = lj.FormationParams(mass_kg=(3000.0, 1000.0, 500.0), rest_length_m=(10.0, 7.0), axial_stiffness_N=(120.0, 80.0))
    model = run_model(p, 1, lj.RunOptions(mother="free"))
    y0 = lj.initial_full(model, 0.3, -1.5)
    m = np.array(p.masses_kg) / p.masses_kg[1]
    assert np.abs(np.tensordot(m, np.asarray(y0), axes=(0, 1))).max() < 1e-14  # centre of mass at O, at rest
    u, w = 0.05, -0.03
    y0 = y0.at[1, :, 0].add(u).at[1, :, 2].add(w)
    tau1 = 0.5 * math.pi
    sol = solve(model, y0, jnp.asarray(tau1), 21, SolveConfig(diffrax.Dopri8(), 1e-11, 1e-11, 2**16), reduced=False)
    tau = np.asarray(sol.ts)
    com = np.tensordot(m, np.asarray(sol.ys)[:, 0], axes=(0, 1)) / m.sum()
    x = -3 * u * tau + 4 * u * np.sin(tau) + 2 * w * (1 - np.cos(tau))
    z = -2 * u * (1 - np.cos(tau)) + w * np.sin(tau)
    np.testing.assert_allclose(com[:, 0], x, atol=5e-6)  # gravity's second order: ~1.5 |r|^2/rho ~ 2e-6 of acceleration
    np.testing.assert_allclose(com[:, 2], z, atol=5e-6)
    mother = np.asarray(sol.ys)[:, 0, 0] - np.stack([x, 0 * x, z], -1)
    assert np.abs(mother).max() > 0.05


def test_a_heavy_mother_approaches_the_held_mother():
    """m0/m1 = 1e4, free mother, against the mother held: S1 and S2 relative to S0 agree to
    ~m1/m0 over a quarter orbit. Measured (2026-12-18), largest gap over the run: 0.91 m at
    m0/m1 = 10, 0.099 m at 100, 0.010 m at 1000, 0.0010 m at 1e4 (of 10 km and 8 km
    tethers): first order in m1/m0."""
    def relative(m0, mother):
        p = lj.FormationParams(mass_kg=(m0, 1000.0, 1000.0), rest_length_m=(10000.0, 8000.0))
        tr = lj.simulate(p, 1, 0.2, -1.0, orbits=0.25, prestretch=True, mother=mother, rtol=1e-10, atol=1e-10, n_save=51)
        r = np.asarray(tr.positions_m)
        return r[:, 1:] - r[:, :1]
    held = relative(1e7, "held")
    gap = {ratio: float(np.abs(relative(1000.0 * ratio, "free") - held).max()) for ratio in (10.0, 1e4)}
    assert gap[1e4] < 0.01 * gap[10.0] and gap[1e4] < 10.0  # metres, of 10 km tethers


@pytest.mark.slow  # 11 s
def test_a_testbed_of_unequal_simulators_keeps_every_group():
    """`testbed_for` scales every simulator and tether with S1's: all groups match, the
    ratios included, and the testbed's trajectory is the orbit's in dimensionless form:
    the testbed's equivalent formation solved in its SI units, and the table's own plant
    (`simulate_testbed`, ideal continuous thrusters), mapped back with the similarity
    scales, free and held mother."""
    p = lj.FormationParams(**ASYM)
    tb = lj.testbed_for(p, mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=0.45)
    assert tb.mass_kg == (190.0, 9.5, 14.25) and tb.rest_length_m == pytest.approx((0.45, 0.36), rel=1e-15)
    assert max(abs(e) for e in tb.mismatch().values()) < 1e-12 and set(tb.mismatch()) >= {"m0_over_m1", "L2_over_L1", "EA2_over_EA1"}
    kw = dict(orbits=0.1, prestretch=True, rtol=1e-10, atol=1e-10, n_save=21)
    orbit, table = lj.simulate(p, 1, 0.3, -0.8, **kw), lj.simulate(tb.formation, 1, 0.3, -0.8, **kw)
    back = tb.trajectory_to_orbit(table)
    np.testing.assert_allclose(np.asarray(back.positions_m), np.asarray(orbit.positions_m), rtol=0, atol=1e-6 * p.length_unit_m)
    np.testing.assert_allclose(np.asarray(back.t_s), np.asarray(orbit.t_s), rtol=1e-12)
    for mother in ("free", "held"):  # the table's own plant, ideal thrusters: the orbit's motion in testbed units
        orbit = lj.simulate(p, 1, 0.3, -0.8, **(kw | dict(mother=mother)))
        plant = tb.trajectory_to_orbit(lj.testbed.simulate_testbed(tb, 1, 0.3, -0.8, orbits=0.1, n_save=21, mother=mother,
                                                                   prestretch=True))
        np.testing.assert_allclose(np.asarray(plant.positions_m), np.asarray(orbit.positions_m), rtol=0, atol=1e-5 * p.length_unit_m)
    with pytest.raises(ValueError, match="mass_start_kg and mass_end_kg drift the mass of equal simulators"):
        lj.testbed.simulate_testbed(tb, 1, 0.3, -0.8, orbits=0.1, mass_start_kg=9.75)


def test_collapse_and_slack_are_judged_per_tether():
    """L2 = L1/2: the taut S0-S2 tether's minimum distance is ~1 of its own rest length
    (not 0.5 of L1), and the run is a taut pendulum, not a collapse."""
    p = lj.FormationParams(rest_length_m=(10000.0, 5000.0))
    ds = lj.sweep(p, 1, [0.1], [-0.3], orbits=0.3, prestretch=True, progress=False).isel(theta0=0, omega_ratio=0)
    assert float(ds.min_distance_02) == pytest.approx(1.0, abs=2e-3) and float(ds.min_distance_01) == pytest.approx(1.0, abs=2e-3)
    assert int(ds.motion) == int(lj.Motion.PENDULUM) and float(ds.slack_fraction) == 0.0


def test_ratio_sweep_is_labelled(params):
    ds = lj.ratio_sweep(params, 1, "m0_over_m1", [1.0, 20.0], [0.0, 0.5], [-1.0, 2.0], orbits=0.2, progress=False)
    assert ds.motion.dims == ("m0_over_m1", "theta0", "omega_ratio") and list(ds.m0_over_m1.values) == [1.0, 20.0]
    assert ds.attrs["ratio_axis"] == "m0_over_m1" and "param_mass_kg" not in ds.attrs
    same = lj.sweep(params, 1, [0.0, 0.5], [-1.0, 2.0], orbits=0.2, progress=False)
    np.testing.assert_array_equal(ds.motion.sel(m0_over_m1=1.0).values, same.motion.values)
