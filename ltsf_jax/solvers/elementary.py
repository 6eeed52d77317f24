"""Elementary functions written in arithmetic, for the batched loops on a CPU.

XLA's CPU backend has no vector form of ``atan2`` in float64: each lane calls the C
library, one element at a time, inside otherwise vectorized kernels
(`benchmarks/README.md`). `arctan2` is Cephes' ``atan`` (a degree 4/5 rational function on
``|x| <= 0.66``, Moshier 1984) after reducing ``atan2`` to ``atan(t)``, ``0 <= t <= 1``:
multiplies, two divisions and selects, which vectorize.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jaxtyping import Array, Float

_P = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_Q = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float(pi/2)


def _atan_unit(t):
    """``atan(t)`` for ``0 <= t <= 1``."""
    mid = t > 0.66
    x = jnp.where(mid, (t - 1.0) / (t + 1.0), t)  # |x| <= 0.66
    z = x * x
    p = z * (z * (z * (z * _P[0] + _P[1]) + _P[2]) + _P[3]) + _P[4]
    q = z * (z * (z * (z * (z + _Q[0]) + _Q[1]) + _Q[2]) + _Q[3]) + _Q[4]
    return jnp.where(mid, 0.25 * math.pi + 0.5 * _MOREBITS, 0.0) + (x + x * (z * p / q))


def arctan2(y: Float[Array, ...], x: Float[Array, ...]) -> Float[Array, ...]:
    """``atan2(y, x)`` in ``[-pi, pi]`` for finite inputs, within a few ulp of the C
    library's (tested against NumPy), signed zeros as in C: ``atan2(±0, +0) = ±0``,
    ``atan2(±0, -0) = ±pi``."""
    ay, ax = jnp.abs(y), jnp.abs(x)
    swap = ay > ax  # atan(ay/ax) = pi/2 - atan(ax/ay): the argument stays in [0, 1]
    num, den = jnp.where(swap, ax, ay), jnp.where(swap, ay, ax)
    t = jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)
    a = _atan_unit(t)
    hi = jnp.where(swap, 0.5 * math.pi - a, a)  # pi/2 - a or a; the rounding of pi/2 and pi
    lo = jnp.where(swap, _MOREBITS, 0.0)  # is carried apart and added last
    left = jnp.signbit(x)
    hi = jnp.where(left, math.pi - hi, hi)
    lo = jnp.where(left, 2.0 * _MOREBITS - lo, lo)
    a = hi + lo
    return jnp.where(jnp.signbit(y), -a, a)
