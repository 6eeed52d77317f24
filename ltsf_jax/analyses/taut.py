"""The taut boundary (docs/model.md §7.1): critical spin rates by Newton with exact
derivatives on the smooth indicator of `ltsf_jax.analyses.boundary`, checked against the
classes.

`critical_omega` is the critical-value search users call: ``method="gradient"`` (default)
finds the root of the indicator, the **taut boundary**, and accepts it where the classes
change cleanly next to it; ``method="bisection"`` is the class boundary of
`ltsf_jax.analyses.critical.critical_values`. The result names its quantity (see
`ltsf_jax.analyses.critical.BoundarySearch`).
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jnp
import numpy as np

from ..physics.params import FormationParams
from ..solvers.options import RunOptions
from ..solvers.record import RunRecord
from .boundary import omega_indicator
from .critical import (
    TAUT_BOUNDARY,
    BoundarySearch,
    ClassLine,
    CriticalResult,
    assemble,
    class_boundaries,
    class_search,
)
from .search import SearchOptions, search_record, split_settings

CLASS_NAMES = {
    "pendulum": {False: "pendulum-like", True: "not pendulum-like"},
    "spinning": {False: "not spinning", True: "spinning"},
}


def newton_in_bracket(f, regular: float, other: float, xtol: float, gtol: float, max_iter: int):
    """Safeguarded Newton on ``g(x)`` with ``g(regular) > 0 >= g(other)``.

    Derivatives are trusted on the regular side only (``g > 0``: smooth, taut motion), so
    every Newton step starts from the best regular point; after a step that lands where
    ``g <= 0`` comes a secant step inside the bracket, and a step that would leave the
    bracket is replaced by bisection. Returns ``(x, g, iterations, converged_by, history)``
    with ``converged_by``
    - ``"residual"``: ``|g(x)| < gtol``, or a Newton step ``|g/g'|`` below ``xtol`` from a
      regular point, or a bracket narrower than ``xtol`` with ``|g|`` at its regular end
      within twice ``xtol`` times the larger slope at its ends (a root within ``xtol``;
      the slope can rise a hundredfold across the soft minimum's kink);
    - ``"bracket"``: a bracket narrower than ``xtol`` across which ``g`` jumps (no root);
    - ``""``: ``max_iter`` reached.
    """
    history = []
    lo, hi = regular, other
    g_lo, dg_lo = f(lo)
    g_hi = dg_hi = math.nan
    history.append((lo, g_lo, dg_lo))
    missed = False
    for it in range(1, max_iter + 1):
        if missed and math.isfinite(g_hi) and g_hi != g_lo:
            cand = lo - g_lo * (hi - lo) / (g_hi - g_lo)  # secant across the bracket
        else:
            cand = lo - g_lo / dg_lo if (math.isfinite(dg_lo) and dg_lo != 0.0) else math.nan
        x = cand if (math.isfinite(cand) and min(lo, hi) < cand < max(lo, hi)) else 0.5 * (lo + hi)
        g, dg = f(x)
        history.append((x, g, dg))
        step = abs(g / dg) if (math.isfinite(g) and math.isfinite(dg) and dg != 0.0) else math.inf
        if math.isfinite(g) and (abs(g) < gtol or (g > 0 and step < xtol)):
            return x, g, it, "residual", tuple(history)
        if math.isfinite(g) and g > 0:
            lo, g_lo, dg_lo, missed = x, g, dg, False
        else:
            hi, g_hi, dg_hi, missed = x, g, dg, True
        if abs(hi - lo) < xtol:  # a root if g at the regular end is within a step of xtol at the ends' slopes
            slope = max((abs(d) for d in (dg_lo, dg_hi) if math.isfinite(d)), default=0.0)
            smooth = abs(g_lo) <= 2.0 * slope * xtol
            return lo, g_lo, it, "residual" if smooth else "bracket", tuple(history)
    return lo, g_lo, max_iter, "", tuple(history)


def taut_root(f, boundary, bracket, lo, hi, xtol, gtol, max_iter):
    """Newton (`newton_in_bracket`) from a class bracket ``(old, new)`` of ``boundary``.

    The regular side is the old one for the pendulum limit, the new one for the spinning
    onset; the bracket is widened away from the change (up to 6 doublings) until ``g`` is
    positive there (the soft minimum may turn negative just before the classes change).
    Returns ``(x, g, iterations, converged_by, history)`` or ``None`` without a regular side.
    """
    width = bracket[1] - bracket[0]
    regular, other = (bracket[0], bracket[1]) if boundary == "pendulum" else (bracket[1], bracket[0])
    step = -width if boundary == "pendulum" else width
    g_reg = f(regular)[0]
    for _ in range(6):
        if g_reg > 0 or not (lo <= regular + step <= hi):
            break
        other, regular = regular, regular + step
        step *= 2.0
        g_reg = f(regular)[0]
    return newton_in_bracket(f, regular, other, xtol, gtol, max_iter) if g_reg > 0 else None


def critical_omega(
    params: FormationParams,
    situation,
    options: RunOptions | None = None,
    search: SearchOptions | None = None,
    **settings,
) -> CriticalResult:
    """Critical ``|omega0/Omega|`` from the pre-stretched start: the taut boundary by Newton
    (``search.method="gradient"``) or the class boundary (``"bisection"``, `critical_values`).

    Both start pre-stretched whatever ``prestretch`` says (from the unstretched start the
    flow is not differentiable, `ltsf_jax.analyses.boundary`). The gradient search takes
    the class bracket of the coarse scan (``step``), Newton with exact derivatives
    (``jax.jvp`` through ``diffrax.diffeqsolve`` in forward mode) to ``|g| < gtol`` (units
    of the indicator) or a bracket narrower than ``xtol``, and accepts the root where
    - ``check="local"`` (default): two class runs, the old class at ``root - check_width``
      and the new one at ``root + check_width``, so the class change straddles the root;
      ``interval`` is that pair (two runs cannot see classes alternate between them); or
    - ``check="bisection"``: the full class search is clean and its change lies within
      ``check_width`` of the root.
    A root converged only by bracket (a jump of ``g``), a failed check or no regular side
    falls back to the class boundary, with the reason in ``note``. ``search``
    (`SearchOptions`) as in `critical_values`, with the Newton settings and ``indicator``
    (`IndicatorSettings`: tolerances default to a tenth of the runs'); ``options``
    (`RunOptions`) as in `ltsf_jax.sweep`; ``**settings``: fields of either.
    """
    search, run = split_settings(search, settings)
    record = search_record(params, situation, options, run, search, prestretch=True)
    return taut_search(record, search)


def taut_search(record: RunRecord, search: SearchOptions) -> CriticalResult:
    """`critical_omega` of ``record``'s runs (resolved with ``prestretch=True``)."""
    if search.method == "bisection":
        return class_search(record, search)
    if record.options.beads:
        raise ValueError(
            f"beads = {record.options.beads}: the gradient search's taut indicator integrates massless "
            "tethers (docs/model.md §7.1); tethers with mass take the class search: method='bisection'"
        )
    indicator = search.indicator.for_run(record)
    line = ClassLine(record, search)
    line.coarse(search.lo, search.hi, search.step)
    tau1 = jnp.asarray(record.tau1)
    class_result = {}

    def fallback(b, why, history=()):
        if not class_result:
            class_result.update(class_boundaries(line, search))
        found = class_result[b]
        return dataclasses.replace(
            found,
            note=f"fallback to the class boundary: {why}" if why else found.note,
            solves=len(history),
            history=history,
        )

    out = {}
    check_width, xtol = search.check_width, search.xtol
    for b in search.boundaries:
        first, last = line.extremes(b)
        bracket = first if b == "pendulum" else last
        if bracket is None:
            out[b] = fallback(b, "")
            continue

        f = omega_indicator(record.model, search.theta0, search.sign, b, tau1, indicator)
        hist, seen = [], {}

        def logged(x, f=f, seen=seen, hist=hist):  # each indicator solve once, in the history
            if x not in seen:
                seen[x] = f(x)
                hist.append((x, *seen[x]))
            return seen[x]

        found = taut_root(logged, b, bracket, search.lo, search.hi, xtol, search.gtol, search.max_iter)
        if found is None:
            out[b] = fallback(
                b, "the indicator has no positive (regular) side near the class bracket", tuple(hist)
            )
            continue
        x, g, its, by, _ = found
        if by != "residual":
            why = (
                "Newton did not converge"
                if not by
                else f"Newton's bracket shrank to {xtol:g} at {x:.6f} with g = {g:.2e} (a jump, not a root)"
            )
            out[b] = fallback(b, why, tuple(hist))
            continue
        if search.check == "local":
            xs = np.array([x - check_width, x + check_width])
            line.add(xs)
            xl, new = line.labelled(b)
            on = new[np.isin(xl, xs)]
            if on.size == 2 and not on[0] and on[1]:
                out[b] = BoundarySearch(
                    b,
                    TAUT_BOUNDARY,
                    x,
                    (float(xs[0]), float(xs[1])),
                    False,
                    math.nan,
                    1,
                    "gradient",
                    True,
                    "residual",
                    g,
                    line.runs,
                    len(hist),
                    history=tuple(hist),
                )
                continue
            names = CLASS_NAMES[b]
            why = (
                f"a class run next to the taut boundary {x:.4f} failed"
                if on.size < 2
                else f"the classes at the taut boundary {x:.4f} -/+ {check_width:g} are "
                f"{names[on[0]]} / {names[on[1]]}, where a change through it needs {names[False]} below and "
                f"{names[True]} above"
            )
        else:
            ref = fallback(b, "")
            lo_c, hi_c = ref.interval
            distance = max(lo_c - x, x - hi_c, 0.0)
            if ref.converged and not ref.fragmented and distance <= check_width:
                out[b] = dataclasses.replace(
                    ref,
                    quantity=TAUT_BOUNDARY,
                    value=x,
                    method="gradient",
                    converged_by="residual",
                    residual=g,
                    solves=len(hist),
                    history=tuple(hist),
                )
                continue
            why = (
                f"the class boundary is fragmented over [{lo_c:.4f}, {hi_c:.4f}]"
                if ref.fragmented
                else f"the taut boundary {x:.4f} is {distance:.4f} from the class change "
                f"[{lo_c:.4f}, {hi_c:.4f}] (more than {check_width:g})"
            )
        out[b] = fallback(b, why, tuple(hist))
    return assemble(
        record, search, {b: dataclasses.replace(s, runs=line.runs) for b, s in out.items()}, line.runs
    )


COLUMNS = (
    ("unstretched", "class bisection"),
    ("pre-stretched", "gradient"),
    ("pre-stretched", "class bisection"),
)


def critical_table(
    params: FormationParams,
    situation,
    options: RunOptions | None = None,
    search: SearchOptions | None = None,
    *,
    gradient: bool = True,
    on_row=None,
    **settings,
) -> list[tuple]:
    """The critical values of both signs of ``omega0`` as `ltsf table` shows them.

    Rows ``(sign, start, method, CriticalResult, seconds)`` for each sign and column of
    `COLUMNS`: the class boundary from the paper's (unstretched) start, the gradient
    search and the class boundary from the pre-stretched start; every column with the same
    ``options`` (`RunOptions`) and ``search`` (`SearchOptions`: ``theta0``, ``tol``,
    ``collapse_threshold``, ...; its ``sign`` and ``method`` are the table's).
    ``gradient=False`` skips the gradient column; ``on_row``: called with each row as soon as
    it is computed (the command line prints it then).
    """
    search, run = split_settings(search, settings)
    records = {
        start: search_record(params, situation, options, run, search, prestretch=start == "pre-stretched")
        for start in ("unstretched", "pre-stretched")
    }
    rows = []
    for sign in (-1, 1):
        for start, method in COLUMNS:
            if method == "gradient" and not gradient:
                continue
            t = time.perf_counter()
            line = search.replace(sign=sign, method="gradient" if method == "gradient" else "bisection")
            r = (
                class_search(records[start], line)
                if start == "unstretched"
                else taut_search(records[start], line)
            )
            rows.append((sign, start, method, r, time.perf_counter() - t))
            if on_row is not None:
                on_row(rows[-1])
    return rows


def shown(s: BoundarySearch, digits: int = 4) -> tuple[str, str]:
    """``(value, class change)`` as the tables print them: the number of a clean change and its
    bracket; for a fragmented one no number, the onset interval and the new class's share."""
    if not math.isfinite(s.interval[0]):
        return "-", "none in the searched range"
    interval = f"[{s.interval[0]:.{digits}f}, {s.interval[1]:.{digits}f}]"
    if s.fragmented:
        share = "not pendulum-like" if s.boundary == "pendulum" else "spinning"
        return "-", f"{interval} fragmented, {s.new_fraction:.0%} {share}"
    return f"{s.value:.{digits}f}", interval
