"""Studies on the virtual experiment: the deviation budget of each imperfection, and
gradient tuning of the PWPF modulator through its smooth surrogate (docs/model.md §8)."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, Float, PRNGKeyArray

from ..control.pwpf import PWPF
from ..core.validation import check_finite, check_positive, require_float64
from ..physics.params import one_value
from ..physics.situations import get_situation
from .experiment import angle_series
from .plant import initial_table_state, mother_held, simulate_testbed, table_plant
from .rig import Testbed, as_key, check_duration, loop_numbers, run_sampled_loop, sampled_loop, simulate_rig


def _deviation(true_r, ref_r, L):
    """(max over time of |S1-S0 deviation| / L_g0, |final angle deviation| in rad)."""
    rel, rel_ref = true_r[:, 1] - true_r[:, 0], ref_r[:, 1] - ref_r[:, 0]
    dmax = float(jnp.max(jnp.linalg.norm(rel - rel_ref, axis=-1)) / L)
    da = float(jnp.abs(angle_series(rel)[-1] - angle_series(rel_ref)[-1]))
    return dict(max_position=dmax, final_angle_rad=da)


def deviation_budget(
    testbed: Testbed,
    situation,
    theta0: float,
    omega_ratio: float,
    *,
    duration_s: float | None = None,
    key: PRNGKeyArray | int | None = None,
    mother: str | None = None,
) -> dict[str, dict[str, float]]:
    """How far each imperfection alone takes the experiment from the ideal (docs/model.md §8).

    The reference is the loop with ideal continuous thrust from the exact state and
    constant mass (it reproduces the orbit to the RK4 error, reported as
    ``"integration"`` against `simulate_testbed`). Each entry switches on one effect:
    ``"sampling"`` (25 Hz camera, latency, finite differences; no noise), ``"noise"``
    (camera noise on top of sampling, measured against ``"sampling"``), ``"pwpf"``
    (valves, exact state), ``"mass_loss"`` (true mass falling, exact continuous), and
    ``"all"`` (the full experiment). Values: ``max_position`` = max over time of the S1
    position about S0 deviation over ``L_g0``; ``final_angle_rad`` = angle deviation at
    the end.
    """
    require_float64("deviation_budget")
    check_finite("theta0", theta0)
    check_finite("omega_ratio", omega_ratio)
    duration_s = check_duration(testbed, duration_s)
    key = as_key(key)
    L = testbed.params.rest_length_m
    quiet = dataclasses.replace(testbed, camera_noise_m=0.0)
    common = dict(duration_s=duration_s, key=key, mother=mother)
    run = lambda tb, **kw: simulate_rig(tb, situation, theta0, omega_ratio, **common, **kw)[0][2]
    ref = run(testbed, thrusters="continuous", sampling="exact", mass_loss=False)
    sampled = run(quiet, thrusters="continuous", sampling="camera", mass_loss=False)
    noisy = run(testbed, thrusters="continuous", sampling="camera", mass_loss=False)
    valves = run(testbed, thrusters="pwpf", sampling="exact", mass_loss=False)
    mass = run(testbed, thrusters="continuous", sampling="exact", mass_loss=True)
    full = run(testbed, thrusters="pwpf", sampling="camera", mass_loss=True)
    n = ref.shape[0]
    orbits = (n - 1) / testbed.camera_rate_hz / testbed.params.orbital_period_s
    accurate = simulate_testbed(
        testbed.params, situation, theta0, omega_ratio, orbits=orbits, n_save=n, mother=mother
    )
    basis = jnp.asarray(get_situation(situation).basis)
    return dict(
        integration=_deviation(ref, accurate.positions_m @ basis.T, L),
        sampling=_deviation(sampled, ref, L),
        noise=_deviation(noisy, sampled, L),
        pwpf=_deviation(valves, ref, L),
        mass_loss=_deviation(mass, ref, L),
        all=_deviation(full, ref, L),
    )


def _pwpf_from_theta(theta, template: PWPF) -> PWPF:
    gain, tau, u_on = jnp.exp(theta[0]), jnp.exp(theta[1]), jnp.exp(theta[2])
    u_off = u_on * jax.nn.sigmoid(theta[3])
    return PWPF(
        gain,
        tau,
        u_on,
        u_off,
        min_pulse_s=template.min_pulse_s,
        temperature=template.temperature,
        straight_through=template.straight_through,
    )


def _theta_from_pwpf(p: PWPF):
    ratio = float(p.u_off) / float(p.u_on)
    ratio = min(max(ratio, 1e-6), 1 - 1e-6)
    return jnp.array(
        [
            math.log(float(p.gain)),
            math.log(float(p.time_constant_s)),
            math.log(float(p.u_on)),
            math.log(ratio / (1 - ratio)),
        ]
    )


def pwpf_tracking_error(
    testbed: Testbed,
    pwpf: PWPF,
    situation,
    theta0: float,
    omega_ratio: float,
    *,
    duration_s: float,
    mother: str | None = None,
) -> Float[Array, ""]:
    """Mean square deviation (over ``L_g0^2``) of S1 about S0 from the ideal-thrust run.

    Valves modulated by ``pwpf`` (hard or surrogate) from the exact state, constant mass,
    no sensor effects: the metric `tune_pwpf` minimises.
    """
    key = jax.random.PRNGKey(0)
    kw = dict(duration_s=duration_s, key=key, mass_loss=False, mother=mother, sampling="exact")
    ref = simulate_rig(testbed, situation, theta0, omega_ratio, thrusters="continuous", **kw)[0][2]
    got = simulate_rig(testbed, situation, theta0, omega_ratio, thrusters="pwpf", pwpf=pwpf, **kw)[0][2]
    d = (got[:, 1] - got[:, 0]) - (ref[:, 1] - ref[:, 0])
    return jnp.mean(jnp.sum(d * d, axis=-1)) / one_value(testbed.params.rest_length_m, "rest_length_m") ** 2


def tune_pwpf(
    testbed: Testbed,
    situation,
    theta0: float,
    omega_ratio: float,
    *,
    duration_s: float,
    temperature: float = 0.05,
    straight_through: bool = True,
    steps: int = 25,
    learning_rate: float = 0.1,
    mother: str | None = None,
) -> tuple[PWPF, list[float]]:
    """Tune ``gain``, ``time_constant_s``, ``u_on``, ``u_off`` by Adam through the surrogate.

    Minimises `pwpf_tracking_error` of the surrogate (``temperature``) from the rig's
    modulator; positivity and ``u_off < u_on`` are kept by a log/logit parametrisation.
    Returns the tuned *hard* modulator (the iterate of lowest loss) and the loss history.

    By default the surrogate is used as a straight-through estimator (hard pulses forward,
    smooth-hysteresis gradients backward), so the loss *is* the hard modulator's. The plain
    surrogate (``straight_through=False``) slides into continuous modulation wherever the
    filter creeps across a threshold (weak commands, `ltsf_jax.control.pwpf`), with a different
    static error from the hard one; tuned on it, the hard modulator did not improve
    (`benchmarks/testbed_budget.py` measures the tuning). The run must be at least as long
    as `pwpf_tracking_error` needs to be meaningful; it is not checked against one orbit
    (tuning on a shorter window is cheaper and allowed).
    """
    require_float64("tune_pwpf")
    check_finite("theta0", theta0)
    check_finite("omega_ratio", omega_ratio)
    duration_s = check_positive("duration_s", duration_s)
    template = testbed.pwpf.smooth(temperature, straight_through)
    sit = get_situation(situation)
    held = mother_held(sit, mother)
    plant = table_plant(testbed.params, sit, held)
    y0 = initial_table_state(testbed.params, sit, theta0, omega_ratio)
    nums = loop_numbers(testbed, False)
    n_frames = int(round(duration_s * testbed.camera_rate_hz)) + 1
    static = dict(
        n_frames=n_frames,
        ticks_per_frame=testbed.ticks_per_frame,
        latency_ticks=0,
        velocity_frames=int(testbed.velocity_frames),
        sampling="exact",
    )
    key = jax.random.PRNGKey(0)
    ref = run_sampled_loop(plant, template, nums, y0, key, thrusters="continuous", **static)[2]
    ref_rel = ref[:, 1] - ref[:, 0]
    L2 = one_value(testbed.params.rest_length_m, "rest_length_m") ** 2

    def loss(theta):
        outs = sampled_loop(
            plant, _pwpf_from_theta(theta, template), nums, y0, key, thrusters="pwpf", **static
        )
        d = (outs[2][:, 1] - outs[2][:, 0]) - ref_rel
        return jnp.mean(jnp.sum(d * d, axis=-1)) / L2

    opt = optax.adam(learning_rate)

    @jax.jit
    def update(theta, state):
        value, grad = jax.value_and_grad(loss)(theta)
        updates, state = opt.update(grad, state)
        return optax.apply_updates(theta, updates), state, value

    theta = _theta_from_pwpf(testbed.pwpf)
    history = []
    best = (math.inf, theta)
    with jax.numpy_dtype_promotion("standard"):  # optax's Adam raises its int32 step count to float powers
        state = opt.init(theta)
        for _ in range(int(steps)):
            new_theta, state, value = update(theta, state)
            history.append(float(value))
            if float(value) < best[0]:
                best = (float(value), theta)
            theta = new_theta
    tuned = _pwpf_from_theta(best[1], template)
    return PWPF(
        float(tuned.gain),
        float(tuned.time_constant_s),
        float(tuned.u_on),
        float(tuned.u_off),
        min_pulse_s=template.min_pulse_s,
    ), history
