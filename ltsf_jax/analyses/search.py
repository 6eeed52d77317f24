"""`SearchOptions`: how the critical-value searches search, one validated record for all of
them (`ltsf_jax.critical_values`, `ltsf_jax.critical_omega`, `ltsf_jax.boundary_curve`,
`ltsf_jax.critical_sensitivities`; docs/model.md §7.1, §7.2).

Each search takes ``search`` (a `SearchOptions`, default ``SearchOptions()``) beside the
run's `RunOptions`, and both as keywords::

    lj.critical_values(p, 1, lj.RunOptions(orbits=4), lj.SearchOptions(sign=+1, tol=1e-4))
    lj.critical_values(p, 1, orbits=4, sign=+1, tol=1e-4)      # the same

`split_settings` sorts an entry point's keywords into the two records.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx

from ..core.display import fields_repr
from ..core.validation import check_angle, check_choice, check_fraction, check_int, check_positive
from ..solvers.record import resolve_loop
from .boundary import BOUNDARIES, IndicatorSettings

METHODS = ("gradient", "bisection")
CHECKS = ("local", "bisection")


def as_boundaries(value) -> tuple[str, ...]:
    """``"pendulum"``, ``"spinning"`` or a sequence of them, as a tuple."""
    return (value,) if isinstance(value, str) else tuple(value)


class SearchOptions(eqx.Module):
    """Settings of a critical-value search on the line ``theta0 = const``, in
    ``|omega0/Omega|``.

    **The line:** ``theta0`` (rad, inside ``(-pi/2, pi/2)``); ``sign`` of ``omega0`` (±1);
    ``boundaries``: ``"pendulum"`` (the pendulum limit), ``"spinning"`` (the spinning
    onset) or both; ``[lo, hi]``: the searched ``|omega0/Omega|``.

    **The class boundary** (`ltsf_jax.critical_values`): ``step``, the coarse scan (also
    the continuation bracket's half-width of `ltsf_jax.boundary_curve`); ``scan_step``,
    the fine scan of each fringe, which extends ``margin`` beyond the outermost change on
    each side; ``tol``, the final bracket width; ``points``, runs per bracket per
    refinement round; ``collapse_threshold`` (fraction of ``L0``) of the classes;
    ``chunk``: runs per compiled batch; ``progress``: a progress bar per batch.

    **The taut boundary** (`ltsf_jax.critical_omega`): ``method`` ``"gradient"`` (Newton
    on the smooth indicator) or ``"bisection"`` (the class boundary); Newton to
    ``|g| < gtol`` or a bracket narrower than ``xtol`` in at most ``max_iter``
    iterations; ``check`` ``"local"`` or ``"bisection"`` with ``check_width`` (how the
    root is checked against the classes); ``indicator``: the indicator solve's
    `IndicatorSettings`.
    """

    theta0: float = 0.0
    sign: int = -1
    boundaries: tuple[str, ...] = eqx.field(default=BOUNDARIES, converter=as_boundaries)
    lo: float = 0.0
    hi: float = 6.0
    step: float = 0.05
    scan_step: float = 0.005
    margin: float = 0.25
    tol: float = 1e-3
    points: int = 31
    collapse_threshold: float = 0.95
    chunk: int = 64
    progress: bool = False
    method: str = "gradient"
    check: str = "local"
    check_width: float = 0.02
    xtol: float = 1e-7
    gtol: float = 1e-9
    max_iter: int = 30
    indicator: IndicatorSettings = IndicatorSettings()

    def __check_init__(self):
        if isinstance(self.sign, bool) or self.sign not in (-1, 1):
            raise ValueError(f"sign must be -1 or +1, got {self.sign!r}")
        check_angle("theta0", self.theta0)
        if not (0.0 <= self.lo < self.hi < float("inf")):
            raise ValueError(f"need 0 <= lo < hi < inf, got lo={self.lo!r}, hi={self.hi!r}")
        if not self.boundaries:
            raise ValueError(f"boundaries must name at least one of {BOUNDARIES}")
        for b in self.boundaries:
            check_choice("boundaries", b, BOUNDARIES)
        for name in ("step", "scan_step", "margin", "tol", "check_width", "xtol", "gtol"):
            check_positive(name, getattr(self, name))
        for name in ("points", "chunk", "max_iter"):
            check_int(name, getattr(self, name))
        check_fraction("collapse_threshold", self.collapse_threshold)
        check_choice("method", self.method, METHODS)
        check_choice("check", self.check, CHECKS)
        if not isinstance(self.indicator, IndicatorSettings):
            raise ValueError(f"indicator must be an IndicatorSettings, got {type(self.indicator).__name__}")

    __repr__ = fields_repr

    def replace(self, **changes) -> SearchOptions:
        """A copy with ``changes`` (field names of `SearchOptions`) applied and validated."""
        return dataclasses.replace(self, **changes) if changes else self


SEARCH_FIELDS = frozenset(f.name for f in dataclasses.fields(SearchOptions))


def split_settings(search: SearchOptions | None, settings: dict) -> tuple[SearchOptions, dict]:
    """``(search options, run settings)``: ``search`` (default ``SearchOptions()``) with the
    keywords among ``settings`` that are its fields, and the rest (`RunOptions` fields, which
    the run's resolution validates)."""
    if search is None:
        search = SearchOptions()
    elif not isinstance(search, SearchOptions):
        raise ValueError(f"search must be a SearchOptions, got {type(search).__name__}")
    mine = {k: v for k, v in settings.items() if k in SEARCH_FIELDS}
    if mine.get("indicator", True) is None:  # None: the default settings
        mine["indicator"] = IndicatorSettings()
    return search.replace(**mine), {k: v for k, v in settings.items() if k not in SEARCH_FIELDS}


def search_record(
    params, situation, options, run: dict, search: SearchOptions, prestretch: bool | None = None
):
    """The `RunRecord` of a search's runs (`ltsf_jax.solvers.record.resolve_loop`): classified at
    the search's collapse threshold, and, since a search reads nothing but classes, with
    ``early_exit`` on unless the run settings say otherwise. ``prestretch``: a start the search
    forces (``None``: the run settings')."""
    return resolve_loop(
        params,
        situation,
        options,
        run,
        force=None if prestretch is None else dict(prestretch=prestretch),
        collapse_threshold=search.collapse_threshold,
        class_only=True,
    )
