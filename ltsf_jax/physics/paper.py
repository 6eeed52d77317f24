"""The paper's parameter values (docs/model.md §1), as plain numbers: the defaults of
`ltsf_jax.physics.params.FormationParams` and of the command line's formation flags.

Plain Python (the Earth's constants from `ltsf_jax.core.validation`): the ``ltsf`` command
reads them to write its ``--help`` without loading JAX.
"""

from ..core.validation import EARTH_MU_M3_S2

MASS_KG = 20e3
"""Mass ``m`` of each of S0, S1, S2, kg."""
REST_LENGTH_M = 10e3
"""Unstrained tether length ``L0``, m."""
AXIAL_STIFFNESS_N = 2e6
"""Tether axial stiffness ``EA``, N."""
ORBIT_RATE_RAD_S = 1.090e-3
"""Orbital rate ``Omega``, rad/s."""
MU_M3_S2 = EARTH_MU_M3_S2
"""Earth's gravitational parameter ``mu``, m^3/s^2."""
