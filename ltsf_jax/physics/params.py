"""Physical parameters of the formation (docs/model.md §1) and their dimensionless groups (§2).

Symbols
-------
==================  ===========================================  ============
name                meaning                                      unit
==================  ===========================================  ============
``mass_kg``         mass ``m`` of each of S0, S1, S2             kg
``rest_length_m``   unstrained tether length ``L0``              m
``axial_stiffness_N``  tether axial stiffness ``EA``              N
``orbit_rate_rad_s``   orbital rate ``Omega``                     rad/s
``mu_m3_s2``        gravitational parameter ``mu``               m^3/s^2
``eccentricity``    eccentricity ``e`` of the orbit of O (§9)    --
``orbit_radius_m``  ``r_O = (mu/Omega^2)^(1/3)``                 m
==================  ===========================================  ============

On an eccentric orbit (``e > 0``, docs/model.md §9) ``Omega`` is the mean motion ``n``
and ``orbit_radius_m`` the semi-major axis ``a``; the period ``2 pi/Omega`` is the same.

Internally the model works in the *L0 unit*: lengths over ``L0``, time
``tau = Omega t``. Its two numbers are ``rho = r_O/L0`` (orbit radius in tether
lengths) and ``kappa = EA/(m Omega^2 L0)`` (tether stiffness over the orbital
scale; ``sqrt(kappa)`` is the tether frequency in units of ``Omega``).
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx

from ..core.display import fields_repr
from ..core.validation import check_eccentricity, check_positive
from . import paper


class FormationParams(eqx.Module):
    """SI parameters of the linear tethered formation; defaults are the paper's values.

    Every field but ``eccentricity`` must be finite and strictly positive, ``eccentricity``
    in ``[0, 0.9)`` (docs/model.md §9); a ``ValueError`` naming the field is raised
    otherwise. Fields are Python floats (static for ``jit``): a new parameter set
    compiles a new solve. Differentiable studies (sensitivities) pass the
    dimensionless groups as arrays instead (see `ltsf_jax.analyses.sensitivity`).
    """

    mass_kg: float = paper.MASS_KG
    rest_length_m: float = paper.REST_LENGTH_M
    axial_stiffness_N: float = paper.AXIAL_STIFFNESS_N
    orbit_rate_rad_s: float = paper.ORBIT_RATE_RAD_S
    mu_m3_s2: float = paper.MU_M3_S2
    eccentricity: float = 0.0

    def __check_init__(self):
        for f in dataclasses.fields(self):
            if f.name != "eccentricity":
                check_positive(f.name, getattr(self, f.name))
        check_eccentricity(self.eccentricity)

    __repr__ = fields_repr

    # --- derived SI quantities -------------------------------------------------------
    @property
    def orbit_radius_m(self) -> float:
        """Circular-orbit radius ``r_O = (mu/Omega^2)^(1/3)`` (docs/model.md §1), m; the
        semi-major axis ``a`` on an eccentric orbit (§9)."""
        return (self.mu_m3_s2 / self.orbit_rate_rad_s**2) ** (1.0 / 3.0)

    @property
    def reference_length_m(self) -> float:
        """Reference length ``l_r = (mu/Omega^2)^(1/3)`` of docs/model.md §2, m (equals ``r_O``)."""
        return self.orbit_radius_m

    @property
    def orbital_period_s(self) -> float:
        """One orbit ``2 pi / Omega``, s."""
        return 2.0 * math.pi / self.orbit_rate_rad_s

    @property
    def tether_frequency_rad_s(self) -> float:
        """Radial tether frequency ``sqrt(EA/(m L0))`` with the mother held, rad/s."""
        return math.sqrt(self.axial_stiffness_N / (self.mass_kg * self.rest_length_m))

    @property
    def force_scale_N(self) -> float:
        """Force unit ``m Omega^2 l_r`` of the dimensionless force ``F_bar`` (docs/model.md §2), N."""
        return self.mass_kg * self.orbit_rate_rad_s**2 * self.reference_length_m

    # --- dimensionless groups of docs/model.md §2 ----------------------------------------------
    @property
    def r_bar(self) -> float:
        """``r_bar = r_O / l_r`` (P12); 1 for a circular orbit."""
        return self.orbit_radius_m / self.reference_length_m

    @property
    def K_bar(self) -> float:
        """``K_bar = EA / (m Omega^2 l_r)`` (P13), about 12.1 for the paper."""
        return self.axial_stiffness_N / self.force_scale_N

    @property
    def L0_bar(self) -> float:
        """``L0_bar = L0 / l_r`` (P13), about 1.44e-3 for the paper."""
        return self.rest_length_m / self.reference_length_m

    @property
    def groups(self) -> "DimensionlessGroups":
        """The dimensionless groups of this parameter set."""
        return DimensionlessGroups(r_bar=self.r_bar, K_bar=self.K_bar, L0_bar=self.L0_bar, eccentricity=self.eccentricity)

    # --- internal L0 unit ---------------------------------------------------------------
    @property
    def rho(self) -> float:
        """``rho = r_O / L0``: orbit radius in tether lengths (internal unit)."""
        return self.orbit_radius_m / self.rest_length_m

    @property
    def kappa(self) -> float:
        """``kappa = EA / (m Omega^2 L0)``: stiffness in the internal L0 unit."""
        return self.axial_stiffness_N / (self.mass_kg * self.orbit_rate_rad_s**2 * self.rest_length_m)

    @property
    def length_unit_m(self) -> float:
        """Internal length unit (``L0``), m."""
        return self.rest_length_m

    @property
    def time_unit_s(self) -> float:
        """Internal time unit ``1/Omega``, s."""
        return 1.0 / self.orbit_rate_rad_s


class DimensionlessGroups(eqx.Module):
    """The groups of docs/model.md §2 that fix the dimensionless dynamics (P12–P14).

    ``r_bar = r_O/l_r``, ``K_bar = EA/(m Omega^2 l_r)``, ``L0_bar = L0/l_r``;
    ``Omega_bar = 1`` by the choice of time unit; ``eccentricity`` of the orbit (§9, in
    ``[0, 0.9)``). Two systems with equal groups have equal dimensionless trajectories
    (dynamic similarity, docs/model.md §8).
    """

    r_bar: float = 1.0
    K_bar: float = FormationParams().K_bar
    L0_bar: float = FormationParams().L0_bar
    eccentricity: float = 0.0

    def __check_init__(self):
        for f in dataclasses.fields(self):
            if f.name != "eccentricity":
                check_positive(f.name, getattr(self, f.name))
        check_eccentricity(self.eccentricity)

    __repr__ = fields_repr

    @property
    def rho(self) -> float:
        """``r_O / L0 = r_bar / L0_bar``."""
        return self.r_bar / self.L0_bar

    @property
    def kappa(self) -> float:
        """``EA/(m Omega^2 L0) = K_bar / L0_bar``."""
        return self.K_bar / self.L0_bar
