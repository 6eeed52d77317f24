"""ltsf_jax: a differentiable, batched simulator of linear tethered satellite formations.

The model and its equations: ``docs/model.md``. float64 is the default for physics; the
package does not switch it on by itself: call ``jax.config.update("jax_enable_x64", True)``
in your script or notebook (the ``ltsf`` CLI does); the entry points refuse to run
without it.

The package is built in floors, each importing only from those below it:
``core`` (input checks) → ``physics`` (the model) → ``solvers`` (integration) →
``analyses`` (sweeps, critical values, Poincaré maps) → ``storage`` and ``testbed`` →
``interface`` (CLI, figures). The names below are the public API. They load on first
use, so that ``import ltsf_jax`` (and ``ltsf --help``) does not wait for JAX.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .core.version import __version__

_PUBLIC = {  # name -> the module (below this package) that defines it
    "IndicatorSettings": "analyses.boundary",
    "ChaosIndicators": "analyses.chaos",
    "chaos_indicators": "analyses.chaos",
    "chaos_map": "analyses.chaos",
    "Motion": "analyses.classify",
    "classify": "analyses.classify",
    "left_the_plane": "analyses.classify",
    "BoundarySearch": "analyses.critical",
    "CriticalResult": "analyses.critical",
    "critical_values": "analyses.critical",
    "critical_omega": "analyses.taut",
    "LambdaMaxCurve": "analyses.lambda_max",
    "PeriodicOrbit": "analyses.periodic",
    "Stability": "analyses.periodic",
    "lambda_max_curve": "analyses.lambda_max",
    "periodic_orbit": "analyses.periodic",
    "rigid_line_multipliers": "analyses.out_of_plane",
    "PoincareMap": "analyses.poincare",
    "poincare_jacobian": "analyses.poincare",
    "poincare_map": "analyses.poincare",
    "SectionCrossings": "analyses.section",
    "poincare_points": "analyses.section",
    "SearchOptions": "analyses.search",
    "StroboscopicMap": "analyses.stroboscopic",
    "StroboscopicOrbit": "analyses.stroboscopic",
    "stroboscopic_map": "analyses.stroboscopic",
    "stroboscopic_orbit": "analyses.stroboscopic",
    "boundary_curve": "analyses.sensitivity",
    "critical_sensitivities": "analyses.sensitivity",
    "Refinement": "analyses.adaptive",
    "sweep": "analyses.sweep",
    "reclassify": "analyses.sweep",
    "ratio_critical_values": "analyses.ratios",
    "ratio_params": "analyses.ratios",
    "ratio_sweep": "analyses.ratios",
    "Model": "physics.dynamics",
    "full_vector_field": "physics.dynamics",
    "jacobi_integral": "physics.jacobi",
    "ExponentialAtmosphere": "physics.atmosphere",
    "Msis": "physics.atmosphere",
    "make_model": "physics.dynamics",
    "reduced_vector_field": "physics.dynamics",
    "true_anomaly": "physics.orbit",
    "initial_full": "physics.initial",
    "initial_reduced": "physics.initial",
    "DimensionlessGroups": "physics.params",
    "FormationParams": "physics.params",
    "SITUATIONS": "physics.situations",
    "Situation": "physics.situations",
    "get_situation": "physics.situations",
    "Diagnostics": "solvers.diagnostics",
    "SolveStatus": "solvers.diagnostics",
    "DimensionlessTrajectory": "solvers.integrate",
    "Trajectory": "solvers.integrate",
    "simulate": "solvers.integrate",
    "simulate_dimensionless": "solvers.integrate",
    "diagnose": "solvers.loop",
    "RunOptions": "solvers.options",
    "RunRecord": "solvers.record",
    "resolve_diffrax": "solvers.record",
    "Explorer": "interface.explorer",
    "explore": "interface.explorer",
    "resolve_loop": "solvers.record",
    "RunReport": "storage.executors",
    "sweep_to_store": "storage.executors",
    "open_store": "storage.store",
    "run_experiment": "testbed.experiment",
    "Testbed": "testbed.rig",
    "TestbedParams": "testbed.similarity",
    "testbed_for": "testbed.similarity",
}
_MODULES = {  # short module names of the public API -> their module
    "plotting": "interface.plotting",
    "pwpf": "control.pwpf",
    "similarity": "testbed.similarity",
    "testbed": "testbed",
    "core": "core",
    "physics": "physics",
    "solvers": "solvers",
    "analyses": "analyses",
    "storage": "storage",
    "interface": "interface",
}
__all__ = ["__version__", *_PUBLIC, *_MODULES]


def __getattr__(name: str):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
    elif name in _MODULES:
        value = importlib.import_module(f".{_MODULES[name]}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # the next access is a plain lookup
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs
    from . import analyses, core, interface, physics, solvers, storage, testbed
    from .analyses.adaptive import Refinement
    from .analyses.boundary import IndicatorSettings
    from .analyses.chaos import ChaosIndicators, chaos_indicators, chaos_map
    from .analyses.classify import Motion, classify, left_the_plane
    from .analyses.critical import BoundarySearch, CriticalResult, critical_values
    from .analyses.lambda_max import LambdaMaxCurve, lambda_max_curve
    from .analyses.out_of_plane import rigid_line_multipliers
    from .analyses.periodic import PeriodicOrbit, Stability, periodic_orbit
    from .analyses.poincare import PoincareMap, poincare_jacobian, poincare_map
    from .analyses.ratios import ratio_critical_values, ratio_params, ratio_sweep
    from .analyses.search import SearchOptions
    from .analyses.section import SectionCrossings, poincare_points
    from .analyses.sensitivity import boundary_curve, critical_sensitivities
    from .analyses.stroboscopic import (
        StroboscopicMap,
        StroboscopicOrbit,
        stroboscopic_map,
        stroboscopic_orbit,
    )
    from .analyses.sweep import reclassify, sweep
    from .analyses.taut import critical_omega
    from .control import pwpf
    from .interface import plotting
    from .interface.explorer import Explorer, explore
    from .physics.atmosphere import ExponentialAtmosphere, Msis
    from .physics.dynamics import Model, full_vector_field, make_model, reduced_vector_field
    from .physics.initial import initial_full, initial_reduced
    from .physics.jacobi import jacobi_integral
    from .physics.orbit import true_anomaly
    from .physics.params import DimensionlessGroups, FormationParams
    from .physics.situations import SITUATIONS, Situation, get_situation
    from .solvers.diagnostics import Diagnostics, SolveStatus
    from .solvers.integrate import DimensionlessTrajectory, Trajectory, simulate, simulate_dimensionless
    from .solvers.loop import diagnose
    from .solvers.options import RunOptions
    from .solvers.record import RunRecord, resolve_diffrax, resolve_loop
    from .storage.executors import RunReport, sweep_to_store
    from .storage.store import open_store
    from .testbed import similarity
    from .testbed.experiment import run_experiment
    from .testbed.rig import Testbed
    from .testbed.similarity import TestbedParams, testbed_for
