"""Periodic orbits, multipliers and P23 (docs/model.md §6)."""

import jax.numpy as jnp
import numpy as np
import pytest
from test_poincare import reference_crossings

import ltsf_jax as lj
from ltsf_jax.analyses import periodic as po

ORBIT = dict(rtol=1e-12, atol=1e-12)


@pytest.fixture(scope="module")
def orbit_sit1(params):
    return po.periodic_orbit(params, 1, 0.0, -0.5, **ORBIT)


def test_fixed_point_and_multiplier_structure(params, orbit_sit1):
    """Conservative model: one multiplier 1, the others a reciprocal pair, to 1e-8."""
    o = orbit_sit1
    assert bool(o.converged) and float(o.residual) < 1e-9
    lam = np.asarray(o.multipliers)
    assert float(o.unit_multiplier_error) < 1e-8
    assert float(o.reciprocity_error) < 1e-8
    assert np.min(np.abs(lam - 1.0)) < 1e-8
    # the Jacobi integral is a left eigenvector of DP for the multiplier 1
    assert float(o.energy_residual) < 1e-8
    # the pendulum orbit here is elliptic: the pair on the unit circle, P23 undecided
    assert abs(float(o.lambda_max) - 1.0) < 1e-8
    assert po.Stability(int(o.stability)) == po.Stability.UNDECIDED
    assert bool(o.taut) and float(o.min_strain) > 1e-4
    # det DP = product of the multipliers = 1 at a fixed point
    assert abs(np.linalg.det(np.asarray(o.jacobian)) - 1.0) < 1e-8


def test_fixed_point_returns_under_independent_integration(params, orbit_sit1):
    """P(x_p) = x_p checked with scipy DOP853 and the SI right-hand side of docs/model.md §1."""
    o = orbit_sit1
    x_dot, z, z_dot = np.asarray(o.point)
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    s0 = np.array([0.0, z, x_dot, z_dot])  # (x, z, x', z') on the section x = 0
    t_ref, p_ref = reference_crossings(params, s0, 1.2 * float(o.period_s) * W / (2 * np.pi))
    later = t_ref > 1.0  # scipy reports the start, which lies on the section, as an event
    t_ref, p_ref = t_ref[later], p_ref[later]
    assert abs(t_ref[0] - float(o.period_s)) < 1e-5
    scale = np.array([L0 * W, L0, L0 * W])
    assert np.max(np.abs(p_ref[0] - np.asarray(o.point)) / scale) < 1e-8


def test_bad_inputs(params):
    with pytest.raises(ValueError, match="omega_ratio"):
        po.periodic_orbit(params, 1, 0.0, 0.0)
    with pytest.raises(ValueError, match="theta0"):
        po.periodic_orbit(params, 1, 2.0, -1.0)
    with pytest.raises(ValueError, match="kink"):
        po.periodic_orbit(params, 1, 0.0, -1.0, kink="smooth")
    with pytest.raises(ValueError, match="max_iterations"):
        po.periodic_orbit(params, 1, 0.0, -1.0, max_iterations=0)
    with pytest.raises(ValueError, match="at"):
        lj.lambda_max_curve(params, 1, np.array([-1.0]), at="end")
    with pytest.raises(ValueError, match="omega_ratios"):
        lj.lambda_max_curve(params, 1, np.ones((2, 2)))


def test_verdict_and_structure_helpers():
    assert po.Stability(int(po.verdict(1.5))) == po.Stability.UNSTABLE
    assert po.Stability(int(po.verdict(1.0 + 1e-9))) == po.Stability.UNDECIDED
    assert po.Stability(int(po.verdict(0.5))) == po.Stability.STABLE
    lam = jnp.array([3.0 + 0j, 1.0 + 0j, 1 / 3 + 0j])
    u, r = po.multiplier_structure(lam)
    assert float(u) < 1e-15 and float(r) < 1e-15


@pytest.mark.slow
def test_lambda_max_curve_batch_equals_loop_and_situation2(params):
    w = np.array([-3.0, -0.5])
    curve = lj.lambda_max_curve(params, 2, w, **ORBIT)
    assert curve.lambda_max.shape == (2,)
    for i in range(2):
        one = po.periodic_orbit(params, 2, 0.0, w[i], **ORBIT)
        np.testing.assert_allclose(float(curve.lambda_max[i]), float(one.lambda_max), rtol=1e-10)
        assert bool(one.converged) and float(one.reciprocity_error) < 1e-8 and float(one.unit_multiplier_error) < 1e-8
    assert np.all(np.asarray(curve.converged)) and np.all(np.asarray(curve.taut))
