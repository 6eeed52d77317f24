"""What the control designs by gradient share (docs/model.md §11.3, §12.1): the spin they
judge, the slack they penalise, and the optimiser's loop.

The spin is judged by the rigid line's invariant of docs/model.md §7.1,

    w = sign(alpha') sqrt(alpha'^2 + 3 sin^2(alpha))      (units Omega)

the rate at which a conservative motion of the same energy ``alpha'^2/2 - (3/2) cos^2(alpha)``
passes the local vertical: beyond the separatrix ``|w| = sqrt(3)`` a spin, inside it a swing of
amplitude ``asin(|w|/sqrt(3))``, and ``w = 0`` at rest on the local vertical.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float
from tqdm.auto import tqdm

from ..core.validation import check_finite, check_int, check_positive
from ..solvers.integrate import simulate

DESIGN_SETTINGS = dict(model="full", solver="tsit5", rtol=1e-7, atol=1e-8)
"""The designs' solves: looser than `simulate`'s, since the figures come from re-simulating."""
SEPARATRIX = math.sqrt(3.0)
"""The rigid line's in-plane separatrix, ``|w| = sqrt(3)`` (docs/model.md §7.1)."""


def equivalent_spin(alpha, rate, smoothing: float = 0.0):
    """``w = rate sqrt(1 + 3 sin^2(alpha) / (rate^2 + smoothing))`` (units ``Omega``; module
    docstring): with ``smoothing = 0`` exactly ``sign(rate) sqrt(rate^2 + 3 sin^2(alpha))``;
    a small ``smoothing > 0`` keeps its derivative finite where the rate passes 0."""
    return rate * jnp.sqrt(1.0 + 3.0 * jnp.sin(alpha) ** 2 / (rate * rate + smoothing))


def final_spin(y: Float[Array, "2 3 3"]) -> Array:
    """``w`` (smoothed by 1e-3) of the full state ``y`` in situation 1: S1 from S0 at
    ``alpha = atan2(x, z)``, turning at ``alpha'`` (units ``Omega``)."""
    rel = y[:, 1] - y[:, 0]  # S1 - S0: (position/velocity, xyz)
    a, b = rel[0, 0], rel[0, 2]
    rate = (b * rel[1, 0] - a * rel[1, 2]) / (a * a + b * b)
    return equivalent_spin(jnp.arctan2(a, b), rate, 1e-3)


def slack_penalty(ys: Float[Array, "n 2 3 3"], rest, floor=0.0, scale=1.0) -> Array:
    """``mean((max(floor - eps, 0) scale)^2)`` over the samples ``ys`` and both tethers, with the
    strain ``eps = |r_i - r_0| / l_i - 1`` over the rest length ``rest``; ``rest``, ``floor`` (the
    least strain wanted) and ``scale``: scalars, or one per sample."""
    d = jnp.linalg.norm(ys[:, 0, 1:] - ys[:, 0, :1], axis=-1)

    def column(v):
        return jnp.reshape(jnp.asarray(v, dtype=float), (-1, 1))

    eps = d / column(rest) - 1.0
    return jnp.mean((jnp.maximum(column(floor) - eps, 0.0) * column(scale)) ** 2)


class DesignedProgram(eqx.Module):
    """A program designed by gradient: ``schedule`` (SI, a `ReelSchedule` or `ThrustSchedule`),
    ``design`` (its design vector), ``history`` (``loss`` and the program's ``time_orbits`` at
    each iteration)."""

    schedule: Any
    design: np.ndarray
    history: dict


def minimise(
    loss: Callable,
    x0: Array,
    *,
    iterations: int,
    learning_rate: float,
    desc: str,
    progress: bool,
) -> tuple[Array, dict]:
    """``optax.adam`` on ``loss(x)`` (its gradient by reverse mode, compiled once) from ``x0``,
    whose first entry is ``log T`` (``T`` the program's duration in ``tau``); the best iterate and
    the history (``loss`` and ``time_orbits`` at each iteration). A loss or gradient that is not
    finite (a failed solve) stops the loop, keeping the best iterate so far. ``progress``: a tqdm
    bar named ``desc``."""
    value_and_grad = eqx.filter_jit(jax.value_and_grad(loss))
    opt = optax.adam(check_positive("learning_rate", learning_rate))
    x, state = x0, opt.init(x0)
    losses, best = [], (math.inf, x0)
    for _ in tqdm(range(check_int("iterations", iterations)), desc=desc, disable=not progress):
        value, g = value_and_grad(x)
        if not bool(jnp.isfinite(value) & jnp.all(jnp.isfinite(g))):
            break
        losses.append((float(value), float(jnp.exp(x[0])) / (2.0 * math.pi)))
        if float(value) < best[0]:
            best = (float(value), x)
        with jax.numpy_dtype_promotion("standard"):  # Adam raises its int32 step count to float powers
            updates, state = opt.update(g, state)
        x = jnp.asarray(optax.apply_updates(x, updates))
    history = dict(loss=np.array([v[0] for v in losses]), time_orbits=np.array([v[1] for v in losses]))
    return best[1], history


def batch_over(one: Callable, starts) -> tuple:
    """``one(theta0, omega0)`` vmapped over the ``(theta0, omega0/Omega)`` pairs ``starts``."""
    s = jnp.asarray(starts, dtype=float)
    return jax.vmap(one)(s[:, 0], s[:, 1])


def check_starts(starts) -> None:
    """Refuse ``starts`` unless one or more finite ``(theta0, omega0/Omega)`` pairs."""
    if not starts or any(len(s) != 2 for s in starts):
        raise ValueError(f"starts must be one or more (theta0, omega0/Omega) pairs, got {starts!r}")
    for k, (theta0, omega0) in enumerate(starts):
        check_finite(f"starts[{k}] theta0", theta0)
        check_finite(f"starts[{k}] omega0/Omega", omega0)


def coast_runs(
    params, starts, mother: str, duration_s: float, coast_orbits: float, n_save_per_orbit: int, **setting
) -> list:
    """``(trajectory, w over the coast)`` of each start ``(theta0, omega0/Omega)``, run by the plain
    `ltsf_jax.simulate` (its default tolerances, static stretch, ``mother``, the program's
    ``setting``: ``reel=`` or ``thrust=``) to ``duration_s`` plus ``coast_orbits``, with
    ``n_save_per_orbit`` samples per orbit; ``w`` (`equivalent_spin`) at the samples after
    ``duration_s``."""
    orbits = duration_s * params.orbit_rate_rad_s / (2.0 * math.pi) + coast_orbits
    runs = []
    for theta0, omega0 in starts:
        tr = simulate(
            params,
            1,
            theta0,
            omega0,
            orbits=orbits,
            prestretch=True,
            mother=mother,
            n_save=int(n_save_per_orbit * orbits) + 1,
            **setting,
        )
        w = np.asarray(equivalent_spin(jnp.asarray(tr.angle_rad), jnp.asarray(tr.spin_ratio)))
        runs.append((tr, w[np.asarray(tr.t_s) > duration_s]))
    return runs
