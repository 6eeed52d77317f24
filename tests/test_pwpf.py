"""PWPF modulator (docs/model.md §8): closed-form static characteristics, surrogate limit, inputs."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ltsf_jax.control.pwpf import (
    PWPF,
    PWPFState,
    characteristics_from_pulses,
    measure_characteristics,
    simulate_pwpf,
    static_characteristics,
)

COMMANDS = np.array([0.12, 0.15, 0.3, 0.5, 0.7, 0.9, 1.0, 1.02, -0.5, -0.9])


def _independent_closed_form(K, tau, u_on, u_off, r):
    """Textbook forms, written out separately from the library (pulsing range only)."""
    h = u_on - u_off
    r = abs(r)
    t_on = -tau * math.log(1.0 - h / (u_on - K * (r - 1.0)))
    t_off = -tau * math.log(1.0 - h / (K * r - u_off))
    return t_on, t_off, 1.0 / (t_on + t_off), t_on / (t_on + t_off)


def test_closed_form_matches_textbook_expression():
    p = PWPF(gain=4.5, time_constant_s=0.15, u_on=0.45, u_off=0.15)
    cf = static_characteristics(p, COMMANDS)
    for i, r in enumerate(COMMANDS):
        ref = _independent_closed_form(4.5, 0.15, 0.45, 0.15, r)
        got = [float(x[i]) for x in cf]
        np.testing.assert_allclose(got, ref, rtol=1e-12)
    # Minimum pulse at the dead-zone edge: -tau ln(1 - h/K).
    assert float(p.min_on_time_s) == pytest.approx(-0.15 * math.log(1 - 0.3 / 4.5), rel=1e-12)
    edge = static_characteristics(p, p.dead_zone * (1 + 1e-9))
    assert float(edge.on_time_s) == pytest.approx(float(p.min_on_time_s), rel=1e-6)


@pytest.mark.parametrize(
    "pwpf",
    [
        PWPF(gain=4.5, time_constant_s=0.15, u_on=0.45, u_off=0.15),
        PWPF(gain=2.0, time_constant_s=0.4, u_on=0.6, u_off=0.1),
        PWPF(gain=4.5, time_constant_s=0.15, u_on=0.45, u_off=0.15, min_pulse_s=0.03),
    ],
    ids=["wie", "soft", "min_pulse"],
)
def test_measured_characteristics_match_closed_forms_within_1_percent(pwpf):
    tau = float(pwpf.time_constant_s)
    frac = np.array([0.05, 0.15, 0.3, 0.5, 0.7, 0.85, 0.97, -0.5])
    rd, rs = float(pwpf.dead_zone), float(pwpf.saturation)
    commands = np.sign(frac) * (rd + np.abs(frac) * (rs - rd))
    cf = static_characteristics(pwpf, commands)
    period_max = float(jnp.max(1.0 / cf.frequency_hz))
    m = measure_characteristics(pwpf, commands, dt_s=tau / 5000, duration_s=25 * period_max)
    for name in ("on_time_s", "off_time_s", "frequency_hz", "duty_cycle"):
        err = np.abs(np.asarray(getattr(m, name)) / np.asarray(getattr(cf, name)) - 1.0)
        assert err.max() < 1e-2, (name, err)
    # the errors are the O(dt) switch quantisation: far below 1 %
    assert np.abs(np.asarray(m.duty_cycle) / np.asarray(cf.duty_cycle) - 1).max() < 2e-3


def test_dead_zone_and_saturation():
    p = PWPF()
    r = np.array([0.0, 0.05, 0.099, 1.04, 1.5, -1.5])
    cf = static_characteristics(p, r)
    np.testing.assert_array_equal(np.asarray(cf.duty_cycle), [0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(np.asarray(cf.frequency_hz), 0.0)
    m = measure_characteristics(p, r, dt_s=1e-3, duration_s=10.0)
    np.testing.assert_array_equal(np.asarray(m.duty_cycle), [0, 0, 0, 1, 1, 1])
    _, u = simulate_pwpf(p, np.broadcast_to(r, (10000, r.size)), 1e-3)
    # the sign of the pulse follows the command
    np.testing.assert_array_equal(np.asarray(u[-1]), [0, 0, 0, 1, 1, -1])


def test_mean_output_is_command_minus_mean_filter_over_gain():
    """Time average of the filter equation: mean(u) = r - mean(f)/K (static error)."""
    p = PWPF()
    r = jnp.array([0.3, 0.6, 0.9])
    dt = 1e-4
    n = 200_000
    state = p.init(r.shape)

    def body(s, _):
        s2, u = p.step(s, r, dt)
        return s2, (u, s.filter)

    _, (u, f) = jax.lax.scan(body, state, None, length=n)
    k = n // 10
    lhs = np.asarray(u[k:].mean(0))
    rhs = np.asarray(r - f[k:].mean(0) / p.gain)
    np.testing.assert_allclose(lhs, rhs, atol=2e-3)


def test_outputs_are_ternary_and_vectorised_over_axes():
    p = PWPF()
    key = jax.random.PRNGKey(0)
    cmds = jax.random.uniform(key, (500, 3, 2), minval=-1.2, maxval=1.2)
    state, u = simulate_pwpf(p, cmds, 0.004)
    assert isinstance(state, PWPFState) and state.filter.shape == (3, 2)
    assert set(np.unique(np.asarray(u))) <= {-1.0, 0.0, 1.0}
    # each axis evolves independently: equals a run of that axis alone
    _, u01 = simulate_pwpf(p, cmds[:, 0, 1], 0.004)
    np.testing.assert_array_equal(np.asarray(u[:, 0, 1]), np.asarray(u01))


def test_minimum_pulse_is_respected():
    p = PWPF(min_pulse_s=0.05)
    dt = 1e-3
    _, u = simulate_pwpf(p, np.full(5000, 0.5), dt)
    on = np.r_[False, np.asarray(u) > 0.5, False]
    starts, ends = np.flatnonzero(np.diff(on.astype(int)) == 1), np.flatnonzero(np.diff(on.astype(int)) == -1)
    lengths = (ends - starts)[:-1]  # the last pulse may be cut by the record's end
    assert lengths.size > 10 and lengths.min() * dt >= 0.05 - 1e-12
    # unconstrained, the pulse at r = 0.5 would be about 17.7 ms
    assert float(static_characteristics(PWPF(), 0.5).on_time_s) < 0.02


def test_minimum_pulse_chatter_is_flagged_and_alternates():
    """A minimum pulse long enough to drive f below -U_on fires the opposite valve."""
    p = PWPF(min_pulse_s=0.05)
    assert np.isnan(float(static_characteristics(p, 0.12).on_time_s))
    _, u = simulate_pwpf(p, np.full(3000, 0.12), 1e-3)
    u = np.asarray(u)
    assert (u < 0).any() and (u > 0).any()


def _sine_commands(n=4000, dt=2e-3):
    t = np.arange(n) * dt
    return jnp.asarray(np.stack([0.8 * np.sin(2 * np.pi * 0.7 * t), 0.5 * np.cos(2 * np.pi * 0.3 * t) + 0.2], -1))


def test_surrogate_converges_to_hard_as_temperature_goes_to_zero():
    hard = PWPF()
    cmds = _sine_commands()
    dt = 2e-3
    _, u_hard = simulate_pwpf(hard, cmds, dt)
    impulse_hard = jnp.cumsum(u_hard, axis=0) * dt
    errs = []
    for T in (0.1, 1e-3, 1e-4, 1e-5, 1e-6):
        _, u = simulate_pwpf(hard.smooth(T), cmds, dt)
        errs.append(float(jnp.mean(jnp.abs(u - u_hard))))
        # pulse timing shifts, but the delivered impulse stays close at every temperature
        assert float(jnp.max(jnp.abs(jnp.cumsum(u, axis=0) * dt - impulse_hard))) < 0.05
    assert all(b < a for a, b in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.02 * errs[0]
    _, u_tiny = simulate_pwpf(hard.smooth(1e-9), cmds, dt)
    np.testing.assert_array_equal(np.asarray(u_tiny), np.asarray(u_hard))
    # the surrogate's static characteristics converge too
    r = np.array([0.3, 0.7])
    cf = static_characteristics(hard, r)
    m = measure_characteristics(hard.smooth(1e-5), r, dt_s=1e-4, duration_s=2.0)
    np.testing.assert_allclose(np.asarray(m.duty_cycle), np.asarray(cf.duty_cycle), rtol=1e-2)
    # a temperature above the filter's step-to-step change slides into continuous modulation
    warm = measure_characteristics(hard.smooth(1e-4), r, dt_s=1e-4, duration_s=2.0)
    assert float(warm.duty_cycle[0]) == 0.0


def test_surrogate_is_differentiable_in_its_parameters():
    cmds = _sine_commands(n=1000)

    def loss(theta):
        p = PWPF(gain=theta[0], time_constant_s=theta[1], u_on=theta[2], u_off=theta[3]).smooth(0.05)
        _, u = simulate_pwpf(p, cmds, 2e-3)
        return jnp.mean((u - cmds) ** 2)

    theta = jnp.array([4.5, 0.15, 0.45, 0.15])
    g = jax.grad(loss)(theta)
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)
    # matches a central finite difference
    e = jnp.zeros(4).at[0].set(1e-5)
    fd = (loss(theta + e) - loss(theta - e)) / 2e-5
    assert float(g[0]) == pytest.approx(float(fd), rel=1e-4, abs=1e-9)


@settings(deadline=None, max_examples=30)
@given(
    K=st.floats(1.0, 10.0),
    u_on=st.floats(0.1, 1.0),
    frac=st.floats(0.0, 0.9),
    a=st.floats(0.0, 1.0),
)
def test_duty_cycle_monotone_and_within_bounds(K, u_on, frac, a):
    p = PWPF(gain=K, time_constant_s=0.2, u_on=u_on, u_off=frac * u_on)
    r = np.linspace(0.0, 1.5, 301)
    duty = np.asarray(static_characteristics(p, r).duty_cycle)
    assert np.all((duty >= 0) & (duty <= 1))
    assert np.all(np.diff(duty) >= -1e-12)
    # finite, positive times in the pulsing range
    r0 = float(p.dead_zone + a * (p.saturation - p.dead_zone))
    if p.dead_zone < r0 < p.saturation:
        c = static_characteristics(p, r0)
        assert float(c.on_time_s) > 0 and float(c.off_time_s) > 0 and np.isfinite(float(c.frequency_hz))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(gain=0.0), "gain"),
        (dict(gain=float("nan")), "gain"),
        (dict(time_constant_s=-1.0), "time_constant_s"),
        (dict(u_on=0.1, u_off=0.2), "u_on"),
        (dict(u_off=-0.1), "u_off"),
        (dict(min_pulse_s=-1e-3), "min_pulse_s"),
        (dict(temperature=-1.0), "temperature"),
    ],
)
def test_bad_parameters_raise(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PWPF(**kwargs)


def test_bad_measurement_settings_raise():
    with pytest.raises(ValueError, match="dt_s"):
        measure_characteristics(PWPF(), 0.5, dt_s=0.0, duration_s=1.0)
    with pytest.raises(ValueError, match="duration_s"):
        measure_characteristics(PWPF(), 0.5, dt_s=1e-3, duration_s=-1.0)


def test_characteristics_from_pulses_on_a_synthetic_train():
    dt = 1e-3
    u = np.tile(np.r_[np.ones(30), np.zeros(70)], 10)  # 30 ms on, 70 ms off
    c = characteristics_from_pulses(np.r_[np.zeros(5), u], dt)
    assert float(c.on_time_s) == pytest.approx(0.030)
    assert float(c.off_time_s) == pytest.approx(0.070)
    assert float(c.frequency_hz) == pytest.approx(10.0)
    assert float(c.duty_cycle) == pytest.approx(0.3)
