"""The unrolled Runge–Kutta step and the error norm of the batched loop against diffrax."""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.physics.dynamics import full_components, full_field_components, stack_full
from ltsf_jax.solvers.stepper import erk_step, rms_error_ratio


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


def _splitting_flow(model, settings, y0, orbits, steps_per_orbit):
    """The full state after ``orbits`` of `splitting_step` on the loop's layout for ``settings``."""
    from ltsf_jax.solvers.backend import OwnBuffer
    from ltsf_jax.solvers.layouts import splitting_parts
    from ltsf_jax.solvers.loop import SPLITTINGS
    from ltsf_jax.solvers.stepper import splitting_step

    system = settings.layout(model, stacked=False)
    n = round(orbits * steps_per_orbit)
    dt = 2 * math.pi * orbits / n
    scheme = SPLITTINGS["blanes_moan4"]
    parts = splitting_parts(system, model, dt, scheme, OwnBuffer(1.0))

    @jax.jit
    def run(y0):
        y = system.state(y0)
        g = parts.kick_field(0.0, y)
        y, _ = jax.lax.fori_loop(0, n, lambda k, c: splitting_step(*parts, k * dt, c[0], c[1], dt, scheme), (y, g))
        return jnp.stack(y)

    return np.asarray(run(y0)), system


@pytest.mark.parametrize("reduce_plane", [True, pytest.param(False, marks=pytest.mark.slow)])  # False: 9 s, all 18 components
def test_splitting_is_fourth_order_against_scipy(params, reduce_plane):
    """A taut start of situation 1 (mother free), one orbit: the splitting's error against
    scipy's DOP853 at rtol 1e-13 falls 16-fold per halving of the step (order 4), on the
    12 in-plane components and on all 18, whose flights turn the velocities exactly."""
    from scipy.integrate import solve_ivp

    from ltsf_jax.solvers.record import LoopSettings

    model = lj.make_model(params.rho, params.kappa, 1)
    y0 = lj.initial_full(model, 0.3, -0.5, True)
    field = jax.jit(lambda t, y: lj.full_vector_field(t, y.reshape(2, 3, 3), model).reshape(-1))
    ref = solve_ivp(lambda t, y: np.asarray(field(t, jnp.asarray(y))), (0.0, 2 * math.pi), np.asarray(y0).reshape(-1),
                    method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1].reshape(2, 3, 3)
    settings = LoopSettings(solver="blanes_moan4", reduce_plane=reduce_plane)
    errors = []
    for spo in (1024, 2048, 4096):
        y, system = _splitting_flow(model, settings, y0, 1.0, spo)
        errors.append(np.max(np.abs(y - np.asarray(system.state(ref)))))
    assert errors[0] < 1e-6  # measured 4.4e-7, 2.5e-8, 1.5e-9 (Tsit5 at rtol 1e-8: 2.7e-7 in 1686 steps)
    for coarse, fine in zip(errors, errors[1:]):
        assert 11 < coarse / fine < 22
