"""Gravity-gradient (tidal) acceleration and potential against 50-digit mpmath (docs/model.md §1).

The reference is the textbook formula ``g(r) + Omega^2 (x, 0, z - r_O)``,
``g(r) = -mu (r - R)/|r - R|^3``, evaluated with mpmath at 50 significant digits on the
very float64 (or float32) numbers that the code under test receives. The circular orbit
is defined by the code's own ``r_O`` (``rho`` in the L0 unit) and ``Omega``, with
``mu = Omega^2 r_O^3`` taken exactly; otherwise the float64 rounding of
``r_O = (mu/Omega^2)^(1/3)`` (1 ulp of 7e6 m) would itself leave a residual
``3 Omega^2 delta r_O`` at the origin, a property of the *definition* of the frame, not of
the cancellation that these tests are about.

Measured (seeded points, radii log-uniform in [1e-4, 3] L0, plus 10-100 L0):
stable float64 max relative error 6.3e-16 (median 1.4e-16); naive float64 (SI) 1.3e-8
(median 3.3e-12), i.e. > 1e7 times worse at the worst point and ~2e4 times at the median;
stable float32 3.4e-7 (median 8e-8); naive float32 up to 1400 % (median 0.3 %, 6 % below
100 m offsets), i.e. garbage for mother-sized offsets.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mpmath
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.physics.gravity import tidal_acceleration, tidal_acceleration_m_s2, tidal_potential

DPS = 50


# --------------------------------------------------------------------------------------
# Independent references (mpmath, 50 digits)
# --------------------------------------------------------------------------------------
def _mp_accel(r, r_orbit, omega=1.0):
    """``g(r) + Omega^2 (x, 0, z - r_O)`` with ``mu = Omega^2 r_O^3``, all inputs exact."""
    with mpmath.workdps(DPS):
        x, y, z = (mpmath.mpf(float(c)) for c in r)
        rO, w = mpmath.mpf(r_orbit), mpmath.mpf(omega)
        mu = w * w * rO**3
        n2 = x * x + y * y + (z - rO) ** 2
        n3 = n2 * mpmath.sqrt(n2)
        return [
            -mu * x / n3 + w * w * x,
            -mu * y / n3,
            -mu * (z - rO) / n3 + w * w * (z - rO),
        ]


def _mp_potential(r, r_orbit, omega=1.0):
    """``U(r) - U(0)`` with ``U = -mu/|r - R| - Omega^2 (x^2 + (z - r_O)^2)/2`` (a = -grad U)."""
    with mpmath.workdps(DPS):
        x, y, z = (mpmath.mpf(float(c)) for c in r)
        rO, w = mpmath.mpf(r_orbit), mpmath.mpf(omega)
        mu = w * w * rO**3

        def u(x, y, z):
            return -mu / mpmath.sqrt(x * x + y * y + (z - rO) ** 2) - w * w * (x * x + (z - rO) ** 2) / 2

        return u(x, y, z) - u(0, 0, 0)


def _to_float(rows):
    return np.array([[float(c) for c in row] for row in rows])


def _points(n=160, seed=0):
    """Random directions; radii log-uniform in [1e-4, 3] (units of L0) plus a few far ones."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    radii = 10.0 ** rng.uniform(-4.0, np.log10(3.0), n)
    pts = d * radii[:, None]
    extra = np.array(
        [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.6, -0.3, 0.74],
         [10.0, -3.0, 25.0], [-40.0, 70.0, -100.0], [1e-6, 0.0, 2e-6]]
    )
    return np.concatenate([pts, extra])


def _rel_err(a, ref):
    return np.linalg.norm(np.asarray(a, dtype=np.float64) - ref, axis=-1) / np.linalg.norm(ref, axis=-1)


def _naive_si(r_m, params, dtype):
    """What one writes first: ``-mu (r - R)/|r - R|^3 + Omega^2 (x, 0, z - r_O)`` in ``dtype``."""
    f = dtype
    r_m = np.asarray(r_m, dtype=f)
    W, rO = f(params.orbit_rate_rad_s), f(params.rho * params.rest_length_m)
    mu = f(float(params.orbit_rate_rad_s) ** 2 * float(params.rho * params.rest_length_m) ** 3)
    d = r_m - np.array([0.0, 0.0, rO], dtype=f)
    nd = np.sqrt(np.sum(d * d, axis=-1))
    cent = W * W * np.stack([r_m[:, 0], np.zeros_like(r_m[:, 0]), r_m[:, 2] - rO], axis=-1)
    out = -mu * d / (nd**3)[:, None] + cent
    assert out.dtype == f
    return out


# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pts():
    return _points()


def test_stable_form_float64_matches_mpmath_and_naive_does_not(params, pts):
    rho = params.rho
    ref = _to_float([_mp_accel(r, rho) for r in pts])
    got = tidal_acceleration(jnp.asarray(pts), rho)
    assert got.dtype == jnp.float64
    err = _rel_err(got, ref)
    assert err.max() < 2e-15, err.max()  # measured 6.3e-16

    # Same points in SI through the public SI wrapper; reference with r_O = rho * L0 exactly.
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    pts_m = pts * L0
    with mpmath.workdps(DPS):
        rO = mpmath.mpf(rho) * mpmath.mpf(L0)
    ref_si = _to_float([_mp_accel(r, rO, W) for r in pts_m])
    err_si = _rel_err(tidal_acceleration_m_s2(params, jnp.asarray(pts_m)), ref_si)
    assert err_si.max() < 2e-15, err_si.max()  # measured 6.0e-16

    # The naive sum loses ~log10(r_O/|r|) digits: far worse than 100x the stable form.
    err_naive = _rel_err(_naive_si(pts_m, params, np.float64), ref_si)
    assert err_naive.max() > 100 * err_si.max(), (err_naive.max(), err_si.max())  # 1.3e-8 vs 6e-16
    assert np.median(err_naive) > 100 * np.median(err_si)  # 3.3e-12 vs 1.7e-16


def test_origin_is_exact_equilibrium(params):
    a = tidal_acceleration(jnp.zeros(3), params.rho)
    assert np.all(np.asarray(a) == 0.0)
    assert float(tidal_potential(jnp.zeros(3), params.rho)) == 0.0


def test_stable_form_float32_accurate_where_naive_is_garbage(params, pts):
    rho32 = np.float32(params.rho)
    p32 = pts.astype(np.float32)
    got = tidal_acceleration(jnp.asarray(p32), rho32)
    assert got.dtype == jnp.float32
    # Reference on exactly the float32 inputs (and the float32 orbit radius).
    ref = _to_float([_mp_accel(r, float(rho32)) for r in p32.astype(np.float64)])
    err = _rel_err(got, ref)
    assert err.max() < 2e-6, err.max()  # measured 3.4e-7 (float32 eps 6e-8)

    # SI, float32 end to end (weakly typed Python params keep float32).
    L0, W = params.rest_length_m, params.orbit_rate_rad_s
    pts_m = (pts * L0).astype(np.float32)
    got_si = tidal_acceleration_m_s2(params, jnp.asarray(pts_m))
    assert got_si.dtype == jnp.float32
    with mpmath.workdps(DPS):
        rO = mpmath.mpf(params.rho) * mpmath.mpf(L0)
    ref_si = _to_float([_mp_accel(r, rO, W) for r in pts_m.astype(np.float64)])
    err_si = _rel_err(got_si, ref_si)
    assert err_si.max() < 2e-6, err_si.max()  # measured 3.2e-7

    err_naive = _rel_err(_naive_si(pts_m, params, np.float32), ref_si)
    small = np.linalg.norm(pts, axis=1) < 1e-2  # offsets below 100 m, e.g. a drifting mother
    assert np.median(err_naive[small]) > 1e-2, np.median(err_naive[small])  # measured 6 %
    assert err_naive[small].min() > 1e3 * err_si.max()  # measured >= 8e-4
    assert err_naive.max() > 1.0, err_naive.max()  # measured 14 (1400 %, at 1e-6 L0)


def test_potential_gradient_is_minus_acceleration(params, pts):
    rho = params.rho
    grad = jax.vmap(jax.grad(lambda r: tidal_potential(r, rho)))(jnp.asarray(pts))
    acc = tidal_acceleration(jnp.asarray(pts), rho)
    err = _rel_err(-grad, np.asarray(acc))
    assert err.max() < 1e-13, err.max()


def test_potential_against_mpmath(params, pts):
    rho = params.rho
    ref = np.array([float(_mp_potential(r, rho)) for r in pts])
    got = np.asarray(tidal_potential(jnp.asarray(pts), rho))
    # Natural scale of U - U(0) is Omega^2 |r|^2 (Hill: (y^2 - 3 z^2)/2), which can vanish
    # on a cone; measure the error on that scale.
    scale = np.sum(pts * pts, axis=1)
    err = np.abs(got - ref) / scale
    assert err.max() < 5e-15, err.max()
    # Leading order is Hill's tidal potential.
    near = np.linalg.norm(pts, axis=1) < 1e-2
    hill = 0.5 * (pts[:, 1] ** 2 - 3.0 * pts[:, 2] ** 2)
    assert np.all(np.abs(got[near] - hill[near]) <= 1e-2 * scale[near])


def test_public_names_are_exported():
    """The gravity used by the model is the one under test."""
    from ltsf_jax.physics import dynamics, gravity

    assert dynamics.tidal_components is gravity.tidal_components
    assert callable(lj.full_vector_field)
