"""Spin-up by thrust designed by gradient (docs/model.md §12.1): the design's gradient against
finite differences, the design's own figure against the plain `simulate` of its program, a few
optimiser steps, the bang-off baseline, and the refusals."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ltsf_jax as lj
from ltsf_jax.analyses.spin_up import (
    SpinUpGoal,
    design_record,
    design_spin_up,
    equivalent_spin,
    initial_design,
    loss_terms,
    pumping_schedule,
    schedule_of,
    spin_up_figures,
    unit_forces_N,
)

P = lj.FormationParams()
SMALL = SpinUpGoal(target_spin=-2.5, max_force_N=500.0, knots=3, starts=((0.1, 0.2),))  # one start, 4 knots


def small_design():
    """A program of 0.4 orbit with uneven knots (not a symmetric point of the loss)."""
    x = initial_design(SMALL, 0.4)
    return x.at[1:].set(jnp.asarray([-1.2, -0.4, -1.6, 0.3]))


@pytest.fixture(scope="module")
def compiled():
    """The small design's loss terms and the loss's gradient, each compiled once."""
    record, units = design_record(P, SMALL), unit_forces_N(P)
    terms = jax.jit(lambda x: loss_terms(x, record, SMALL, units))
    return terms, jax.jit(jax.grad(lambda x: loss_terms(x, record, SMALL, units)["loss"]))


@pytest.mark.slow  # 23 s; the deployment design's gradient check (test_deployment) runs in the default set
def test_the_designs_gradient_is_central_finite_differences(compiled):
    terms, gradient = compiled
    x, h = small_design(), 1e-5
    grad = np.asarray(gradient(x))
    fd = np.array([(terms(x.at[i].add(h))["loss"] - terms(x.at[i].add(-h))["loss"]) / (2 * h) for i in range(x.size)])
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())  # measured: 2.6e-6 relative, 3e-7 of the largest
    assert np.abs(fd).min() > 1e-3  # every variable moves the loss


def test_the_designs_figure_is_the_plain_simulation_of_its_program(compiled):
    """``w(T)`` of the differentiable solve (rtol 1e-7) against `simulate` of the program as an SI
    `ThrustSchedule` (rtol 1e-8, the same static-stretch start)."""
    x = small_design()
    spin = float(compiled[0](x)["final_spin"][0])
    sched = schedule_of(x, SMALL, P)
    T = sched.duration_s * P.orbit_rate_rad_s / (2.0 * math.pi)
    tr = lj.simulate(P, 1, *SMALL.starts[0], orbits=T, thrust=sched, prestretch=True, n_save=11)
    plain = float(equivalent_spin(tr.angle_rad[-1], tr.spin_ratio[-1], 1e-3))  # the loss's smoothing
    np.testing.assert_allclose(spin, plain, rtol=1e-5)
    assert abs(spin) > 1.0  # the program does spin the line up
    assert sched.peak_force_N <= SMALL.max_force_N


@pytest.mark.slow  # about 40 s: the optimiser's compile and ten steps
def test_a_few_optimiser_steps_lower_the_loss_and_the_figures_follow():
    design = design_spin_up(P, SMALL, iterations=10, initial_orbits=0.4, progress=False)
    loss = design.history["loss"]
    assert loss.size == 10 and loss.min() < 0.7 * loss[0], loss
    figures = spin_up_figures(P, design.schedule, SMALL)
    assert figures["success"] and figures["peak_force_N"] <= 500.0


@pytest.mark.slow  # about 25 s: the baseline's fixed point takes a run per iteration
def test_the_bang_off_baseline_reaches_the_target_at_its_end():
    goal = SpinUpGoal(starts=((0.0, 0.0),))
    sched = pumping_schedule(P, goal)
    assert sched.interpolation == "hold" and set(np.unique(np.asarray(sched.forces_N))) <= {-200.0, 0.0}
    figures = spin_up_figures(P, sched, goal)
    assert figures["success"] and figures["least_strain"] > 0.0  # taut throughout
    np.testing.assert_allclose(figures["final_spins"][0], goal.target_spin, rtol=0.02)


@pytest.mark.parametrize(
    "fields, match",
    [
        (dict(target_spin=-1.5), r"target_spin must be a spin beyond the separatrix"),
        (dict(target_spin=float("nan")), r"target_spin must be finite"),
        (dict(max_force_N=-1.0), r"max_force_N must be"),
        (dict(knots=1), r"knots must be"),
        (dict(starts=((0.0,),)), r"starts must be one or more"),
        (dict(starts=((0.0, float("inf")),)), r"starts\[0\] omega0/Omega must be finite"),
        (dict(mother="tethered"), r"mother must be one of"),
    ],
)
def test_bad_goals_are_one_line_errors(fields, match):
    with pytest.raises(ValueError, match=match) as info:
        SpinUpGoal(**fields)
    assert "\n" not in str(info.value)
