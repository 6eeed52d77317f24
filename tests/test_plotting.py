"""The figures draw what they are given: each plotting function on a small, known input."""

import matplotlib

matplotlib.use("Agg")

import jax.numpy as jnp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.interface import plotting  # noqa: E402


def test_domain_map_colours_every_class_where_it_is():
    """A hand-made 2 x 3 map: each cell gets its class's colour, and the legend names the classes."""
    motion = np.array([[0, 1, 2], [2, 1, 0]], dtype=np.int8)
    ds = xr.Dataset({"motion": (("theta0", "omega_ratio"), motion)}, coords={"theta0": [-0.5, 0.5], "omega_ratio": [-2.0, 0.0, 2.0]},
                    attrs={"situation": 1, "orbits": 10.0, "collapse_threshold": 0.95})
    ax = plotting.domain_map(ds)
    mesh = ax.collections[0]
    colours = mesh.cmap(mesh.norm(np.asarray(mesh.get_array()).reshape(motion.shape)))
    for m in (lj.Motion.PENDULUM, lj.Motion.SPINNING, lj.Motion.IRREGULAR):
        expected = matplotlib.colors.to_rgba(plotting.COLOURS[m])
        assert np.allclose(colours[motion == int(m)], expected)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["pendulum-like", "spinning", "irregular"]
    assert "situation 1" in ax.get_title()
    plt.close("all")


def test_lambda_max_curve_draws_good_points_filled_and_the_others_hollow():
    w = jnp.array([-3.0, -2.0, -1.0])
    curve = lj.LambdaMaxCurve(omega_ratios=w, lambda_max=jnp.array([1.0, 1.2, 1.0]), multipliers=jnp.ones((3, 3), complex),
                              stability=jnp.zeros(3, jnp.int8), converged=jnp.array([True, True, False]),
                              taut=jnp.array([True, False, True]), period_s=jnp.ones(3),
                              out_of_plane_lambda_max=jnp.array([1.5, 1.0, 1.0]), out_of_plane_multipliers=jnp.ones((3, 2), complex),
                              situation=2, theta0=0.0, at="periodic")
    ax = plotting.lambda_max_curve(curve)
    filled, hollow = ax.lines[0], ax.lines[1]
    np.testing.assert_array_equal(filled.get_xdata(), [-3.0])
    np.testing.assert_array_equal(hollow.get_xdata(), [-2.0, -1.0])
    assert hollow.get_markerfacecolor() == "none"
    assert ax.lines[2].get_ydata()[0] == 1.0  # the |lambda| = 1 line
    crosses = plotting.lambda_max_curve(curve, out_of_plane=True).lines[2]
    np.testing.assert_array_equal(crosses.get_xdata(), [-3.0])
    np.testing.assert_array_equal(crosses.get_ydata(), [1.5])
    assert crosses.get_marker() == "x"
    plt.close("all")


def test_trajectory_figures_draw_the_simulated_states(params):
    traj = lj.simulate(params, 2, 0.3, -1.0, orbits=0.05, n_save=21)
    fig = plotting.trajectory_summary(traj, title="t")
    plane, dist, spin = fig.axes
    d01 = np.asarray(traj.tether_distances_m)[:, 0]
    np.testing.assert_allclose(dist.lines[0].get_ydata(), d01)
    np.testing.assert_allclose(spin.lines[0].get_ydata(), np.asarray(traj.spin_ratio))
    rel = np.asarray(traj.positions_m[:, 1] - traj.positions_m[:, 0]) @ traj.situation.basis.T / 1e3
    np.testing.assert_allclose(plane.lines[0].get_xdata(), rel[:, 0])
    np.testing.assert_allclose(plane.lines[0].get_ydata(), rel[:, 1])
    plt.close("all")


def test_boundary_overlay_draws_signed_rates():
    curve = xr.Dataset({"omega_c": ("theta0", [1.7, 1.8])}, coords={"theta0": [0.0, 0.1]}, attrs={"sign": -1, "boundary": "pendulum"})
    _, ax = plt.subplots()
    plotting.boundary_overlay(ax, curve)
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [-1.7, -1.8])
    assert ax.lines[0].get_label() == "pendulum boundary"
    plt.close("all")


def test_the_map_of_an_asymmetric_formation_says_so():
    from ltsf_jax.interface.plotting import asymmetry

    assert asymmetry({"param_mass_kg": [2e4, 1e3, 1e3], "param_rest_length_m": [1e4, 8e3]}) == (
        ", asymmetric: m0/m1 = 20, L2/L1 = 0.8")
    assert asymmetry({"param_mass_kg": 2e4, "param_rest_length_m": 1e4}) == ""
