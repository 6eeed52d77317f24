"""The formation as a graph: point masses (the satellites, the tethers' beads) joined by
elastic, tension-only segments (docs/model.md §10).

Bodies are numbered satellites first (S0, S1, S2), then the beads of tether S0–S1 ordered
from S0 outward, then those of S0–S2. Each segment joins a ``near`` body (towards S0) to a
``far`` one; a tether of ``beads`` interior beads is ``beads + 1`` segments. Any topology
(a chain of sub-satellites, a hub and its spokes) is another `Graph`.

Units, as the models': masses over ``m1`` (S1's), lengths over ``L1``, stiffnesses over
``EA1`` (a segment keeps its tether's axial stiffness ``EA``; its spring constant
``EA/l`` grows as it shortens).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class Graph(eqx.Module):
    """Bodies and segments (module docstring): ``mass`` (n,) over ``m1``; ``rest`` (s,) the
    segments' rest lengths over ``L1``; ``stiffness`` (s,) their ``EA`` over ``EA1``;
    ``near``, ``far`` (static) the body indices each segment joins; ``beads`` (static) the
    interior beads per tether of a bead chain (`bead_chain`); ``mirrored`` (static): S2's
    side is S1's mirror image (equal bodies, tethers and tether masses)."""

    mass: Float[Array, " n"]
    rest: Float[Array, " s"]
    stiffness: Float[Array, " s"]
    near: tuple[int, ...] = eqx.field(static=True)
    far: tuple[int, ...] = eqx.field(static=True)
    beads: int = eqx.field(static=True, default=0)
    mirrored: bool = eqx.field(static=True, default=False)

    @property
    def bodies(self) -> int:
        """The number of bodies, satellites and beads."""
        return int(self.mass.shape[0])

    def incidence(self) -> np.ndarray:
        """The ``(s, n)`` incidence matrix: ``+1`` at each segment's far body, ``-1`` at its
        near one, so that ``pull @ incidence`` sums the segments' pulls on every body."""
        out = np.zeros((len(self.near), self.bodies))
        out[np.arange(len(self.near)), list(self.far)] = 1.0
        out[np.arange(len(self.near)), list(self.near)] = -1.0
        return out

    def tether_rest(self, tether: int) -> Array:
        """Tether ``tether``'s whole rest length (its segments' sum), over ``L1``."""
        return jnp.sum(self.rest[jnp.asarray(self.tether_segments(tether))])

    def tether_segments(self, tether: int) -> list[int]:
        """The segment indices of tether ``tether`` (0: S0–S1, 1: S0–S2), from S0 outward."""
        per = self.beads + 1
        return list(range(tether * per, (tether + 1) * per))


def bead_chain(ratios, tether_mass: tuple[float, float], beads: int) -> Graph:
    """The paper's two tethers as chains of ``beads`` interior beads each (docs/model.md §10).

    ``ratios``: ``(m0/m1, m2/m1, L2/L1, EA2/EA1)`` (`ltsf_jax.physics.params.FormationParams.ratios`;
    ``None`` for equal bodies and tethers); ``tether_mass``: each tether's mass over ``m1``.
    Tether ``i`` of rest length ``L_i`` and mass ``M_i`` becomes ``beads + 1`` segments of
    rest length ``L_i/(beads + 1)`` and the tether's ``EA``, with ``M_i/beads`` on each bead
    (the satellites keep their own masses).
    """
    m0, m2, l2, s2 = (1.0, 1.0, 1.0, 1.0) if ratios is None else (float(r) for r in ratios)
    per = beads + 1
    masses = [m0, 1.0, m2] + [M / max(beads, 1) for M in tether_mass for _ in range(beads)]
    near, far, rest, stiffness = [], [], [], []
    for i, (length, ea) in enumerate(((1.0, 1.0), (l2, s2))):
        chain = [0, *range(3 + i * beads, 3 + (i + 1) * beads), i + 1]  # S0, the beads outward, S_i
        near += chain[:-1]
        far += chain[1:]
        rest += [length / per] * per
        stiffness += [ea] * per
    f = lambda v: jnp.asarray(v, dtype=float)
    mirrored = ratios is None and tether_mass[0] == tether_mass[1]
    return Graph(f(masses), f(rest), f(stiffness), tuple(near), tuple(far), beads, mirrored)
