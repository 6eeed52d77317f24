"""ltsf_jax: a differentiable, batched simulator of linear tethered satellite formations.

The model and its equations: ``docs/model.md``. float64 is the default for physics; the
package does not switch it on by itself: call ``jax.config.update("jax_enable_x64", True)``
in your script or notebook (the ``ltsf`` CLI does).

The package is built in floors, each importing only from those below it:
``core`` (input checks) → ``physics`` (the model) → ``solvers`` (integration) →
``analyses`` (sweeps, critical values, Poincaré maps) → ``storage`` and ``testbed`` →
``interface`` (CLI, figures). The names below are the public API.
"""

from .core.version import __version__
from .analyses.boundary import IndicatorSettings
from .analyses.chaos import ChaosIndicators, chaos_indicators, chaos_map
from .analyses.classify import Motion, classify
from .analyses.critical import BoundarySearch, CriticalResult, CriticalValues, critical_omega, critical_values
from .analyses.periodic import LambdaMaxCurve, PeriodicOrbit, Stability, lambda_max_curve, periodic_orbit
from .analyses.poincare import PoincareMap, SectionCrossings, poincare_jacobian, poincare_map, poincare_points
from .analyses.sensitivity import boundary_curve, critical_sensitivities
from .analyses.sweep import sweep
from .interface import plotting
from .physics.dynamics import Model, full_vector_field, jacobi_integral, make_model, reduced_vector_field
from .physics.initial import initial_full, initial_reduced
from .physics.params import DimensionlessGroups, FormationParams
from .physics.situations import SITUATIONS, Situation, get_situation
from .solvers.diagnostics import Diagnostics, SolveStatus
from .solvers.integrate import DimensionlessTrajectory, Trajectory, simulate, simulate_dimensionless
from .solvers.loop import diagnose
from .solvers.options import RunOptions
from .storage.executors import RunReport, sweep_to_store
from .storage.store import open_store
from . import testbed
from .testbed import pwpf, similarity
from .testbed.experiment import run_experiment
from .testbed.rig import Testbed
from .testbed.similarity import TestbedParams, testbed_for
