"""Unrolled one-step methods for the batched loops: embedded Runge–Kutta pairs and splittings.

diffrax's explicit Runge–Kutta solvers run their stages in a ``lax.scan`` (small compile
time, good on accelerators); inside a ``vmap``-ed while-loop on a CPU that scan costs
several times the vector field itself. `erk_step` takes the same Butcher tableau
(``diffrax.Tsit5.tableau`` by default) and writes the stages out, so XLA fuses them.
It is checked against ``diffrax.Tsit5().step`` in the tests.

`splitting_step` is a symmetric kick–flight splitting for ``x'' = g(x) + C x'`` with a
constant skew ``C`` (the Coriolis term, docs/model.md §1 P7): kicks ``x' += h g(x)`` alternate
with the exact flow of ``x'' = C x'`` (free flight in the rotating frame), so the
Coriolis rotation is treated exactly. Both parts are exact flows of a Hamiltonian with
the rotating frame's magnetic-like symplectic form, so the step is symplectic and
time-symmetric, and the Jacobi integral stays bounded. Coefficients: `BLANES_MOAN_6B`.
"""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree

TSIT5 = diffrax.Tsit5.tableau


def _combination(dt, coeffs, ks, y=None):
    """``y + dt sum_j c_j k_j`` leaf by leaf (``y=None``: without ``y``), zero terms skipped."""
    terms = [(float(c), k) for c, k in zip(coeffs, ks) if c != 0.0]

    def leaf(*leaves):
        y_leaf, k_leaves = leaves[0], leaves[1:]
        incr = dt * sum(c * k for (c, _), k in zip(terms, k_leaves))
        return incr if y_leaf is None else y_leaf + incr

    return jax.tree.map(leaf, y, *[k for _, k in terms], is_leaf=lambda x: x is None)


def erk_step(
    field: Callable,
    tau: Float[Array, ""],
    y: PyTree,
    f0: PyTree,
    dt: Float[Array, ""],
    args,
    tableau=TSIT5,
) -> tuple[PyTree, PyTree, PyTree]:
    """One step of an FSAL embedded pair: returns ``(y1, error_estimate, f(tau + dt, y1))``.

    ``f0 = field(tau, y, args)`` (the previous step's last stage). ``y`` is any pytree of
    arrays (an array, or a tuple of component arrays).
    """
    if not tableau.fsal:
        raise ValueError("erk_step needs a first-same-as-last tableau (Tsit5, Dopri5, Dopri8)")
    ks = [f0]
    for c, a in zip(tableau.c, tableau.a_lower):
        ks.append(field(tau + float(c) * dt, _combination(dt, a, ks, y), args))
    y1 = _combination(dt, tableau.b_sol, ks, y)
    err = _combination(dt, tableau.b_error, ks, jax.tree.map(lambda _: None, y))
    return y1, err, ks[-1]


def rms_error_ratio(
    y0: PyTree, y1: PyTree, err: PyTree, rtol: float, atol: float, count: int | None = None
) -> Float[Array, ""]:
    """diffrax's RMS norm of ``err / (atol + rtol max(|y0|, |y1|))`` over every element.

    NaN when an element of ``y1`` is not finite, so that one check of the ratio covers
    the whole new state. ``count``: the number of elements the mean is taken over
    (default: those given); a reduced state whose dropped elements are exactly zero
    passes the full state's count and gets the full state's norm.
    """
    total, size = 0.0, 0
    for a, b, e in zip(jax.tree.leaves(y0), jax.tree.leaves(y1), jax.tree.leaves(err)):
        scale = atol + rtol * jnp.maximum(jnp.abs(a), jnp.abs(b))
        total = total + jnp.sum((e / scale) ** 2 + jnp.where(jnp.isfinite(b), 0.0, jnp.nan))
        size += e.size
    return jnp.sqrt(total / (size if count is None else count))


# Blanes & Moan (2002), J. Comput. Appl. Math. 142, 313, Table 3, SRKN_6^b: order 4, seven
# kicks around six flights (``(kick weights, flight weights)``; the last kick's field is
# the next step's first, so 6 field evaluations per step). A Nyström method needs
# [B, [B, [B, A]]] = 0, which holds with the Coriolis term in the flight: [B, [A, B]] is
# a position-only kick (2 g'(x) g(x)).
_B1, _B2, _B3 = 0.0829844064174052, 0.396309801498368, -0.0390563049223486
_A1, _A2 = 0.245298957184271, 0.604872665711080
BLANES_MOAN_6B = (
    (_B1, _B2, _B3, 1.0 - 2.0 * (_B1 + _B2 + _B3), _B3, _B2, _B1),
    (_A1, _A2, 0.5 - _A1 - _A2, 0.5 - _A1 - _A2, _A2, _A1),
)


def splitting_step(
    kick_field: Callable,
    kick: Callable,
    flight: Callable,
    tau: Float[Array, ""],
    y: PyTree,
    g0: PyTree,
    dt: Float[Array, ""],
    scheme=BLANES_MOAN_6B,
) -> tuple[PyTree, PyTree]:
    """One step of a kick–flight splitting: returns ``(y1, kick_field(tau + dt, y1))``.

    ``kick_field(tau, y)``: the velocity-free accelerations ``g(x)`` at ``y``;
    ``kick(y, g, h)``: ``y`` with its velocities advanced by ``h g``; ``flight(y, k)``:
    the exact flow of ``x'' = C x'`` over the ``k``-th flight, ``scheme[1][k] * dt``.
    ``g0 = kick_field(tau, y)`` (the previous step's last one).
    """
    kicks, flights = scheme
    g = g0
    for k, a in enumerate(flights):
        y = flight(kick(y, g, kicks[k] * dt), k)
        tau = tau + a * dt
        g = kick_field(tau, y)
    return kick(y, g, kicks[-1] * dt), g
