"""Critical spin rates on a line ``theta0 = const`` (docs/model.md §7): class bisection and
a gradient search on the smooth indicators.

For one sign of ``omega0`` the classes along ``|omega0/Omega| in [lo, hi]`` give two
critical values: the **pendulum limit**, the first ``|omega0/Omega|`` at which the
motion stops being pendulum-like, and the **spinning onset**, from which on it is
spinning (up to ``hi``).

- `critical_values` brackets each on a coarse grid, then refills every bracket with
  ``points`` new runs per round (all brackets in one batched sweep) until its width is
  below ``tol``. In a chaotic zone the first/last change of class is what is refined.
- `critical_omega` does that, or (``method="gradient"``) runs Newton with exact ``jvp``
  derivatives on the smooth indicator of `ltsf_jax.analyses.boundary` (the taut
  boundary) and checks that the classes change within a stated width of its root.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..core.validation import check_angle, check_choice, check_fraction, check_int, check_positive
from ..physics.params import FormationParams
from ..solvers.batch import run_points
from ..solvers.diagnostics import Diagnostics
from ..solvers.options import RunOptions, run_options
from .boundary import IndicatorSettings, indicator_jvp
from .classify import Motion, classify


class CriticalValues(eqx.Module):
    """Critical ``|omega0/Omega|`` for one sign of ``omega0`` at one ``theta0``.

    ``pendulum_limit`` and ``spinning_onset`` are bracket midpoints, ``*_bracket`` the
    final brackets (their half-width is the uncertainty); NaN when the line has no such
    change within the searched range. ``runs`` counts the trajectories integrated.
    """

    situation: int
    theta0: float
    sign: int
    pendulum_limit: float
    pendulum_bracket: tuple[float, float]
    spinning_onset: float
    spinning_bracket: tuple[float, float]
    runs: int


def _brackets(x: np.ndarray, cls: np.ndarray) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """(first pendulum→other, last non-spinning→spinning) brackets on a sorted line."""
    not_pend = np.nonzero(cls != Motion.PENDULUM)[0]
    pend = None
    if not_pend.size and not_pend[0] > 0:
        pend = (x[not_pend[0] - 1], x[not_pend[0]])
    not_spin = np.nonzero(cls != Motion.SPINNING)[0]
    spin = None
    if not_spin.size and not_spin[-1] < x.size - 1:
        spin = (x[not_spin[-1]], x[not_spin[-1] + 1])
    return pend, spin


def critical_values(
    params: FormationParams,
    situation,
    options: RunOptions | None = None,
    *,
    theta0: float = 0.0,
    sign: int = -1,
    lo: float = 0.0,
    hi: float = 6.0,
    points: int = 33,
    tol: float = 1e-3,
    collapse_threshold: float = 0.95,
    progress: bool = False,
    **settings,
) -> CriticalValues:
    """Bracket and refine the pendulum limit and spinning onset (see module docstring).

    ``sign`` is the sign of ``omega0`` (±1); ``[lo, hi]`` the searched ``|omega0/Omega|``;
    ``points`` runs per bracket per round; ``tol`` the final bracket width. ``options``
    (`RunOptions`) and ``**settings``: the runs' settings, as in `ltsf_jax.sweep`.
    """
    options = run_options(options, settings)
    if sign not in (-1, 1):
        raise ValueError(f"sign must be -1 or +1, got {sign!r}")
    check_angle("theta0", theta0)
    if not (0.0 <= lo < hi and math.isfinite(hi)):
        raise ValueError(f"need 0 <= lo < hi < inf, got lo={lo!r}, hi={hi!r}")
    points = check_int("points", points, 3)
    check_positive("tol", tol)
    check_fraction("collapse_threshold", collapse_threshold)

    def classes(x):  # every round reuses one compiled chunk shape
        out = run_points(params, situation, np.full(x.size, float(theta0)), sign * x, options, progress=progress, chunk_size=points)
        return np.asarray(classify(Diagnostics(**out), collapse_threshold))

    x = np.linspace(lo, hi, int(points))
    cls = classes(x)
    runs = x.size
    pend, spin = _brackets(x, cls)
    brackets = {"pend": pend, "spin": spin}
    while any(b is not None and b[1] - b[0] > tol for b in brackets.values()):
        todo = {k: b for k, b in brackets.items() if b is not None and b[1] - b[0] > tol}
        grids = {k: np.linspace(b[0], b[1], int(points) + 2)[1:-1] for k, b in todo.items()}
        new = classes(np.concatenate(list(grids.values())))
        runs += sum(g.size for g in grids.values())
        offset = 0
        for k, g in grids.items():
            c = new[offset: offset + g.size]
            offset += g.size
            b = brackets[k]
            xs = np.concatenate([[b[0]], g, [b[1]]])
            # the bracket ends keep their known classes: refine inside them only
            if k == "pend":
                ends = np.concatenate([[Motion.PENDULUM], c, [Motion.IRREGULAR]])
                brackets[k] = _brackets(xs, ends)[0]
            else:
                ends = np.concatenate([[Motion.IRREGULAR], c, [Motion.SPINNING]])
                brackets[k] = _brackets(xs, ends)[1]
    mid = lambda b: float("nan") if b is None else 0.5 * (b[0] + b[1])
    nan2 = (float("nan"), float("nan"))
    return CriticalValues(
        situation=int(situation), theta0=float(theta0), sign=int(sign),
        pendulum_limit=mid(brackets["pend"]), pendulum_bracket=tuple(map(float, brackets["pend"])) if brackets["pend"] else nan2,
        spinning_onset=mid(brackets["spin"]), spinning_bracket=tuple(map(float, brackets["spin"])) if brackets["spin"] else nan2,
        runs=runs,
    )


# --- gradient-based search on the smooth indicators of `ltsf_jax.analyses.boundary` -----

METHODS = ("gradient", "bisection")


@dataclasses.dataclass(frozen=True)
class BoundarySearch:
    """One boundary found by `critical_omega`: the value, how, and how well.

    ``value`` is ``|omega0/Omega|``; ``residual`` the indicator ``g`` there (gradient) or
    the final bracket half-width (bisection); ``method`` what produced ``value``
    (``"gradient"``, or ``"bisection"`` with the reason of a fallback in ``note``);
    ``history`` the ``(|omega0/Omega|, g, dg/d|omega0/Omega|)`` of every indicator solve.
    """

    boundary: str
    value: float
    residual: float
    converged: bool
    method: str
    iterations: int
    bracket: tuple[float, float]
    note: str = ""
    history: tuple = ()


@dataclasses.dataclass(frozen=True)
class CriticalResult:
    """Critical spin rates at one ``theta0`` and sign of ``omega0`` (in ``|omega0/Omega|``)."""

    situation: int
    theta0: float
    sign: int
    pendulum: BoundarySearch
    spinning: BoundarySearch

    @property
    def pendulum_limit(self) -> float:
        return self.pendulum.value

    @property
    def spinning_onset(self) -> float:
        return self.spinning.value

    @property
    def converged(self) -> bool:
        return self.pendulum.converged and self.spinning.converged


def _regular_class(boundary: str) -> int:
    return int(Motion.PENDULUM) if boundary == "pendulum" else int(Motion.SPINNING)


def newton_in_bracket(f, regular: float, other: float, xtol: float, gtol: float, max_iter: int):
    """Safeguarded Newton on ``g(x)`` with ``g(regular) > 0 >= g(other)``.

    Derivatives are trusted on the regular side only (``g > 0``: smooth, taut motion), so
    every Newton step starts from the best regular point; after a step that lands where
    ``g <= 0`` comes a secant step inside the bracket, and a step that would leave the
    bracket is replaced by bisection. Returns ``(x, g, iterations, converged, history)``;
    converged means ``|g(x)| < gtol`` or a bracket narrower than ``xtol``.
    """
    history = []
    lo, hi = regular, other
    g_lo, dg_lo = f(lo)
    g_hi = math.nan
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
        if math.isfinite(g) and abs(g) < gtol:
            return x, g, it, True, tuple(history)
        if math.isfinite(g) and g > 0:
            lo, g_lo, dg_lo, missed = x, g, dg, False
        else:
            hi, g_hi, missed = x, g, True
        if abs(hi - lo) < xtol:
            return lo, g_lo, it, True, tuple(history)
    return lo, g_lo, max_iter, False, tuple(history)




def critical_omega(
    params: FormationParams,
    situation,
    options: RunOptions | None = None,
    *,
    theta0: float = 0.0,
    sign: int = -1,
    method: str = "gradient",
    lo: float = 0.0,
    hi: float = 6.0,
    tol: float = 1e-3,
    coarse_tol: float = 0.05,
    points: int = 9,
    xtol: float = 1e-7,
    gtol: float = 1e-9,
    max_iter: int = 30,
    indicator: IndicatorSettings | None = None,
    collapse_threshold: float = 0.95,
    check_width: float = 0.01,
    **settings,
) -> CriticalResult:
    """Critical ``|omega0/Omega|`` (pendulum limit, spinning onset) by gradient or bisection.

    ``options`` (`RunOptions`) and ``**settings``: the runs' settings (mother, control,
    tolerances, solver of the class runs, horizon), as in `ltsf_jax.sweep`; both methods
    start pre-stretched (the unstretched start is not differentiable,
    `ltsf_jax.analyses.boundary`), whatever ``prestretch`` says.

    ``method="bisection"`` refines the class change on grids of ``points`` runs to width
    ``tol`` (`critical_values`). ``method="gradient"`` takes the class bracket of width
    ``coarse_tol``, widens it until the smooth indicator (the taut boundary) changes sign
    across it, and runs a safeguarded Newton iteration with exact derivatives
    (``jax.jvp`` through ``diffrax.diffeqsolve`` in forward mode) to ``|g| < gtol`` (units
    of the indicator) or a bracket narrower than ``xtol``. It reports ``converged`` when
    Newton converged and the classes change within ``check_width`` of the root: regular
    at ``value ∓ check_width`` towards the regular side, not regular at the mirror point,
    and the class bisection (run for the check) within ``check_width``. Otherwise it
    returns the bisection value with ``method="bisection"`` and the reason in ``note``: in
    a fragmented (chaotic) zone the taut boundary and the class change part.

    ``indicator``: `ltsf_jax.analyses.boundary.IndicatorSettings` (samples, temperature;
    tolerances default to a tenth of the runs').
    """
    options = run_options(options, settings).replace(prestretch=True)
    check_choice("method", method, METHODS)
    indicator = (indicator or IndicatorSettings()).for_run(options)
    kw = dict(theta0=theta0, sign=sign, lo=lo, hi=hi, collapse_threshold=collapse_threshold)
    fine_cache = []

    def bisection(b: str, note: str = "", history=()) -> BoundarySearch:
        if not fine_cache:
            fine_cache.append(critical_values(params, situation, options, tol=tol, points=points, **kw))
        fine = fine_cache[0]
        br = fine.pendulum_bracket if b == "pendulum" else fine.spinning_bracket
        return BoundarySearch(b, float(np.mean(br)), 0.5 * (br[1] - br[0]), bool(np.all(np.isfinite(br))), "bisection", fine.runs, br, note, history)

    if method == "bisection":
        return CriticalResult(int(situation), float(theta0), int(sign), bisection("pendulum"), bisection("spinning"))
    coarse = critical_values(params, situation, options, tol=coarse_tol, points=points, **kw)
    brackets = {"pendulum": coarse.pendulum_bracket, "spinning": coarse.spinning_bracket}
    if not any(np.all(np.isfinite(b)) for b in brackets.values()):
        raise ValueError(f"no class change for |omega0/Omega| in [lo, hi] = [{lo}, {hi}] at theta0 = {theta0}, sign {sign:+d}: nothing to bracket")
    model = options.model_for(params.rho, params.kappa, situation)
    tau1 = jnp.asarray(options.tau1)
    out = {}
    for b in ("pendulum", "spinning"):
        bracket = brackets[b]
        if not np.all(np.isfinite(bracket)):
            out[b] = bisection(b, "no class change in the searched range")
            continue

        def f(x, b=b):
            g, dg = indicator_jvp(model, theta0, sign * x, jnp.array([1.0, 0.0, 0.0]), b, tau1, indicator)
            return float(g), float(dg) * sign

        # regular side: small |omega| for the pendulum limit, large for the spinning onset
        width = max(bracket[1] - bracket[0], tol)
        regular, other = (bracket[0], bracket[1]) if b == "pendulum" else (bracket[1], bracket[0])
        step = -width if b == "pendulum" else width
        g_reg = f(regular)[0]
        for _ in range(6):  # the soft minimum may turn negative just before the class changes
            if g_reg > 0 or not (lo <= regular + step <= hi):
                break
            other, regular = regular, regular + step
            step *= 2.0
            g_reg = f(regular)[0]
        if not g_reg > 0:
            out[b] = bisection(b, "fallback to bisection: the indicator has no positive (regular) side near the class bracket")
            continue
        x, g, its, ok, hist = newton_in_bracket(f, regular, other, xtol, gtol, max_iter)
        # The taut boundary counts as the critical value only if the classes change within
        # check_width of it: locally (regular at x -/+ check_width, not regular at the mirror
        # point), and the class bisection's change (the first/last one on its grids) too.
        inward = -check_width if b == "pendulum" else check_width
        cls = _classes_at(params, situation, options, theta0, sign, np.array([x + inward, x - inward]), collapse_threshold, points)
        regular_inside = int(cls[0]) == _regular_class(b)
        changed_outside = int(cls[1]) != _regular_class(b)
        fine = bisection(b)
        if ok and regular_inside and changed_outside and fine.converged and abs(x - fine.value) <= check_width:
            out[b] = BoundarySearch(b, x, g, True, "gradient", its, (min(regular, other), max(regular, other)), history=hist)
            continue
        if not ok:
            why = "Newton did not converge"
        elif not (regular_inside and changed_outside):
            why = (f"the taut boundary {x:.4f} is not within {check_width:g} of the class change "
                   f"(classes {Motion(int(cls[0])).label} / {Motion(int(cls[1])).label} at {x + inward:.4f} / {x - inward:.4f})")
        else:
            why = (f"the taut boundary {x:.4f} is {abs(x - fine.value):.4f} from the class bisection's change "
                   f"{fine.value:.4f} (more than {check_width:g}: fragmented classes)")
        out[b] = dataclasses.replace(fine, note=f"fallback to bisection: {why}", history=hist)
    return CriticalResult(int(situation), float(theta0), int(sign), out["pendulum"], out["spinning"])


def _classes_at(params, situation, options, theta0, sign, x, collapse_threshold, points):
    xs = np.resize(x, max(int(points), x.size))  # pad to the compiled chunk shape of the bracket search
    res = run_points(params, situation, np.full(xs.size, float(theta0)), sign * xs, options, progress=False, chunk_size=int(points))
    return np.asarray(classify(Diagnostics(**res), collapse_threshold))[: x.size]
