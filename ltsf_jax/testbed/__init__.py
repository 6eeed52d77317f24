"""Floor 5, the ground testbed (docs/model.md §8): similarity from orbit to table, the table
plant, the rig and its virtual experiment, and studies on it.

The public names of its rooms are collected here, so ``lj.testbed.run_experiment`` and
``lj.testbed.Testbed`` read as before; ``lj.similarity`` is its module
(the PWPF modulator it drives is `ltsf_jax.control.pwpf`, ``lj.pwpf``).
"""

from . import similarity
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
    "pwpf_tracking_error",
    "run_experiment",
    "similarity",
    "simulate_testbed",
    "tune_pwpf",
]
