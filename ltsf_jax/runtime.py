"""Process settings for the entry points (CLI, benchmarks): float64 and XLA's CPU vectors.

Not applied on import: `configure` is called by ``ltsf`` and the benchmark scripts, before
the first computation; library users call it themselves (or set the same flags).
"""

from __future__ import annotations

import os

WIDE_VECTORS = "--xla_cpu_prefer_vector_width=512"


def _has_avx512() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            return any(line.startswith("flags") and " avx512f" in line for line in fh)
    except OSError:
        return False


def configure(wide_vectors: bool | None = None) -> None:
    """Enable float64 and, on AVX-512 CPUs, 512-bit vectors in XLA's CPU code.

    The batched loop is elementwise over lanes; 512-bit vectors measured 14 % faster on
    the 2-core AVX-512 box (`benchmarks/README.md`). ``XLA_FLAGS`` is read when the
    backend starts, so this must run before the first computation; an existing
    ``--xla_cpu_prefer_vector_width`` in ``XLA_FLAGS`` is left alone.
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    if wide_vectors is None:
        wide_vectors = _has_avx512()
    flags = os.environ.get("XLA_FLAGS", "")
    if wide_vectors and "xla_cpu_prefer_vector_width" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {WIDE_VECTORS}".strip()
