"""How the batched loop is compiled on a CPU: per-program XLA options, buffering hints.

Options given to one compile (``jax.jit(..., compiler_options=...)``) change only that
program: no ``XLA_FLAGS``, nothing set on import, nothing for the caller to do before
JAX starts. `OwnBuffer` marks the values that the loop's kernels should read from memory
rather than recompute.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool

CPU_COMPILER_OPTIONS: dict = {"xla_cpu_prefer_vector_width": 512}
"""Options of a `cpu_tuned_jit` program that runs on a CPU.

512-bit vectors: eight float64 lanes per instruction on an AVX-512 CPU (others keep
their widest). It changes how many lanes an instruction computes, not the arithmetic:
the same diagnostics bit for bit, and faster (`benchmarks/README.md`). ``{}`` gives XLA's
defaults; the next call compiles with whatever this holds then (one compiled program per
set of options)."""


def platform_of(tree) -> str:
    """The platform of the first JAX array in ``tree``; the default backend's if none."""
    for leaf in jax.tree.leaves(tree):
        if isinstance(leaf, jax.Array):
            return next(iter(leaf.devices())).platform
    return jax.default_backend()


def cpu_tuned_jit(fun: Callable) -> Callable:
    """`equinox.filter_jit` of ``fun``, compiled with `CPU_COMPILER_OPTIONS` when its
    arrays live on a CPU and with XLA's defaults elsewhere (accelerators)."""
    compiled: dict[tuple, Callable] = {}
    lock = threading.Lock()  # (the sweep calls from one thread per core)

    @functools.wraps(fun)
    def call(*args, **kwargs):
        options = CPU_COMPILER_OPTIONS if platform_of((args, kwargs)) == "cpu" else {}
        key = tuple(sorted(options.items()))
        with lock:
            if key not in compiled:
                # equinox's overloads of filter_jit omit its **jitkwargs (compiler_options): the ignore
                compiled[key] = eqx.filter_jit(fun, compiler_options=dict(options) or None)  # pyright: ignore[reportCallIssue]
        return compiled[key](*args, **kwargs)

    return call


class OwnBuffer(NamedTuple):
    """A hint to XLA's CPU fusion: keep a value in a buffer of its own.

    XLA:CPU compiles the batched loop into one small kernel per lane array and fuses
    cheap expressions into every kernel that reads them, recomputing them there; a
    division counts as expensive, so its result is written to memory once and read
    back. ``own(x)`` is ``x / one`` with ``one`` an exact 1.0 that XLA cannot fold (built
    from a traced value by `from_traced`), so the result is bit for bit ``x``, stored
    once. Without it, every later Runge–Kutta stage recomputes the earlier stages'
    accelerations (`benchmarks/README.md`, "The loop's duplicated work").
    ``OwnBuffer(1.0)`` folds away: no hint, the same values.
    """

    one: Array | float

    @classmethod
    def from_traced(cls, x: Array) -> OwnBuffer:
        """The hint built from a traced nonzero scalar ``x`` (``one = x / x``, exactly 1.0)."""
        return cls(x / x)

    def __call__(self, x: Array) -> Array:
        """``x``, in its own buffer."""
        return x / self.one

    def mask(self, mask: Bool[Array, ...]) -> Bool[Array, ...]:
        """A boolean ``mask`` in its own buffer (as 0/1 divided by ``one``), so that the
        many select kernels that use it read it instead of recomputing it."""
        return jnp.where(mask, 1.0, 0.0) / self.one > 0.5
