"""Critical spin rates on a line ``theta0 = const`` (docs/model.md §7.2): the class boundary
by batched grid refinement, and the taut boundary by Newton on a smooth indicator.

For one sign of ``omega0`` the classes along ``|omega0/Omega| in [lo, hi]`` give two
boundaries, each a change from an *old* class below to a *new* class above:

- the **pendulum limit**: old = pendulum-like, new = anything else;
- the **spinning onset**: old = anything but spinning, new = spinning.

Where the change is clean (one change on the fine grid), it is a number, refined to a
bracket of width ``tol``. In a chaotic fringe the classes alternate cell by cell and
round-off alone moves the first cell of the new class; there the result is the **onset
interval** from the first value of the new class to the last value of the old class, with
the fraction of the new class between them: no single number is claimed.

- `critical_values` finds the **class boundary**: a coarse scan, a fine scan of the
  fringe (widened until the classes on both sides are settled over ``margin``), and nested
  grids of ``points`` runs on the first new and last old cells until their brackets are
  narrower than ``tol``; every grid is one batched sweep.
- `ltsf_jax.analyses.taut.critical_omega` finds the **taut boundary** (Newton on a smooth
  indicator) and checks it against the classes.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..physics.params import FormationParams
from ..solvers.batch import run_points
from ..solvers.diagnostics import Diagnostics
from ..solvers.options import RunOptions
from ..solvers.record import RunRecord
from .classify import Motion, classify
from .search import SearchOptions, search_record, split_settings

CLASS_BOUNDARY = "class boundary"
TAUT_BOUNDARY = "taut boundary"
NAN2 = (math.nan, math.nan)


@dataclasses.dataclass(frozen=True)
class BoundarySearch:
    """One critical value of `critical_values` or `critical_omega` (in ``|omega0/Omega|``).

    - ``quantity``: ``"class boundary"`` (where the classification changes on the line) or
      ``"taut boundary"`` (the root of the smooth indicator, `ltsf_jax.analyses.boundary`);
    - ``value``: the root (taut boundary), the midpoint of the final bracket (a clean class
      boundary), NaN for a fragmented class boundary or none found;
    - ``interval``: ``(lo, hi)`` in which the class changes at the width searched: the
      final bracket of a clean change; for a fragmented one, from the first value of the
      new class to the last value of the old class;
    - ``fragmented``: more than one class change on the fine grid; ``new_fraction`` the
      fraction of the new class between the interval's ends on that grid (NaN when clean);
      ``changes`` the class changes counted on the fine scan, of step ``grid_step``. In a
      chaotic fringe a finer grid finds more isolated cells, some outside the interval
      (measured: none on a grid twice as fine, one 0.03 out on a grid four times as fine,
      situation 1, ``omega0 > 0``, 4 orbits); the interval is a statement at ``grid_step``;
    - ``method``: what produced ``value`` (``"gradient"``, or ``"bisection"``, with the
      reason of a fallback in ``note``); ``converged_by``: ``"residual"`` (Newton,
      ``|g| < gtol``), ``"bracket"`` (Newton's bracket shrank below ``xtol`` without a small
      ``|g|``: a jump, not a root), ``"width"`` (class brackets narrower than ``tol``) or
      ``""`` (not converged); ``residual``: ``g`` at the root (gradient) or the half-width
      of the final bracket;
    - ``runs``: class trajectories of the search (shared ones counted for both boundaries),
      ``solves``: indicator solves (primal + tangent each); ``history``: their
      ``(|omega0/Omega|, g, dg/d|omega0/Omega|)``.
    """

    boundary: str
    quantity: str
    value: float
    interval: tuple[float, float]
    fragmented: bool
    new_fraction: float
    changes: int
    method: str
    converged: bool
    converged_by: str
    residual: float
    runs: int
    solves: int = 0
    note: str = ""
    history: tuple = ()
    grid_step: float = math.nan

    @classmethod
    def none(cls, boundary: str, runs: int, note: str) -> BoundarySearch:
        """No class change found (or none searched, as ``note`` says)."""
        return cls(
            boundary,
            CLASS_BOUNDARY,
            math.nan,
            NAN2,
            False,
            math.nan,
            0,
            "bisection",
            False,
            "",
            math.nan,
            runs,
            note=note,
        )

    @property
    def width(self) -> float:
        """``interval[1] - interval[0]`` (negative never: a fragmented interval runs upward too)."""
        return self.interval[1] - self.interval[0]

    def describe(self, digits: int = 4) -> str:
        """One short phrase: the number where there is one, else the interval."""
        name = "pendulum limit" if self.boundary == "pendulum" else "spinning onset"
        lo, hi = self.interval
        if not math.isfinite(lo):
            return f"{name}: none in the searched range"
        if self.fragmented:
            return (
                f"{name}: fragmented over [{lo:.{digits}f}, {hi:.{digits}f}] ({self.new_fraction:.0%} "
                f"{'not pendulum-like' if self.boundary == 'pendulum' else 'spinning'}, "
                f"{self.changes} changes on a {self.grid_step:g} grid)"
            )
        interval = f"[{lo:.{digits}f}, {hi:.{digits}f}]"
        return f"{name}: {self.value:.{digits}f} ({self.quantity}; class change in {interval})"


@dataclasses.dataclass(frozen=True)
class CriticalResult:
    """Both critical values at one ``theta0`` and sign of ``omega0``; ``runs``: class
    trajectories integrated by the whole call; ``options``: the runs' `RunOptions`, every
    setting resolved; ``search``: the `SearchOptions` searched with."""

    situation: int
    theta0: float
    sign: int
    pendulum: BoundarySearch
    spinning: BoundarySearch
    runs: int
    options: RunOptions | None = None
    search: SearchOptions | None = None

    @property
    def pendulum_limit(self) -> float:
        return self.pendulum.value

    @property
    def spinning_onset(self) -> float:
        return self.spinning.value

    @property
    def converged(self) -> bool:
        return self.pendulum.converged and self.spinning.converged

    def __str__(self) -> str:
        sign = "<" if self.sign < 0 else ">"
        head = f"situation {self.situation}, theta0 = {self.theta0:g} rad, omega0 {sign} 0"
        return "\n".join([head] + [f"  {s.describe()}" for s in (self.pendulum, self.spinning)])


def is_new(boundary: str, motion: np.ndarray) -> np.ndarray:
    """True where ``motion`` is the new class of ``boundary`` (see module docstring)."""
    return motion != Motion.PENDULUM if boundary == "pendulum" else motion == Motion.SPINNING


class ClassLine:
    """The classes found so far on the line ``theta0 = search.theta0`` (sign ``search.sign``)
    of ``record``'s runs, kept sorted by ``|omega0/Omega|``.

    `add` runs new points as one batched sweep in whole chunks of ``search.chunk`` runs
    (one compiled shape for every call); failed runs are kept but count as neither class.
    """

    def __init__(self, record: RunRecord, search: SearchOptions):
        self.x = np.empty(0)
        self.motion = np.empty(0, int)
        self.runs = 0
        theta0, sign, chunk = float(search.theta0), search.sign, search.chunk

        def classes(x):  # padded to whole chunks: every call reuses one compiled chunk shape
            padded = np.concatenate([x, np.full(-x.size % chunk, x[-1])])
            out = run_points(
                record,
                np.full(padded.size, theta0),
                sign * padded,
                progress=search.progress,
                chunk_size=chunk,
            )
            return np.asarray(classify(Diagnostics(**out), search.collapse_threshold))[: x.size]

        self.classes = classes

    def add(self, x) -> None:
        x = np.setdiff1d(np.unique(np.asarray(x, float)), self.x)
        if x.size:
            c = self.classes(x)
            self.runs += x.size
            order = np.argsort(np.concatenate([self.x, x]), kind="stable")
            self.x = np.concatenate([self.x, x])[order]
            self.motion = np.concatenate([self.motion, c])[order]

    def coarse(self, lo: float, hi: float, step: float) -> None:
        """The coarse scan of ``[lo, hi]``, ``step`` apart or closer (at least 3 points)."""
        self.add(np.linspace(lo, hi, max(3, math.ceil((hi - lo) / step) + 1)))

    def labelled(self, boundary):
        """``(x, new)`` over the runs that did not fail."""
        ok = self.motion != Motion.FAILED
        return self.x[ok], is_new(boundary, self.motion[ok])

    def extremes(self, boundary):
        """``(first_bracket, last_bracket)``: the brackets around the first value of the new
        class and around the last value of the old class (``None`` where there is none)."""
        x, new = self.labelled(boundary)
        if not new.any() or new.all():
            return None, None
        first = np.argmax(new)
        last = x.size - 1 - np.argmax(~new[::-1])
        first_b = (x[first - 1], x[first]) if first > 0 else None
        last_b = (x[last], x[last + 1]) if last < x.size - 1 else None
        return first_b, last_b

    def brackets(self, boundary):
        """`extremes` of a boundary the scans have found: both brackets exist."""
        first, last = self.extremes(boundary)
        assert first is not None and last is not None, f"the {boundary} boundary has lost a bracket"
        return first, last


def class_boundaries(line: ClassLine, search: SearchOptions) -> dict[str, BoundarySearch]:
    """The class boundaries on ``line`` (see module docstring; ``search``: `SearchOptions`)."""
    boundaries, lo, hi, margin, tol, points = (
        search.boundaries,
        search.lo,
        search.hi,
        search.margin,
        search.tol,
        search.points,
    )
    scan_step = search.scan_step
    line.coarse(lo, hi, search.step)
    out, scans = {}, {}
    for b in boundaries:
        first, last = line.extremes(b)
        if first is None or last is None:
            out[b] = BoundarySearch.none(
                b, line.runs, f"no change from the old to the new class in [{lo:g}, {hi:g}]"
            )
        else:
            scans[b] = [max(lo, min(first[1], last[0]) - margin), min(hi, max(first[1], last[0]) + margin)]
    scan_grid = lambda a, z: (
        np.arange(math.ceil(a / scan_step - 1e-9), math.floor(z / scan_step + 1e-9) + 1) * scan_step
    )
    # fine scan of each fringe, widened while a change lies within margin/2 of its edge
    for _ in range(16):
        line.add(np.concatenate([scan_grid(a, z) for a, z in scans.values()] or [np.empty(0)]))
        grown = False
        for b, span in scans.items():
            first, last = line.brackets(b)
            if first[1] - span[0] < 0.5 * margin and span[0] > lo:
                span[0], grown = max(lo, span[0] - margin), True
            if span[1] - last[0] < 0.5 * margin and span[1] < hi:
                span[1], grown = min(hi, span[1] + margin), True
        if not grown:
            break
    # nested grids on the brackets of the first new and the last old value
    for _ in range(64):
        todo = {br for b in scans for br in line.brackets(b) if br[1] - br[0] > tol}
        if not todo:
            break
        line.add(np.concatenate([np.linspace(a, z, points + 2)[1:-1] for a, z in todo]))
    for b, (s0, s1) in scans.items():
        first, last = line.brackets(b)
        ok = max(first[1] - first[0], last[1] - last[0]) <= tol * (1 + 1e-9)
        x, new = line.labelled(b)
        fine = scan_grid(s0, s1)
        changes = int(np.count_nonzero(np.diff(new[np.isin(x, fine)].astype(int))))
        common: dict[str, Any] = dict(
            method="bisection",
            converged=ok,
            converged_by="width" if ok else "",
            runs=line.runs,
            grid_step=scan_step,
            residual=0.5 * max(first[1] - first[0], last[1] - last[0]),
        )
        if last[0] - first[1] > tol:  # fragmented: the new class begins more than tol below the old one ends
            grid = np.isin(x, fine) & (x >= first[1]) & (x <= last[0])
            if np.count_nonzero(grid) < 3:  # narrower than the scan: a uniform grid of its own
                g = np.linspace(first[1], last[0], points)
                line.add(g)
                x, new = line.labelled(b)
                grid = np.isin(x, g)
            out[b] = BoundarySearch(
                b,
                CLASS_BOUNDARY,
                math.nan,
                (float(first[1]), float(last[0])),
                True,
                float(np.mean(new[grid])),
                max(changes, 2),
                **common,
            )
        else:  # one change at the width searched: both brackets (the same one if it is clean) hold it
            hull = (float(min(first[0], last[0])), float(max(first[1], last[1])))
            out[b] = BoundarySearch(
                b, CLASS_BOUNDARY, 0.5 * (hull[0] + hull[1]), hull, False, math.nan, changes, **common
            )
    return {b: dataclasses.replace(out[b], runs=line.runs) for b in boundaries}


def critical_values(
    params: FormationParams,
    situation,
    options: RunOptions | None = None,
    search: SearchOptions | None = None,
    **settings,
) -> CriticalResult:
    """The class boundaries (pendulum limit, spinning onset) on one line (module docstring).

    ``search`` (`SearchOptions`) says which line and how it is searched: ``theta0``,
    ``sign`` of ``omega0``, ``boundaries``, ``[lo, hi]``, the coarse ``step``, the fine
    ``scan_step`` and its ``margin``, the final bracket width ``tol``, ``points`` per
    bracket and round, ``collapse_threshold``, ``chunk``. ``options`` (`RunOptions`): the
    runs' settings, as in `ltsf_jax.sweep` (its start: unstretched unless
    ``prestretch=True``). ``**settings``: fields of either, as keywords.
    """
    search, run = split_settings(search, settings)
    return class_search(search_record(params, situation, options, run, search), search)


def class_search(record: RunRecord, search: SearchOptions) -> CriticalResult:
    """`critical_values` of ``record``'s runs."""
    line = ClassLine(record, search)
    return assemble(record, search, class_boundaries(line, search), line.runs)


def assemble(record: RunRecord, search: SearchOptions, found: dict, runs: int) -> CriticalResult:
    """A `CriticalResult`; a boundary not searched is marked so."""
    skipped = lambda b: BoundarySearch.none(b, 0, "not searched")
    return CriticalResult(
        record.situation.number,
        float(search.theta0),
        int(search.sign),
        found.get("pendulum") or skipped("pendulum"),
        found.get("spinning") or skipped("spinning"),
        int(runs),
        record.options,
        search,
    )
