"""Floor 4, the ground testbed (docs/model.md §8): similarity from orbit to table, the PWPF
modulator, the table plant, the rig and its virtual experiment, and studies on it.

The public names of its rooms are collected here, so ``lj.testbed.run_experiment`` and
``lj.testbed.Testbed`` read as before; ``lj.similarity`` and ``lj.pwpf`` are its modules.
"""

from . import pwpf, similarity
from .experiment import classify_record, classify_trajectory, run_experiment
from .plant import equivalent_force_N, initial_table_state, simulate_testbed
from .rig import SAMPLING, THRUSTERS, ExperimentRecord, Testbed
from .studies import deviation_budget, pwpf_tracking_error, tune_pwpf

__all__ = [
    "ExperimentRecord",
    "SAMPLING",
    "THRUSTERS",
    "Testbed",
    "classify_record",
    "classify_trajectory",
    "deviation_budget",
    "equivalent_force_N",
    "initial_table_state",
    "pwpf",
    "pwpf_tracking_error",
    "run_experiment",
    "similarity",
    "simulate_testbed",
    "tune_pwpf",
]
