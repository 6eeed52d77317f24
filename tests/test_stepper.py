"""The unrolled Runge–Kutta step and the error norm of the batched loop against diffrax."""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.dynamics import full_components, full_field_components, stack_full
from ltsf_jax.stepper import erk_step, rms_error_ratio


@pytest.mark.parametrize("solver", [diffrax.Tsit5(), diffrax.Dopri5(), diffrax.Dopri8()])
def test_erk_step_equals_diffrax_step(params, solver):
    """Same tableau, same step: new state, error estimate and last stage to round-off,
    on the stacked state and on the component tuple of the batched loop."""
    model = lj.make_model(params.rho, params.kappa, 1)
    y0 = lj.initial_full(model, 0.4, -2.0, False)
    tau0, dt = 0.3, 0.01  # a fifth of a tether period
    term = diffrax.ODETerm(lj.full_vector_field)
    state = solver.init(term, tau0, tau0 + dt, y0, model)
    y_ref, err_ref, _, _, result = solver.step(term, tau0, tau0 + dt, y0, model, state, made_jump=False)
    assert result == diffrax.RESULTS.successful
    f0 = lj.full_vector_field(tau0, y0, model)
    y1, err, f1 = erk_step(lj.full_vector_field, tau0, y0, f0, dt, model, type(solver).tableau)
    np.testing.assert_allclose(y1, y_ref, rtol=0, atol=1e-12)  # sums taken in another order: ~1e-13 measured
    np.testing.assert_allclose(err, err_ref, rtol=0, atol=1e-13)
    np.testing.assert_allclose(f1, lj.full_vector_field(tau0 + dt, y1, model), rtol=0, atol=1e-13)
    assert float(jnp.max(jnp.abs(err))) > 1e-10  # a real error estimate (well above the tolerances)
    c1, c_err, _ = erk_step(full_field_components, tau0, full_components(y0), full_components(f0), dt, model, type(solver).tableau)
    np.testing.assert_allclose(stack_full(c1), y1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(stack_full(c_err), err, rtol=0, atol=1e-15)


def test_erk_step_needs_fsal():
    with pytest.raises(ValueError, match="first-same-as-last"):
        erk_step(lambda t, y, a: y, 0.0, jnp.ones(2), jnp.ones(2), 0.1, None, diffrax.Heun.tableau)


def test_rms_error_ratio_is_diffraxs_norm():
    """``RMS(err / (atol + rtol max(|y0|, |y1|)))`` as diffrax's PID controller takes it;
    NaN as soon as one new element is not finite; ``count`` sets the mean's size."""
    rng = np.random.default_rng(1)
    y0, y1, err = (jnp.asarray(rng.normal(size=7)) for _ in range(3))
    rtol, atol = 1e-6, 1e-8
    expected = math.sqrt(np.mean((np.asarray(err) / (atol + rtol * np.maximum(np.abs(y0), np.abs(y1)))) ** 2))
    assert float(rms_error_ratio(y0, y1, err, rtol, atol)) == pytest.approx(expected, rel=1e-14)
    parts = lambda a: (a[:3], a[3:])  # a pytree of two leaves: the same norm
    assert float(rms_error_ratio(parts(y0), parts(y1), parts(err), rtol, atol)) == pytest.approx(expected, rel=1e-14)
    # zeros appended and counted: the norm of the longer state
    assert float(rms_error_ratio(y0, y1, err, rtol, atol, count=14)) == pytest.approx(expected / math.sqrt(2), rel=1e-14)
    for bad in (jnp.inf, -jnp.inf, jnp.nan):
        assert np.isnan(float(rms_error_ratio(y0, y1.at[4].set(bad), err, rtol, atol)))
