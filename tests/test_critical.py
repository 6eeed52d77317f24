"""Critical spin rates: the class boundary (clean and fragmented), the taut boundary by
Newton with exact derivatives, which branch each case takes, and the sensitivities.

Each search test states the branch it expects (``method``: gradient accepted, or the
fallback to the class boundary) and fails if the other one ran.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.analyses.boundary import IndicatorSettings, indicator_jvp
from ltsf_jax.analyses.critical import CLASS_BOUNDARY, TAUT_BOUNDARY, BoundarySearch
from ltsf_jax.analyses.sensitivity import boundary_curve, critical_sensitivities
from ltsf_jax.analyses.taut import critical_omega, newton_in_bracket
from ltsf_jax.physics.dynamics import make_model

Motion = lj.Motion
ORBITS = 1.0
SETTINGS = IndicatorSettings(n_save=401, rtol=1e-10, atol=1e-11)  # derivative checks: tight, so differences resolve
# The class change needs time to develop: over 1 orbit the situation-2 collapse is reached
# only at 1.755 (taut boundary 1.729); over 2 orbits the two are 0.005 apart.
SEARCH_ORBITS = 2.0
SEARCH_SETTINGS = IndicatorSettings(n_save=801)


def _g(params, situation, w, boundary, tangent=(1.0, 0.0, 0.0), theta0=0.0, orbits=ORBITS, settings=SETTINGS):
    model = make_model(params.rho, params.kappa, situation)
    g, dg = indicator_jvp(model, theta0, w, jnp.asarray(tangent), boundary, jnp.asarray(2 * math.pi * orbits), settings)
    return float(g), float(dg)


def _classes(params, situation, sign, x, **kw):
    ds = lj.sweep(params, situation, np.zeros(len(x)), sign * np.asarray(x), paired=True, progress=False, **kw)
    return ds["motion"].values


@pytest.mark.parametrize("boundary, w", [("pendulum", -1.0), ("spinning", -3.0)])
def test_indicator_derivative_equals_finite_differences(params, boundary, w):
    """jvp through diffeqsolve (ForwardMode) against central differences of the indicator."""
    g, dg = _g(params, 2, w, boundary)
    h = 1e-5
    fd = (_g(params, 2, w + h, boundary)[0] - _g(params, 2, w - h, boundary)[0]) / (2 * h)
    assert g > 0  # regular side
    assert dg == pytest.approx(fd, rel=1e-5)
    for k, name in ((1, "rho"), (2, "kappa")):
        t = np.zeros(3)
        t[k] = 1.0
        p = [params.rho, params.kappa]
        step = 1e-6 * p[k - 1]
        model_p = make_model(*(v + step if i == k - 1 else v for i, v in enumerate(p)), 2)
        model_m = make_model(*(v - step if i == k - 1 else v for i, v in enumerate(p)), 2)
        tau1 = jnp.asarray(2 * math.pi * ORBITS)
        e = jnp.array([1.0, 0.0, 0.0])
        gp = float(indicator_jvp(model_p, 0.0, w, e, boundary, tau1, SETTINGS)[0])
        gm = float(indicator_jvp(model_m, 0.0, w, e, boundary, tau1, SETTINGS)[0])
        assert _g(params, 2, w, boundary, tuple(t))[1] == pytest.approx((gp - gm) / (2 * step), rel=1e-4), name


def test_newton_tells_a_root_from_a_jump():
    """A smooth root converges by residual; a sign change by a jump only by bracket."""
    x, g, _, by, _ = newton_in_bracket(lambda x: (2.0 - x * x, -2.0 * x), 1.0, 2.0, 1e-10, 1e-12, 50)
    assert by == "residual" and x == pytest.approx(math.sqrt(2), abs=1e-10)
    x, g, _, by, _ = newton_in_bracket(lambda x: (1.0 if x < 1.3 else -1.0, 0.0), 1.0, 2.0, 1e-8, 1e-12, 60)
    assert by == "bracket" and abs(x - 1.3) < 1e-8 and g == 1.0


def test_clean_pendulum_limit_is_a_number_near_the_published_one(params):
    """Situation 1, omega0 < 0, paper start, 10 orbits: one class change, bracketed to tol
    and confirmed by independent runs at its ends, within 0.03 of the published 1.33."""
    r = lj.critical_values(params, 1, sign=-1, lo=1.0, hi=1.6, tol=2e-3, boundaries="pendulum", orbits=10.0)
    s = r.pendulum
    assert (s.method, s.quantity, s.fragmented, s.converged_by) == ("bisection", CLASS_BOUNDARY, False, "width")
    assert s.width <= 2 * 2e-3 and s.interval[0] < s.value < s.interval[1] and math.isnan(s.new_fraction)
    assert abs(s.value - 1.33) < 0.03
    m = _classes(params, 1, -1, s.interval, orbits=10.0)
    assert m[0] == Motion.PENDULUM and m[1] != Motion.PENDULUM
    assert "not searched" in r.spinning.note and math.isnan(r.spinning_onset)


@pytest.mark.slow  # 18 s; the clean boundary and the gradient's acceptance run in the default set
def test_fragmented_spinning_onset_is_an_interval_holding_every_change(params):
    """Situation 1, omega0 > 0 (4 orbits): the classes alternate between irregular and
    spinning, so the onset is an interval, not a number, and every class change on a grid
    twice as fine as the search's own scan lies inside it. (Four times as fine finds an
    isolated spinning cell 0.03 below the interval: measured; the interval is a statement
    at the width searched.)"""
    r = lj.critical_values(params, 1, sign=1, boundaries="spinning", orbits=4.0)
    s = r.spinning
    assert (s.method, s.quantity, s.fragmented) == ("bisection", CLASS_BOUNDARY, True)
    assert math.isnan(s.value) and s.width > 0.1 and 0.2 < s.new_fraction < 0.8 and s.changes > 2
    assert "fragmented" in s.describe() and f"{s.interval[0]:.4f}" in s.describe()
    h = s.grid_step / 2
    k = np.arange(math.floor((s.interval[0] - 0.25) / h), math.ceil((s.interval[1] + 0.25) / h) + 1)
    x = k * h  # the scan's own points (even k, bit for bit) and the midpoints between them
    new = _classes(params, 1, 1, x, orbits=4.0) == Motion.SPINNING
    flips = np.flatnonzero(np.diff(new.astype(int)))
    assert flips.size > 2
    assert x[flips[0] + 1] >= s.interval[0] and x[flips[-1]] <= s.interval[1], (x[flips[0] + 1], x[flips[-1]], s.interval)


def test_gradient_accepted_where_the_classes_straddle_the_root(params):
    """Situation 2 (mother held), 2 orbits: Newton converges by residual on both taut
    boundaries, the class runs at root -/+ check_width confirm them (branch: gradient), and
    they sit at the rigid-dumbbell limits: slack at the 60° turning point for
    omega0 > sqrt(3) Omega, and spin too slow at the top to keep the tether taut above
    sqrt(5) Omega (docs/model.md §7 sanity limits). The class bisection's changes lie
    inside the gradient's intervals."""
    r = critical_omega(params, 2, sign=-1, orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS, tol=2e-3)
    b = critical_omega(params, 2, sign=-1, orbits=SEARCH_ORBITS, method="bisection", tol=2e-3)
    for s, ref, rigid in ((r.pendulum, b.pendulum, math.sqrt(3)), (r.spinning, b.spinning, math.sqrt(5))):
        assert (s.method, s.quantity, s.converged_by, s.note) == ("gradient", TAUT_BOUNDARY, "residual", ""), s
        assert abs(s.residual) < 1e-6 and abs(s.value - rigid) < 0.01 and 0 < s.solves <= 12
        assert s.interval == pytest.approx((s.value - 0.02, s.value + 0.02))
        assert s.interval[0] <= ref.interval[0] and ref.interval[1] <= s.interval[1], (s.interval, ref.interval)


@pytest.mark.slow  # 10 s
def test_gradient_falls_back_where_the_taut_boundary_is_not_the_class_change(params):
    """Situation 1 (mother free), 2 orbits, pendulum limit: the taut boundary (1.498) is
    where a tether first grazes slack, but that slack does not collapse, and the classes
    change only near 1.59 (branch: fallback). The result is then the class boundary,
    the same as the bisection's, with the reason and the Newton history kept."""
    kw = dict(sign=-1, orbits=SEARCH_ORBITS, boundaries="pendulum", tol=2e-3)
    r = critical_omega(params, 1, indicator=SEARCH_SETTINGS, **kw).pendulum
    b = critical_omega(params, 1, method="bisection", **kw).pendulum
    assert (r.method, r.quantity) == ("bisection", CLASS_BOUNDARY), r
    assert r.note.startswith("fallback to the class boundary") and "pendulum-like / pendulum-like" in r.note
    root, g, _ = r.history[-1]
    assert abs(g) < 1e-6 and abs(root - 1.498) < 0.005 and r.solves == len(r.history)
    assert r.interval[0] > root + 0.05
    assert abs(np.mean(r.interval) - np.mean(b.interval)) < 0.01


def test_sensitivities_equal_finite_differences_of_the_root(params):
    """Implicit-function theorem vs re-solving g(omega_c, p) = 0 at p (1 ± h)."""
    f0 = lambda x: (lambda g: (g[0], -g[1]))(_g(params, 2, -x, "pendulum"))
    x0, g0, _, by, hist = newton_in_bracket(f0, 1.70, 1.76, 1e-10, 1e-11, 30)
    assert by == "residual"
    search = BoundarySearch("pendulum", TAUT_BOUNDARY, x0, (1.70, 1.76), False, math.nan, 1, "gradient", True, "residual", g0, 0)
    sens = critical_sensitivities(params, 2, search, orbits=ORBITS, indicator=SETTINGS)
    for name in ("axial_stiffness_N", "rest_length_m", "mass_kg", "orbit_rate_rad_s"):
        value = getattr(params, name)
        roots = []
        for s in (1, -1):
            p = lj.FormationParams(**{**{f: getattr(params, f) for f in ("mass_kg", "rest_length_m", "axial_stiffness_N", "orbit_rate_rad_s", "mu_m3_s2")}, name: value * (1 + s * 1e-2)})
            f = lambda x, p=p: (lambda g: (g[0], -g[1]))(_g(p, 2, -x, "pendulum"))
            guess = x0 + s * 1e-2 * value * sens[name]  # first-order prediction: a narrow bracket, few steps
            roots.append(newton_in_bracket(f, guess - 2e-3, guess + 2e-3, 1e-10, 1e-11, 30)[0])
        fd = (roots[0] - roots[1]) / (2e-2 * value)
        assert sens[name] == pytest.approx(fd, rel=1e-3, abs=1e-9 / value), name
    jump = BoundarySearch("pendulum", TAUT_BOUNDARY, x0, (1.70, 1.76), False, math.nan, 1, "gradient", True, "bracket", 0.3, 0)
    with pytest.raises(ValueError, match="converged by residual.*'bracket'"):
        critical_sensitivities(params, 2, jump, orbits=ORBITS, indicator=SETTINGS)


def test_boundary_curve_is_continuous_and_on_the_class_change(params):
    curve = boundary_curve(params, 2, "pendulum", [0.0, 0.1, 0.2], orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS, start=1.73)
    w = np.asarray(curve["omega_c"])
    assert bool(curve["converged"].all()) and set(curve["converged_by"].values) == {"residual"}
    assert np.all(np.abs(curve["g"].values) < 1e-6)
    assert np.all(np.abs(np.diff(w)) < 0.1)
    # The taut boundary is a lower bound of the class change (brief slack need not collapse
    # within the horizon): pendulum-like just below it, and the class changes within 0.03 above.
    offsets = np.array([-0.01, 0.005, 0.01, 0.02, 0.03])
    th = curve["theta0"].values.repeat(offsets.size)
    om = -(w[:, None] + offsets[None, :]).ravel()
    m = np.asarray(lj.sweep(params, 2, th, om, paired=True, orbits=SEARCH_ORBITS, prestretch=True, progress=False)["motion"]).reshape(w.size, -1)
    assert np.all(m[:, 0] == lj.Motion.PENDULUM)
    assert np.all(np.any(m[:, 1:] != lj.Motion.PENDULUM, axis=1))


def test_bad_requests(params):
    r = critical_omega(params, 2, lo=0.1, hi=0.5, orbits=ORBITS, indicator=SETTINGS, step=0.2)
    assert all(math.isnan(s.value) and "no change" in s.note and not s.converged for s in (r.pendulum, r.spinning))
    with pytest.raises(ValueError, match="theta0"):
        critical_omega(params, 2, theta0=math.pi / 2, orbits=ORBITS)
    with pytest.raises(ValueError, match="method"):
        critical_omega(params, 2, method="newton")
    with pytest.raises(ValueError, match="check must be one of"):
        critical_omega(params, 2, check="global")
    with pytest.raises(ValueError, match="boundaries must be one of"):
        lj.critical_values(params, 2, boundaries="pendulum_limit")
    with pytest.raises(ValueError, match="sign"):
        lj.critical_values(params, 2, sign=0)
    with pytest.raises(ValueError, match="scan_step must be finite and > 0"):
        lj.critical_values(params, 2, scan_step=0.0)


@pytest.mark.slow
def test_situation1_published_values_and_the_gradient(params):
    """Situation 1, omega0 < 0, 10 orbits: from the paper's start both class boundaries are
    clean and within 0.03 of the published 1.33 / 1.83; the gradient search is accepted on
    both (branch: gradient) and its taut boundaries lie within 0.01 of the pre-stretched
    class boundaries (measured: 1.3370 / 1.8226 against 1.344 / 1.8226)."""
    paper = lj.critical_values(params, 1, sign=-1, tol=5e-3)
    for s, published in ((paper.pendulum, 1.33), (paper.spinning, 1.83)):
        assert not s.fragmented and abs(s.value - published) < 0.03, s
    r = critical_omega(params, 1, sign=-1)
    b = critical_omega(params, 1, sign=-1, method="bisection", tol=5e-3)
    for s, ref in ((r.pendulum, b.pendulum), (r.spinning, b.spinning)):
        assert s.method == "gradient", s.note
        assert abs(s.value - np.mean(ref.interval)) < 0.01


@pytest.mark.slow  # five gradient searches; the implicit-function theorem is also checked above, against re-solved roots
def test_sensitivities_equal_finite_differences_of_the_whole_search(params):
    """IFT sensitivities vs central differences of `critical_omega` itself, re-run from its
    coarse class grid at p (1 ± 1e-3) for each of EA, L0, m, Omega (situation 2, 2 orbits;
    branch: gradient, each time)."""
    kw = dict(sign=-1, orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS, boundaries="pendulum")
    base = critical_omega(params, 2, **kw).pendulum
    assert base.method == "gradient", base.note
    sens = critical_sensitivities(params, 2, base, orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS)
    fields = ("mass_kg", "rest_length_m", "axial_stiffness_N", "orbit_rate_rad_s", "mu_m3_s2")
    for name in ("axial_stiffness_N", "rest_length_m", "mass_kg", "orbit_rate_rad_s"):
        value, values = getattr(params, name), []
        for s in (1, -1):
            p = lj.FormationParams(**{**{f: getattr(params, f) for f in fields}, name: value * (1 + s * 1e-3)})
            search = critical_omega(p, 2, **kw).pendulum
            assert search.method == "gradient", (name, search.note)
            values.append(search.value)
        fd = (values[0] - values[1]) / (2e-3 * value)
        assert sens[name] == pytest.approx(fd, rel=1e-3), name
