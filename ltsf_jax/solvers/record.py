"""The resolved run record: what an entry point makes of `RunOptions` and its keywords, once.

Every public entry point that runs the model turns ``options`` (a `RunOptions`, default
``RunOptions()``) and its keyword settings into one frozen `RunRecord`, right at its top,
with `resolve_loop` (the batched loop: `ltsf_jax.sweep`, `ltsf_jax.diagnose`, the
critical values, the stores) or `resolve_diffrax` (`ltsf_jax.simulate`, the Poincaré,
periodic-orbit, chaos and stroboscopic analyses). The record holds

- ``options``: the `RunOptions` with every field the entry point leaves ``None``
  resolved (mother, model, solver, tolerances, step budget);
- ``model``: the `ltsf_jax.physics.dynamics.Model` the runs integrate;
- ``loop`` (`LoopSettings`, the batched loop) or ``solve`` (`SolveConfig`, diffrax);

and everything below the entry point takes the record, never the options again. Results
carry it: a sweep's dataset attributes are written from it
(`ltsf_jax.analyses.schema.attributes`), a `Trajectory` keeps its resolved options.

The step budgets it resolves come from `ltsf_jax.solvers.budget`.
"""

from __future__ import annotations

import math
from typing import TypeVar

import diffrax
import equinox as eqx
import jax
import numpy as np

from ..core.validation import check_choice, require_float64
from ..physics.dynamics import Model
from ..physics.initial import Start
from ..physics.orbit import PERTURBED_NOT_AUTONOMOUS
from ..physics.params import DimensionlessGroups, FormationParams
from ..physics.situations import Situation, get_situation
from ..physics.tension_law import TensionLaw
from .assembly import run_model, tilted
from .budget import (
    SPLITTING_STEPS_PER_ORBIT,
    chain_steps_per_orbit,
    check_chain_step,
    default_max_steps,
    stiffness_factor,
)
from .layouts import StateLayout, layout_for
from .options import ADAPTIVE_SOLVERS, DTYPES, SOLVERS, SPLITTING_SOLVERS, RunOptions
from .solve import SolveConfig

LOOP_DEFAULTS = dict(solver="tsit5", rtol=1e-8, atol=1e-9)
"""The batched loop's defaults for the `RunOptions` fields left ``None`` (float64)."""
FLOAT32_DEFAULTS = dict(solver="tsit5", rtol=1e-6, atol=1e-7)
"""The same with ``dtype="float32"``: the tightest tolerances float32's rounding leaves
the step control (`benchmarks/README.md`, "Single precision")."""
FLOAT32_MIN_RTOL = 1e-6
T = TypeVar("T")


def resolved_field(value: T | None, name: str) -> T:
    """``value``, a settings field that has been resolved (a `RunOptions` field of a
    `RunRecord`, say; ``name`` for the error): a ``ValueError`` if it is still ``None``."""
    if value is None:
        raise ValueError(f"the setting {name} is not resolved (None): resolve the settings first")
    return value


# ----------------------------------------------------------------------------------------
# the batched loop's settings
# ----------------------------------------------------------------------------------------
class LoopSettings(eqx.Module):
    """Static settings of the diagnostic loop (`ltsf_jax.solvers.loop`; tolerances on the
    L0-unit state).

    ``reduce_held``: with the mother held and the ideal constraint, integrate S1 and S2 as
    two independent 4-state problems (exact, about 2x cheaper) instead of 18 states.
    ``reduce_plane``: otherwise, where the motion stays in the situation's plane exactly
    (situation 1, or the ideal constraint), integrate the 12 in-plane components.
    ``solver``: an adaptive pair (``"tsit5"``, ``"dopri5"``, ``"dopri8"``: ``rtol``,
    ``atol`` set its steps) or a fixed-step splitting (``"blanes_moan4"``), which takes
    ``steps_per_orbit`` steps per ``2 pi`` of ``tau`` (the horizon's count rounded up; it
    needs ``control`` "ideal" or "none": its kicks must not depend on the velocities).
    ``lanes``: concurrent lanes of a batched run (`ltsf_jax.solvers.loop.run_queue`); it
    sets the speed, not the arithmetic of a run. Default ``None``:
    `ltsf_jax.solvers.loop.default_lanes`.
    ``dtype``: the state's arithmetic, ``"float64"`` or ``"float32"``; the time, the step
    count's arithmetic and the angle's unwrapping accumulate in float64 either way.
    ``early_exit``: ``None`` (every run to its horizon) or the collapse threshold (fraction
    of ``L0``) with which a run ends as soon as its class is decided (`RunOptions.early_exit`).
    """

    rtol: float = eqx.field(static=True, default=1e-8)
    atol: float = eqx.field(static=True, default=1e-9)
    max_steps: int = eqx.field(static=True, default=167936)
    solver: str = eqx.field(static=True, default="tsit5")
    steps_per_orbit: int = eqx.field(static=True, default=1024)
    reduce_held: bool = eqx.field(static=True, default=True)
    reduce_plane: bool = eqx.field(static=True, default=True)
    lanes: int | None = eqx.field(static=True, default=None)
    dtype: str = eqx.field(static=True, default="float64")
    early_exit: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        check_choice("solver", self.solver, SOLVERS)
        if self.lanes is not None and self.lanes < 1:
            raise ValueError(f"lanes must be None or an integer >= 1, got {self.lanes!r}")
        check_choice("dtype", self.dtype, DTYPES)

    @property
    def fixed_step(self) -> bool:
        """The solver is a fixed-step splitting."""
        return self.solver in SPLITTING_SOLVERS

    def layout(self, model: Model, stacked: bool) -> StateLayout:
        """The state layout of `ltsf_jax.solvers.layouts.layout_for` for ``model``."""
        return layout_for(
            model, reduce_held=self.reduce_held, reduce_plane=self.reduce_plane, stacked=stacked
        )


def check_solver(model: Model, settings: LoopSettings) -> None:
    """Refuse a splitting solver where the acceleration depends on velocities beyond a
    constant Coriolis term: the PD control, and the varying frame of an eccentric orbit;
    refuse float32 where it is not measured (an eccentric orbit) or cannot hold the
    tolerances (an adaptive solver's rtol below `FLOAT32_MIN_RTOL`); a reel takes an adaptive
    solver in float64 (its lengths read the time)."""
    if settings.dtype == "float32" and model.eccentric:
        raise ValueError(
            "dtype 'float32' is measured on circular orbits only; an eccentric orbit's frame needs the "
            "time in the vector field to float64 accuracy: use dtype='float64'"
        )
    if settings.dtype == "float32" and not settings.fixed_step and settings.rtol < FLOAT32_MIN_RTOL:
        raise ValueError(
            f"rtol must be >= {FLOAT32_MIN_RTOL:g} with dtype 'float32' (float32 resolves 1.2e-7 of a "
            f"state), got {settings.rtol:g}"
        )
    if settings.fixed_step and model.eccentric:
        raise ValueError(
            f"solver {settings.solver!r} needs a circular orbit: its exact Coriolis flights assume the "
            "frame's constant rate, which varies on an eccentric orbit (docs/model.md §9); "
            f"use an adaptive solver, one of {tuple(ADAPTIVE_SOLVERS)}"
        )
    if model.environment is not None and (settings.fixed_step or settings.dtype == "float32"):
        raise ValueError(
            "J2 and drag (docs/model.md §13) run in the batched loop with an adaptive solver in float64: "
            f"use solver one of {tuple(ADAPTIVE_SOLVERS)} and dtype='float64'"
        )
    if model.reel is not None and (settings.fixed_step or settings.dtype == "float32"):
        raise ValueError(
            "a reel (docs/model.md §11) runs in the batched loop with an adaptive solver in float64: use "
            f"solver one of {tuple(ADAPTIVE_SOLVERS)} and dtype='float64'"
        )
    if settings.fixed_step and velocity_kicks(model):
        raise ValueError(
            f"solver {settings.solver!r} needs control 'ideal' or 'none' in situation "
            f"{model.situation.number} (its kicks must not depend on velocities), got control 'pd'"
        )


def velocity_kicks(model: Model) -> bool:
    """The PD control acts (a situation with a suppressed axis): accelerations depend on velocities."""
    return model.control == "pd" and model.situation.suppressed_axis is not None


# ----------------------------------------------------------------------------------------
# the record
# ----------------------------------------------------------------------------------------
class RunRecord(eqx.Module):
    """The resolved settings of an entry point's runs (module docstring).

    **Fields:** ``params`` (`FormationParams`, or the `DimensionlessGroups` of
    `ltsf_jax.simulate_dimensionless`); ``situation``; ``options``: `RunOptions` with every
    field resolved; ``model``: the `Model` of the runs; ``loop``: the batched loop's
    `LoopSettings` (or ``None``); ``solve``: the diffrax path's `SolveConfig` (or ``None``).
    """

    params: FormationParams | DimensionlessGroups
    situation: Situation = eqx.field(static=True)
    options: RunOptions = eqx.field(static=True)
    model: Model
    loop: LoopSettings | None = None
    solve: SolveConfig | None = None

    @property
    def tau1(self) -> float:
        """The horizon in the internal time ``tau = Omega t``, ``2 pi orbits``."""
        return self.options.tau1

    @property
    def start(self) -> Start:
        """The runs' `ltsf_jax.physics.initial.Start` (pre-stretch, tilt)."""
        o = self.options
        return Start(bool(o.prestretch), float(o.tilt0_rad), float(o.tilt_rate0))

    @property
    def reduced(self) -> bool:
        """The runs integrate the reduced 4-state model (docs/model.md §5)."""
        return self.options.model == "reduced"


def merge_options(options: RunOptions | None, settings: dict | None = None, **defaults) -> RunOptions:
    """``options`` (default ``RunOptions()``), the keyword ``settings`` on top, then
    ``defaults`` for the fields still ``None``; refused without JAX's float64
    (`ltsf_jax.core.validation.require_float64`). The first step of `resolve_loop` and
    `resolve_diffrax`, and of an entry point that builds its own solve (the testbed's plant).
    """
    require_float64("ltsf_jax")
    if options is None:
        options = RunOptions()
    elif not isinstance(options, RunOptions):
        raise ValueError(f"options must be a RunOptions, got {type(options).__name__}")
    return options.replace(**(settings or {})).with_defaults(**defaults)


def time_varying_settings(options: RunOptions) -> list[str]:
    """The settings of ``options`` that make the field vary in time: ``"reel"`` (§11), ``"thrust"`` (§12)."""
    return [name for name in ("reel", "thrust") if getattr(options, name) is not None]


def resolve_loop(
    params,
    situation,
    options: RunOptions | None = None,
    settings: dict | None = None,
    *,
    force: dict | None = None,
    kappa=None,
    collapse_threshold: float = 0.95,
    class_only: bool = False,
) -> RunRecord:
    """The `RunRecord` of runs of the batched loop: the loop's defaults for its dtype
    (`LOOP_DEFAULTS`, `FLOAT32_DEFAULTS`), the model, and `LoopSettings` whose step budget
    (``max_steps=None``) is `default_max_steps` grown for the fastest tether over the runs'
    ``kappa`` values (default the model's own; `stiffness_factor`), or the horizon's step
    count and a margin of 2 for a splitting. ``force``: settings that override the
    caller's (a search that always starts pre-stretched). ``collapse_threshold``: the one
    the runs are classified with, where ``early_exit`` ends them; ``class_only``: the caller
    reads nothing but the class, so ``early_exit=None`` means on. Refuses what the loop
    cannot run (`check_solver`). Tethers with mass take the splitting by default where it
    applies, at `chain_steps_per_orbit` (docs/model.md §10), and float64 only.
    """
    options = merge_options(options, settings).replace(**(force or {}))
    if options.thrust is not None:
        raise ValueError(
            "thrust (docs/model.md §12) runs on the diffrax path only: simulate one start at a time"
        )
    if isinstance(options.reel, TensionLaw):
        raise ValueError(
            "a reel under a TensionLaw (docs/model.md §11.4) carries its lengths as states of the run, "
            "which the batched loop does not: simulate one start at a time, or give a ReelSchedule"
        )
    options = options.with_defaults(early_exit=bool(class_only))
    sit = get_situation(situation)
    model = run_model(params, sit, options)
    if options.beads:
        if options.dtype != "float64":
            raise ValueError(
                f"dtype {options.dtype!r} is measured for massless tethers only; tethers with mass "
                f"(beads = {options.beads}) run in float64: use dtype='float64'"
            )
        if not (model.eccentric or velocity_kicks(model)):  # where the splitting applies (`check_solver`)
            options = options.with_defaults(solver="blanes_moan4")
    options = options.with_defaults(**(FLOAT32_DEFAULTS if options.dtype == "float32" else LOOP_DEFAULTS))
    solver = options.solver
    if not isinstance(solver, str):
        raise ValueError(f"the batched loop takes its solver by name, one of {SOLVERS}; got {solver!r}")
    fixed = solver in SPLITTING_SOLVERS
    split_steps = SPLITTING_STEPS_PER_ORBIT if model.graph is None else chain_steps_per_orbit(model, kappa)
    options = options.with_defaults(steps_per_orbit=split_steps)
    if fixed and model.graph is not None:
        check_chain_step(model, int(resolved_field(options.steps_per_orbit, "steps_per_orbit")), kappa)
    if options.max_steps is None:
        budget = (
            math.ceil(options.orbits * resolved_field(options.steps_per_orbit, "steps_per_orbit")) + 2
            if fixed
            else default_max_steps(
                options.orbits, resolved_field(options.rtol, "rtol"), stiffness_factor(model, kappa)
            )
        )
        options = options.replace(max_steps=int(budget))
    options = options.replace(mother=options.mother_for(sit), model=options.model or "full")
    loop = LoopSettings(
        reduce_held=not tilted(options),  # the reduced layouts keep the plane
        reduce_plane=not tilted(options),
        rtol=float(resolved_field(options.rtol, "rtol")),
        atol=float(resolved_field(options.atol, "atol")),
        max_steps=int(resolved_field(options.max_steps, "max_steps")),
        solver=solver,
        steps_per_orbit=int(resolved_field(options.steps_per_orbit, "steps_per_orbit")),
        dtype=options.dtype,
        early_exit=float(collapse_threshold) if options.early_exit else None,
    )
    check_solver(model, loop)
    return RunRecord(params, sit, options, model, loop=loop)


def solve_config(options: RunOptions) -> SolveConfig:
    """The `SolveConfig` of resolved ``options`` (a solver name of the diffrax path, or a
    diffrax solver instance); refuses float32 and the loop's splittings."""
    if options.dtype != "float64":
        raise ValueError(
            f"dtype {options.dtype!r} is an arithmetic of the batched loop (sweep, diagnose, critical "
            "values, stores); this entry point integrates with diffrax in float64: use dtype='float64'"
        )
    name = resolved_field(options.solver, "solver")
    if isinstance(name, diffrax.AbstractSolver):
        solver = name
    elif name in SPLITTING_SOLVERS:
        raise ValueError(
            f"solver {name!r} is a fixed-step splitting of the batched loop (sweep, diagnose); "
            f"this entry point integrates with diffrax: use one of {tuple(ADAPTIVE_SOLVERS)}"
        )
    else:
        solver = ADAPTIVE_SOLVERS[name]()
    return SolveConfig(
        solver,
        float(resolved_field(options.rtol, "rtol")),
        float(resolved_field(options.atol, "atol")),
        int(resolved_field(options.max_steps, "max_steps")),
    )


def resolve_diffrax(
    params,
    situation,
    options: RunOptions | None = None,
    settings: dict | None = None,
    *,
    defaults: dict,
    force: dict | None = None,
    horizon_orbits: float | None = None,
    budget: int = 1,
    time_varying: bool = False,
    environment: bool = False,
) -> RunRecord:
    """The `RunRecord` of diffrax solves: the entry point's ``defaults`` for the fields left
    ``None``, the model, and the `SolveConfig` whose step budget (``max_steps=None``) is
    ``budget`` times `default_max_steps` of ``horizon_orbits`` (default the run's
    horizon), grown for the fastest tether. ``force``: as in `resolve_loop`. ``time_varying``:
    the entry point integrates a field that varies in time (a reel or thrust, docs/model.md §11,
    §12); the others, whose maps assume an autonomous field, refuse them. ``environment``: the
    entry point integrates O's orbit with the bodies (J2 and drag, §13); the others refuse them.
    """
    options = merge_options(options, settings).replace(**(force or {})).with_defaults(**defaults)
    if options.early_exit:
        raise ValueError(
            "early_exit ends runs of the batched loop (sweep, diagnose, critical values, stores) once their "
            "class is decided; this entry point integrates whole trajectories with diffrax: leave it unset"
        )
    if time_varying_settings(options) and not time_varying:
        raise ValueError(
            f"the field varies in time with {' and '.join(time_varying_settings(options))} (docs/model.md "
            "§11, §12), and this analysis assumes an autonomous field: use simulate"
        )
    if getattr(params, "perturbed", False) and not environment:
        raise ValueError(PERTURBED_NOT_AUTONOMOUS)
    sit = get_situation(situation)
    model = run_model(params, sit, options)
    if options.max_steps is None:
        horizon = options.orbits if horizon_orbits is None else horizon_orbits
        options = options.replace(
            max_steps=int(budget)
            * default_max_steps(horizon, resolved_field(options.rtol, "rtol"), stiffness_factor(model))
        )
    options = options.replace(mother=options.mother_for(sit))
    return RunRecord(params, sit, options, model, solve=solve_config(options))


def on_host(record: RunRecord) -> RunRecord:
    """``record`` with its model's numbers as NumPy arrays: a record that crosses to another
    process (a Ray worker) unpickles there as float64 whatever that process's JAX float64
    setting is at that moment; the batched loop puts them on its devices itself."""
    return eqx.tree_at(lambda r: r.model, record, jax.tree.map(np.asarray, record.model))
