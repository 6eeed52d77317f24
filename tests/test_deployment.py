"""Deployment by reel designed by gradient (docs/model.md §11.3): the program's shape against
SciPy's PCHIP, the design's gradient against finite differences, the design's own figure against
the plain `simulate` of its program, a few optimiser steps, the baselines, and the refusals."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

import ltsf_jax as lj
from ltsf_jax.analyses.deployment import (
    DeploymentGoal,
    baselines,
    deployment_figures,
    deployment_time_s,
    design_deployment,
    design_record,
    initial_design,
    loss_terms,
    program,
    schedule_of,
)
from ltsf_jax.analyses.design import equivalent_spin

P = lj.FormationParams()
UNIT = P.length_unit_m * P.orbit_rate_rad_s  # L0 Omega, m/s
# from half length, one start, 4 intervals, a short coast: a small problem of the same kind
SMALL = DeploymentGoal(start_fraction=0.5, knots=4, starts=((0.1, 0.05),), coast_orbits=0.05, max_rate_m_s=8.0)


def small_design():
    """A payout over 0.5 orbit with uneven increments (not a symmetric point of the loss), the
    tethers taut throughout."""
    return initial_design(SMALL, 0.5) + jnp.asarray([0.0, 0.3, -0.2, 0.1, -0.3])


@pytest.fixture(scope="module")
def compiled():
    """``x -> (loss terms, gradient of the loss)`` of the small design, compiled once."""
    record = design_record(P, SMALL)

    def loss(x):
        terms = loss_terms(x, record, SMALL, UNIT)
        return terms["loss"], terms

    both = jax.jit(jax.grad(loss, has_aux=True))
    return lambda x: both(x)[::-1]


def test_the_program_pays_out_monotonically_and_stops_at_rest():
    """The program's lengths against SciPy's `PchipInterpolator` on the same knots (the package's
    interpolant independently), from the start's length to the final one, stopping at rest."""
    goal = DeploymentGoal()
    x = initial_design(goal, 2.0).at[3].add(0.7)
    reel, T = program(x, goal)
    tau, lengths = np.asarray(reel.tau), np.asarray(reel.lengths[:, 0])
    assert lengths[0] == pytest.approx(0.05) and lengths[-2] == pytest.approx(1.0) and lengths[-1] == 1.0
    assert np.all(np.diff(lengths[:-1]) > 0.0)
    s = np.linspace(0.0, tau[-1], 2001)
    ref = PchipInterpolator(tau, lengths)
    np.testing.assert_allclose(np.asarray(reel.length(s, 0)), ref(s), atol=1e-14)
    np.testing.assert_allclose(np.asarray(reel.rate(s, 0)), ref.derivative()(s), atol=1e-13)
    assert float(reel.rate(float(T), 0)) == 0.0 and np.all(np.diff(ref(s)) >= 0.0)
    sched = schedule_of(x, goal, P)
    assert deployment_time_s(sched) == pytest.approx(float(T) / P.orbit_rate_rad_s, rel=1e-12)


def test_the_designs_gradient_is_central_finite_differences(compiled):
    x, h = small_design(), 1e-5
    terms, grad = compiled(x)
    loss = lambda y: compiled(y)[0]["loss"]  # noqa: E731
    fd = np.array([(loss(x.at[i].add(h)) - loss(x.at[i].add(-h))) / (2 * h) for i in range(x.size)])
    # taut, the tension near its margin or above (where slack snaps, the loss is rough: §11.1, §11.3)
    assert float(terms["slack"]) < 1e-4
    np.testing.assert_allclose(grad, fd, rtol=1e-3, atol=1e-5 * np.abs(fd).max())  # measured: 1.3e-5 of the largest
    assert np.abs(fd).min() > 1e-3  # every variable moves the loss


def test_the_designs_figure_is_the_plain_simulation_of_its_program(compiled):
    """``w`` at the end of the differentiable solve (rtol 1e-7) against `simulate` of the program
    as an SI `ReelSchedule` (rtol 1e-8, the same static-stretch start)."""
    x = small_design()
    spin = float(compiled(x)[0]["final_spin"][0])
    sched = schedule_of(x, SMALL, P)
    T = sched.duration_s * P.orbit_rate_rad_s / (2.0 * math.pi) + SMALL.coast_orbits
    tr = lj.simulate(P, 1, *SMALL.starts[0], orbits=T, reel=sched, prestretch=True, n_save=11)
    plain = float(equivalent_spin(tr.angle_rad[-1], tr.spin_ratio[-1], 1e-3))  # the loss's smoothing
    np.testing.assert_allclose(spin, plain, rtol=1e-5)
    assert float(tr.rest_length_m[-1, 0]) == pytest.approx(P.length_unit_m)


def test_the_goal_refuses_bad_input():
    for fields, match in [
        (dict(start_fraction=0.0), "start_fraction"),
        (dict(final_fraction=0.04), "final_fraction must exceed start_fraction"),
        (dict(target_spin=float("nan")), "target_spin"),
        (dict(max_rate_m_s=-1.0), "max_rate_m_s"),
        (dict(knots=1), "knots"),
        (dict(starts=((0.0,),)), "starts"),
        (dict(weight_slack=-1.0), "weight_slack"),
        (dict(mother="loose"), "mother"),
    ]:
        with pytest.raises(ValueError, match=match):
            DeploymentGoal(**fields)


@pytest.mark.slow  # about 60 s: the optimiser's compile and ten steps
def test_a_few_optimiser_steps_lower_the_loss_and_the_figures_follow():
    design = design_deployment(P, SMALL, iterations=10, initial_orbits=0.5, progress=False)
    loss = design.history["loss"]
    assert loss.size == 10 and loss.min() < loss[0], loss
    figures = deployment_figures(P, design.schedule, SMALL)
    best = int(np.argmin(loss))  # the figures are the best iterate's program's
    assert figures["success"] and figures["time_orbits"] == pytest.approx(design.history["time_orbits"][best], rel=1e-9)
    assert figures["peak_rate_m_s"] <= SMALL.max_rate_m_s


@pytest.mark.slow  # about 30 s: two laws from 5 % of L0, three starts each
def test_the_baselines_respect_the_bound_and_go_slack():
    """Both classical laws stop at speed, so the undamped tethers go slack (docs/model.md §11.1)."""
    goal = DeploymentGoal()
    for name, sched in baselines(P, goal).items():
        figures = deployment_figures(P, sched, goal, n_save_per_orbit=500)
        assert figures["success"], name
        assert figures["peak_rate_m_s"] <= goal.max_rate_m_s * (1 + 1e-9), name
        assert figures["slack_share"] > 0.01 and figures["least_strain"] < 0.0, name
