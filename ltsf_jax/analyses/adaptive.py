"""Adaptive domain maps (docs/model.md §7.3): a coarse grid, refined level by level where
neighbouring cells differ, uniform blocks filled from their corners.

On an ``n_theta x n_omega`` grid the level of stride ``s`` has the *nodes*
``{0, s, 2s, ...} ∪ {n - 1}`` on each axis; consecutive nodes bound its *blocks*. The
coarse level computes every node of the stride ``Refinement.coarse``. A block is
*uniform* when its four corners have one motion class (and, with ``variable``, that
diagnostic's corner values lie within ``tolerance`` of each other); a uniform block's
cells that were not computed are *filled* with the corners' class. Every other block is
refined: the nodes of stride ``s/2`` inside it (its closed range) are computed and its
four children are judged at the next level, down to stride 1, where every cell of a
refined block is a node. With ``neighbours`` (the default) the blocks next to a refined
block (8-neighbourhood) are refined too.

The risk is in the rule: an island of another class that touches no corner of a block
is not seen, unless a refined neighbour reaches it. Islands smaller than a coarse block
inside a uniform region are missed; `benchmarks/adaptive_map.py` measures the agreement
with full maps.

`adaptive_map` is the bookkeeping only: it asks a ``compute`` callback for the classes of
the cells of each level (sorted flat indices, so a level's cells are the same on every
run that saw the same classes: a store resumes level by level) and returns the filled
classes and which cells were computed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ..core.validation import check_int, check_positive

MIN_COARSE_NODES = 33
"""The default coarse stride is the largest power of two that leaves at least this many
nodes on the shorter axis (the 512 x 512 map: stride 16)."""


@dataclasses.dataclass(frozen=True)
class Refinement:
    """How an adaptive map refines (module docstring).

    - ``coarse``: the coarse level's stride in cells, a power of two >= 2; ``None``: the
      largest that leaves `MIN_COARSE_NODES` nodes on the shorter axis (at least 2).
    - ``variable``, ``tolerance``: also refine where this float diagnostic of the sweep
      (``"max_abs_angle"``, ``"min_distance_01"``, ...) spreads by more than ``tolerance``
      over a block's corners; ``None``: classes only.
    - ``neighbours``: also refine the 8 blocks around a refined one.
    """

    coarse: int | None = None
    variable: str | None = None
    tolerance: float | None = None
    neighbours: bool = True

    def __post_init__(self):
        if self.coarse is not None:
            c = check_int("coarse", self.coarse)
            if c < 2 or c & (c - 1):
                raise ValueError(f"coarse must be a power of two >= 2 (cells per coarse block), got {c}")
        if (self.variable is None) != (self.tolerance is None):
            raise ValueError("refine's variable and tolerance go together: give both or neither")
        if self.tolerance is not None:
            check_positive("tolerance", self.tolerance)

    def stride(self, shape: tuple[int, int]) -> int:
        """The coarse stride for a grid of ``shape``; refuses a grid too small to refine."""
        n = min(shape)
        if n < 5:
            raise ValueError(
                f"an adaptive map needs at least 5 cells on each axis to refine, got a grid of "
                f"{shape[0]} x {shape[1]}"
            )
        if self.coarse is None:
            stride = 2
            while axis_nodes(n, 2 * stride).size >= MIN_COARSE_NODES:
                stride *= 2
            return stride
        if 2 * self.coarse > n - 1:
            raise ValueError(
                f"coarse = {self.coarse} leaves fewer than 3 nodes on an axis of {n} cells: use coarse <= "
                f"{2 ** math.floor(math.log2((n - 1) / 2))}"
            )
        return self.coarse

    def attrs(self) -> dict:
        """The refinement as dataset attributes (plain JSON types)."""
        return {
            "adaptive": 1,
            "refine_coarse": int(self.coarse or 0),
            "refine_variable": self.variable or "",
            "refine_tolerance": float(self.tolerance or 0.0),
            "refine_neighbours": int(self.neighbours),
        }


def as_refinement(refine) -> Refinement | None:
    """``refine`` of `ltsf_jax.sweep`: ``None``/``False`` (a full map), ``True`` (the
    default `Refinement`), an int (the coarse stride) or a `Refinement`, whose ``variable``
    must be a scalar float diagnostic of the sweep's schema."""
    if refine is None or refine is False:
        return None
    if refine is True:
        return Refinement()
    if isinstance(refine, (int, np.integer)):
        return Refinement(coarse=int(refine))
    if not isinstance(refine, Refinement):
        raise ValueError(
            f"refine must be None, True, a coarse stride (a power of two) or a Refinement, got {refine!r}"
        )
    from . import schema  # here: the command line builds a Refinement before JAX loads

    names = [n for n, v in schema.VARIABLES.items() if v.dtype is np.float64 and not v.state]
    if refine.variable is not None and refine.variable not in names:
        raise ValueError(
            f"refine's variable must be a scalar float diagnostic, one of {names}; got {refine.variable!r}"
        )
    return refine


def axis_nodes(n: int, stride: int) -> np.ndarray:
    """The nodes of an axis of ``n`` cells at ``stride``: ``0, stride, ...`` and ``n - 1``."""
    return np.unique(np.r_[np.arange(0, n, stride), n - 1])


def block_of(nodes: np.ndarray, n: int) -> np.ndarray:
    """For each cell ``0..n-1`` of an axis, the block (between consecutive ``nodes``) that
    starts at or before it (the last cell: the last block)."""
    return np.clip(np.searchsorted(nodes, np.arange(n), side="right") - 1, 0, nodes.size - 2)


def dilate(mask: np.ndarray) -> np.ndarray:
    """``mask`` grown by one block in the 8-neighbourhood."""
    pad = np.pad(mask, 1)
    out = np.zeros_like(mask)
    for di in (0, 1, 2):
        for dj in (0, 1, 2):
            out |= pad[di : di + mask.shape[0], dj : dj + mask.shape[1]]
    return out


def covered(refine: np.ndarray, nt: np.ndarray, nw: np.ndarray, shape) -> np.ndarray:
    """Cells inside the closed range of a refined block (a cell on a node line belongs to
    the blocks on both sides)."""
    out = np.zeros(shape, dtype=bool)
    bt, bw = block_of(nt, shape[0]), block_of(nw, shape[1])
    on_t = np.isin(np.arange(shape[0]), nt) & (bt > 0)
    on_w = np.isin(np.arange(shape[1]), nw) & (bw > 0)
    for ti in (bt, np.where(on_t, bt - 1, bt)):
        for wj in (bw, np.where(on_w, bw - 1, bw)):
            out |= refine[ti[:, None], wj[None, :]]
    return out


def adaptive_map(
    shape: tuple[int, int],
    refinement: Refinement,
    compute: Callable[[np.ndarray], dict[str, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Run the levels of an adaptive map on a grid of ``shape`` (module docstring).

    ``compute(flat)``: the results of the cells ``flat`` (sorted flat indices in C order),
    at least ``"motion"`` and ``refinement.variable``. Returns ``(motion, computed,
    per_level)``: the classes on the full grid (computed or filled), the cells computed,
    and the cells computed at each level.
    """
    stride = refinement.stride(shape)
    motion = np.full(shape, -1, dtype=np.int8)
    values = np.full(shape, np.nan) if refinement.variable else None
    computed = np.zeros(shape, dtype=bool)
    per_level = []

    def run(cells: np.ndarray) -> None:
        flat = np.flatnonzero(cells & ~computed)
        per_level.append(int(flat.size))
        if flat.size == 0:
            return
        out = compute(flat)
        motion.flat[flat] = out["motion"]
        if values is not None and refinement.variable is not None:
            values.flat[flat] = out[refinement.variable]
        computed.flat[flat] = True

    nt, nw = axis_nodes(shape[0], stride), axis_nodes(shape[1], stride)
    grid = np.zeros(shape, dtype=bool)
    grid[np.ix_(nt, nw)] = True
    run(grid)
    active = np.ones((nt.size - 1, nw.size - 1), dtype=bool)
    while True:
        c = motion[np.ix_(nt, nw)]
        corners = (c[:-1, :-1], c[1:, :-1], c[:-1, 1:], c[1:, 1:])
        differ = np.zeros_like(active)
        for other in corners[1:]:
            differ |= other != corners[0]
        if values is not None:
            v = values[np.ix_(nt, nw)]
            vc = np.stack([v[:-1, :-1], v[1:, :-1], v[:-1, 1:], v[1:, 1:]])
            differ |= ~(vc.max(axis=0) - vc.min(axis=0) <= float(refinement.tolerance or 0.0))  # NaN: refine
        refine = active & differ
        if refinement.neighbours:
            refine = active & dilate(refine)
        bt, bw = block_of(nt, shape[0]), block_of(nw, shape[1])
        uniform = (active & ~refine)[bt[:, None], bw[None, :]] & ~computed
        motion[uniform] = c[:-1, :-1][bt[:, None], bw[None, :]][uniform]
        if stride == 1 or not refine.any():
            break
        half = stride // 2
        ht, hw = axis_nodes(shape[0], half), axis_nodes(shape[1], half)
        grid = np.zeros(shape, dtype=bool)
        grid[np.ix_(ht, hw)] = True
        run(grid & covered(refine, nt, nw, shape))
        active = refine[bt[ht[:-1], None], bw[None, hw[:-1]]]  # each child block's parent
        nt, nw, stride = ht, hw, half
    return motion, computed, per_level
