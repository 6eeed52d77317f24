"""XLA compile options for the sweep's batched loop, set per compiled program.

Options given to one compile (``jax.jit(..., compiler_options=...)``) change only that
program: no ``XLA_FLAGS``, nothing set on import, nothing for the caller to do before
JAX starts.
"""

from __future__ import annotations

import functools
import threading
from typing import Callable

import equinox as eqx
import jax

CPU_COMPILER_OPTIONS: dict = {"xla_cpu_prefer_vector_width": 512}
"""Options of a `cpu_tuned_jit` program that runs on a CPU.

512-bit vectors: eight float64 lanes per instruction on an AVX-512 CPU (others keep
their widest). It changes how many lanes an instruction computes, not the arithmetic:
measured on the sweep loop, the same diagnostics bit for bit and 8-30 % faster
(`benchmarks/README.md`). ``{}`` gives XLA's defaults; the next call compiles with
whatever this holds then (one compiled program per set of options)."""


def _platform(tree) -> str:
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
        options = CPU_COMPILER_OPTIONS if _platform((args, kwargs)) == "cpu" else {}
        key = tuple(sorted(options.items()))
        with lock:
            if key not in compiled:
                compiled[key] = eqx.filter_jit(fun, compiler_options=dict(options) or None)
        return compiled[key](*args, **kwargs)

    return call
