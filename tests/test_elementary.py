"""`ltsf_jax.elementary.arctan2` against the C library's (NumPy)."""

import jax
import jax.numpy as jnp
import numpy as np

from ltsf_jax.solvers.elementary import arctan2


def test_arctan2_within_two_ulp_of_libm():
    """Random quadrants and magnitudes 1e-5..1e5 apart (and the loop's scale, order one)."""
    rng = np.random.default_rng(0)
    f = jax.jit(arctan2)
    for decades in (5.0, 0.5):
        y = rng.normal(size=200_000) * 10.0 ** rng.uniform(-decades, decades, 200_000)
        x = rng.normal(size=200_000) * 10.0 ** rng.uniform(-decades, decades, 200_000)
        ref = np.arctan2(y, x)
        ulp = np.abs(np.asarray(f(y, x)) - ref) / np.spacing(np.abs(ref))
        assert ulp.max() <= 2.0
        assert ulp.mean() < 0.4  # mostly correctly rounded (measured 0.27)


def test_arctan2_axes_zeros_and_extremes():
    """Signed zeros, the axes and the quadrant boundaries as in C."""
    v = np.array([0.0, -0.0, 1.0, -1.0, 1e-300, -1e-300, 3.0, -7.0, 1e300, -1e300])
    y, x = (a.ravel() for a in np.meshgrid(v, v))
    got, ref = np.asarray(arctan2(jnp.asarray(y), jnp.asarray(x))), np.arctan2(y, x)
    assert np.all(np.abs(got - ref) <= np.spacing(np.abs(ref)))
    assert np.array_equal(np.signbit(got), np.signbit(ref))


def test_arctan2_gradient():
    """Differentiable: d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)."""
    y, x = 0.3, -1.7
    gy, gx = jax.grad(arctan2, argnums=(0, 1))(y, x)
    np.testing.assert_allclose([gy, gx], [x / (x * x + y * y), -y / (x * x + y * y)], rtol=1e-13)
