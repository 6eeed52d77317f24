"""An unrolled explicit Runge–Kutta step for the batched loops.

diffrax's explicit Runge–Kutta solvers run their stages in a ``lax.scan`` (small compile
time, good on accelerators); inside a ``vmap``-ed while-loop on a CPU that scan costs
several times the vector field itself. `erk_step` takes the same Butcher tableau
(``diffrax.Tsit5.tableau`` by default) and writes the stages out, so XLA fuses them.
It is checked against ``diffrax.Tsit5().step`` in the tests.
"""

from __future__ import annotations

from typing import Callable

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


def rms_error_ratio(y0: PyTree, y1: PyTree, err: PyTree, rtol: float, atol: float, count: int | None = None) -> Float[Array, ""]:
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
