"""FTLE and MEGNO from the tangent flow (docs/model.md §6.1)."""

import numpy as np
import pytest

from ltsf_jax.analyses import chaos


@pytest.mark.slow
def test_megno_separates_regular_from_irregular(params):
    """docs/model.md §7 situation 1, theta0 = 0: pendulum < 1.33, spinning > 1.83, irregular between.

    Measured over 10 orbits from the unstretched start: <Y> ~ 2.0-2.1 (quasi-periodic) at
    omega0/Omega = -0.5, -1.0, -2.5, -4.0 and 7.5, 17, 21 at -1.5, -1.6, -1.7.
    """
    w = np.array([-0.5, -4.0, -1.7])
    c = chaos.chaos_indicators(params, 1, 0.0, w, orbits=10.0)
    assert np.all(np.asarray(c.success))
    megno = np.asarray(c.megno)
    assert np.all(np.abs(megno[:2] - 2.0) < 0.3)
    assert megno[2] > 8.0
    assert np.asarray(c.ftle)[2] > 2 * np.asarray(c.ftle)[:2].max()
    np.testing.assert_allclose(np.asarray(c.ftle_per_s), np.asarray(c.ftle) * params.orbit_rate_rad_s)


def test_bad_inputs(params):
    with pytest.raises(ValueError, match="orbits"):
        chaos.chaos_indicators(params, 1, 0.0, -1.0, orbits=0.0)
    with pytest.raises(ValueError, match="model"):
        chaos.chaos_indicators(params, 1, 0.0, -1.0, model="x")
    with pytest.raises(ValueError, match="theta0s"):
        chaos.chaos_map(params, 1, np.ones((2, 2)), np.ones(3))
