"""Out of the plane (docs/model.md §4, §6.2): tilted starts against the three bodies
integrated in 3-D in an inertial frame, the tilt's diagnostics, and the refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_eccentric import inertial_reference, kepler_reference, to_inertial, to_local

import ltsf_jax as lj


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
