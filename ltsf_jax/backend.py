"""XLA CPU settings for entry points (the ``ltsf`` command, benchmarks, notebooks).

XLA reads its flags once, when JAX starts its backend (the first computation), so these
are functions for a program's entry point to call, not import side effects.
"""

from __future__ import annotations

import os
import warnings

WIDE_VECTORS = "--xla_cpu_prefer_vector_width=512"


def prefer_wide_vectors(warn: bool = True) -> bool:
    """Ask XLA's CPU code generator for 512-bit vectors (AVX-512; other CPUs keep theirs).

    The vector width sets how many lanes one instruction computes, not the arithmetic:
    measured on the 2-core AVX-512 box, a batched sweep runs 8 % faster and returns the
    same diagnostics bit for bit (1024 domain-map runs of 2 orbits). Appends
    `WIDE_VECTORS` to ``XLA_FLAGS``; returns whether it did. Does nothing once the backend
    has started (and warns, unless ``warn=False``: for an entry point that may also be
    called inside a running program, as the CLI's ``main``), and nothing when
    ``XLA_FLAGS`` already names a vector width.
    """
    from jax._src import xla_bridge

    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_prefer_vector_width" in flags:
        return False
    if xla_bridge.backends_are_initialized():
        if warn:
            warnings.warn("prefer_wide_vectors: JAX's backend has started already; call it before the first computation",
                          stacklevel=2)
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {WIDE_VECTORS}".strip()
    return True
