"""Elastic, tension-only tethers (docs/model.md §1, P3–P4).

``T = EA (d/L0 - 1)`` along the tether when ``d > L0``, else 0. In the internal L0 unit
the strain is ``d - 1`` (``d`` in tether lengths) and the force per unit mass is
``kappa * max(d - 1, 0)`` with ``kappa = EA/(m Omega^2 L0)``.

In float32 (the batched loop's single-precision path) the strain ``d - 1 ~ 5e-4`` would
keep only three of float32's seven digits if ``d`` were rounded to float32 first: the
tension's rounding noise (``kappa`` times 1e-7) then swamps the step control's error
estimate. `separation_and_strain` therefore forms the separation and ``d^2 - 1`` of
float32 positions in float64 (exact for float32 inputs) and returns the strain rounded
once, to float32's relative precision (docs/model.md §2, "Single precision").

The switch at ``d = L0`` keeps the force continuous but not its derivative. An optional
smoothing replaces ``max(e, 0)`` by ``delta * softplus(e / delta)`` (``delta`` is a
strain, e.g. 1e-6); ``delta = 0`` (the default) is the exact tension-only law.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any  # a float or an array, per tether or per segment

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def in_dtype_of(rest, *components):
    """``rest`` in the dtype of the first array among ``components`` (a Python float as it is).

    A float32 model keeps its rest lengths in float64, so that `separation_and_strain` forms
    the strain from the exact length; the energy and the distance ratios take them in the
    state's own dtype.
    """
    if isinstance(rest, float):
        return rest
    like = next((u for u in components if hasattr(u, "dtype")), None)
    return rest if like is None else rest.astype(like.dtype)


def positive_part(e: Float[Array, ...], smoothing: float = 0.0) -> Float[Array, ...]:
    """``max(e, 0)``, or ``smoothing * softplus(e/smoothing)`` when ``smoothing > 0``."""
    if smoothing == 0.0:
        return jnp.maximum(e, 0.0)
    return smoothing * jax.nn.softplus(e / smoothing)


def separation_and_strain(
    far: tuple, near: tuple | None = None, rest: Any = 1.0
) -> tuple[tuple, Array, Array]:
    """``(sep, d, d/rest - 1)`` of a tether from its near end to its far end (components in
    units of ``L0``, any equal shapes; ``near=None``: the origin; a component may be the
    Python constant 0.0); ``rest``: its rest length in units of ``L0`` (docs/model.md §9.2).

    float64 components: ``sep = far - near``, ``d = |sep|``, the strain as written. float32
    components: ``sep`` and ``d^2 - rest^2`` in float64, then the strain
    ``(d^2 - rest^2)/(rest (d + rest))`` rounded to float32 once (module docstring).
    """
    if not any(getattr(u, "dtype", None) == jnp.float32 for u in far + (near or ())):
        sep = far if near is None else tuple(f - n for f, n in zip(far, near))
        d = jnp.sqrt(sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2])
        return sep, d, (d - 1.0 if isinstance(rest, float) and rest == 1.0 else d / rest - 1.0)
    wide = lambda u: jnp.asarray(u, jnp.float64)
    sep = tuple(wide(f) if near is None else wide(f) - wide(n) for f, n in zip(far, near or far))
    d2 = sep[0] * sep[0] + sep[1] * sep[1] + sep[2] * sep[2]
    d, ell = jnp.sqrt(d2), wide(rest)
    narrow = lambda u: u.astype(jnp.float32)
    return tuple(map(narrow, sep)), narrow(d), narrow((d2 - ell * ell) / (ell * (d + ell)))


def pull_components(
    far: Sequence,
    near: Sequence | None = None,
    kappa: Any = 1.0,
    smoothing: float = 0.0,
    rest: Any = 1.0,
):
    """Acceleration ``-kappa max(d/rest - 1, 0) sep/d`` of a tether's far end (P3, P4), per
    component.

    ``far``, ``near``: the positions of its ends, components in units of ``L0`` (any equal
    shapes; ``near=None``: the origin); the near end receives the opposite force (the
    same acceleration for equal masses). ``rest``: the rest length in units of ``L0``. The
    strain is that of `separation_and_strain`.
    """
    sep, d, strain = separation_and_strain(tuple(far), None if near is None else tuple(near), rest)
    t = -kappa * positive_part(strain, smoothing) / d
    return t * sep[0], t * sep[1], t * sep[2]


def elastic_energy_components(dx, dy, dz, kappa, rest: Any = 1.0) -> Array:
    """Stored energy per unit mass ``kappa rest max(d/rest - 1, 0)^2 / 2`` (units
    ``Omega^2 L0^2``) of a tether with separation ``(dx, dy, dz)`` and rest length ``rest``
    in units of ``L0``.

    This is the exact law's energy; with smoothing on, the Jacobi integral built from it
    is conserved only up to ``O(kappa * smoothing^2)``.
    """
    if isinstance(rest, float) and rest == 1.0:
        e = jnp.sqrt(dx * dx + dy * dy + dz * dz) - 1.0
        return 0.5 * kappa * jnp.maximum(e, 0.0) ** 2
    rest = in_dtype_of(rest, dx, dy, dz)
    e = jnp.sqrt(dx * dx + dy * dy + dz * dz) / rest - 1.0
    return 0.5 * kappa * rest * jnp.maximum(e, 0.0) ** 2
