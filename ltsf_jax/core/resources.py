"""How much memory and disk this machine has free, to refuse a job that cannot fit
before it starts (a grid of 1e10 runs, say) instead of failing deep inside it."""

from __future__ import annotations

import os
import shutil


def available_memory_bytes() -> int | None:
    """Memory available to a new allocation (Linux ``MemAvailable``; else physical
    memory), or ``None`` where the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def free_disk_bytes(path) -> int | None:
    """Free space of the file system that holds ``path`` (an existing folder)."""
    try:
        return shutil.disk_usage(path).free
    except OSError:
        return None


def format_bytes(n: float) -> str:
    """``n`` bytes in binary units: ``"7.3 TiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    raise AssertionError("unreachable: the loop returns at its last unit")


RESULT_BYTES_PER_RUN = 258
"""Bytes of one run's results in a sweep: every variable of the dataset's schema, the final
state most of them (`ltsf_jax.analyses.schema.bytes_per_run`, which a test holds it to)."""
SWEEP_MEMORY_PER_RUN = 5 * RESULT_BYTES_PER_RUN + 64
"""Bytes a sweep holds per run at its peak, about: the results and their copies on the way
out (chunks, their concatenation, the input order, the dataset) and the inputs."""


def check_fits_in_memory(runs: int, what: str) -> None:
    """Refuse a sweep of ``runs`` whose results would not fit in the memory available now."""
    need, available = runs * SWEEP_MEMORY_PER_RUN, available_memory_bytes()
    if available is not None and need > 0.8 * available:
        raise ValueError(
            f"{what} is {runs:.3g} runs: their results need ~{format_bytes(need)} of memory, more than the "
            f"{format_bytes(available)} available; write them chunk by chunk to disk with "
            "ltsf_jax.sweep_to_store (ltsf domain --store FILE.zarr), or take a smaller grid"
        )


def check_fits_on_disk(runs: int, folder, what: str) -> None:
    """Refuse a store of ``runs`` whose results would not fit on the disk of ``folder``."""
    need, free = runs * RESULT_BYTES_PER_RUN, free_disk_bytes(folder)
    if free is not None and need > free:
        raise ValueError(
            f"{what} is {runs:.3g} runs: a store of them needs up to {format_bytes(need)} on disk "
            f"(uncompressed), {format_bytes(free)} are free in {folder}; take a smaller grid or another disk"
        )
