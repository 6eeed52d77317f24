"""The three in-plane situations of docs/model.md §3: axes, suppressed axis, mother mode, section.

S1 relative to S0 sits at ``d (sin(alpha) e_a + cos(alpha) e_b)``; ``omega = alpha'`` is
the spin rate relative to the rotating frame. In every situation the Poincaré section of
docs/model.md §6 is ``a = 0`` with ``b > 0`` (situation 1: ``x = 0, z > 0``; 2: ``y = 0, z > 0``;
3: ``x = 0, y < 0`` since ``e_b = -y``).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Situation:
    """One row of the docs/model.md §3 table (a static, hashable description)."""

    number: int
    spin_axis: str
    plane: str
    e_a: tuple[float, float, float]
    e_b: tuple[float, float, float]
    angle_name: str
    suppressed_axis: int | None  # 0, 1, 2 for x, y, z; None when no control is needed
    default_mother: str  # "free" or "held"
    section_coordinates: str  # names of the 3 section coordinates of docs/model.md §6

    @property
    def basis(self) -> np.ndarray:
        """``(2, 3)`` array with rows ``e_a``, ``e_b``."""
        return np.array([self.e_a, self.e_b], dtype=float)


SITUATIONS: dict[int, Situation] = {
    1: Situation(
        1, "orbit normal (y)", "x-z", (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), "theta", None, "free", "(x', z, z')"
    ),
    2: Situation(
        2, "along-track (x)", "y-z", (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), "varphi", 0, "held", "(z, z', y')"
    ),
    3: Situation(3, "radial (z)", "x-y", (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), "phi", 2, "held", "(x', y, y')"),
}


def get_situation(situation) -> Situation:
    """Return the `Situation` for ``1``, ``2``, ``3`` (int, str or `Situation`)."""
    if isinstance(situation, Situation):
        return situation
    try:
        key = int(situation)
        if key != float(situation):
            raise ValueError
    except (TypeError, ValueError):
        key = None
    if key not in SITUATIONS:
        raise ValueError(f"situation must be one of 1, 2, 3 (docs/model.md §3), got {situation!r}")
    return SITUATIONS[key]
