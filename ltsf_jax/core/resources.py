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
