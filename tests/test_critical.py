"""Critical spin rates: gradient vs bisection, exact derivatives, sensitivities."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.analyses.boundary import IndicatorSettings, indicator_jvp
from ltsf_jax.analyses.critical import BoundarySearch, critical_omega, newton_in_bracket
from ltsf_jax.analyses.sensitivity import boundary_curve, critical_sensitivities
from ltsf_jax.physics.dynamics import make_model

ORBITS = 1.0
SETTINGS = IndicatorSettings(n_save=401)
# The class change needs time to develop: over 1 orbit the situation-2 collapse is reached
# only at 1.755 (taut boundary 1.729); over 2 orbits the two are 0.005 apart.
SEARCH_ORBITS = 2.0
SEARCH_SETTINGS = IndicatorSettings(n_save=801)


def _g(params, situation, w, boundary, tangent=(1.0, 0.0, 0.0), theta0=0.0, orbits=ORBITS):
    model = make_model(params.rho, params.kappa, situation)
    g, dg = indicator_jvp(model, theta0, w, jnp.asarray(tangent), boundary, jnp.asarray(2 * math.pi * orbits), SETTINGS)
    return float(g), float(dg)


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


def test_gradient_agrees_with_bisection_and_theory(params):
    """Situation 2: Newton on the taut boundary vs the class bisection vs the rigid limits.

    The rigid dumbbell goes slack at the 60° turning point for omega0 > sqrt(3) Omega
    (docs/model.md §7 sanity limits); the taut boundary is that event for the elastic tether.
    The classes change a little later and, between, are fragmented: round-off moves the
    bisection's pendulum limit between 1.7336 and 1.7404 (root 1.7287, measured), so a
    gradient value is accepted only within 0.01 of the bisection.
    """
    r = critical_omega(params, 2, sign=-1, orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS, tol=2e-3)
    b = critical_omega(params, 2, sign=-1, orbits=SEARCH_ORBITS, method="bisection", tol=2e-3)
    for search, rigid in ((r.pendulum, math.sqrt(3)), (r.spinning, math.sqrt(5))):
        # Spinning onset: the taut boundary is where the spin at the top can no longer keep
        # the tether taut, sqrt(5) Omega for the rigid dumbbell (omega_top^2 = omega0^2 - 4 < 1).
        root, g, _ = min(search.history, key=lambda h: abs(h[1]))
        assert abs(g) < 1e-6 and abs(root - rigid) < 0.01, search  # slope ~5.6: |root error| < 2e-7
        reference = b.pendulum if search.boundary == "pendulum" else b.spinning
        if search.method == "gradient":
            assert search.converged and abs(search.value - reference.value) <= 0.01
        else:  # fragmented classes (measured: bisection 2.2189-2.2279 vs root 2.2352 for the onset)
            assert "fallback" in search.note and search.value == reference.value


def test_sensitivities_equal_finite_differences_of_the_root(params):
    """Implicit-function theorem vs re-solving g(omega_c, p) = 0 at p (1 ± h)."""
    model = make_model(params.rho, params.kappa, 2)
    f0 = lambda x: (lambda g: (g[0], -g[1]))(_g(params, 2, -x, "pendulum"))
    x0, _, _, ok, hist = newton_in_bracket(f0, 1.70, 1.76, 1e-10, 1e-11, 30)
    assert ok
    search = BoundarySearch("pendulum", x0, hist[-1][1], True, "gradient", len(hist), (1.70, 1.76))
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


def test_boundary_curve_is_continuous_and_on_the_class_change(params):
    curve = boundary_curve(params, 2, "pendulum", [0.0, 0.1, 0.2], orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS, start=1.73)
    w = np.asarray(curve["omega_c"])
    assert bool(curve["converged"].all())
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
    with pytest.raises(ValueError, match="no class change"):
        critical_omega(params, 2, lo=0.1, hi=0.5, orbits=ORBITS, indicator=SETTINGS)
    with pytest.raises(ValueError, match="theta0"):
        critical_omega(params, 2, theta0=math.pi / 2, orbits=ORBITS)
    with pytest.raises(ValueError, match="method"):
        critical_omega(params, 2, method="newton")
    with pytest.raises(ValueError, match="sign"):
        lj.critical_values(params, 2, sign=0)


@pytest.mark.slow
def test_situation1_gradient_and_bisection_table(params):
    """Paper's situation 1 (10 orbits): gradient and bisection within 0.01, near the published values.

    Measured: gradient 1.3374 / 1.8225, bisection (pre-stretched) 1.3439 / 1.8225.
    """
    r = critical_omega(params, 1, sign=-1)
    b = critical_omega(params, 1, sign=-1, method="bisection")
    for s, v in ((r.pendulum, b.pendulum_limit), (r.spinning, b.spinning_onset)):
        if s.method == "gradient":
            assert s.converged and abs(s.value - v) < 0.01
    assert abs(b.pendulum_limit - 1.33) < 0.03 and abs(b.spinning_onset - 1.83) < 0.03


@pytest.mark.slow  # five gradient searches; the implicit-function theorem is also checked above, against re-solved roots
def test_sensitivities_equal_finite_differences_of_the_whole_search(params):
    """IFT sensitivities vs central differences of `critical_omega` itself, re-run from its
    coarse class grid at p (1 ± 1e-3) for each of EA, L0, m, Omega (situation 2, 2 orbits;
    class checks at ±0.03, where the classes have changed on every run, see above)."""
    kw = dict(sign=-1, orbits=SEARCH_ORBITS, indicator=SEARCH_SETTINGS, tol=2e-3, check_width=0.03)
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
