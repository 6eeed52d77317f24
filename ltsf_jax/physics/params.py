"""Physical parameters of the formation (docs/model.md §1) and their dimensionless groups (§2).

Symbols
-------
==================  ===========================================  ============
name                meaning                                      unit
==================  ===========================================  ============
``mass_kg``         mass ``m`` of each of S0, S1, S2, or         kg
                    ``(m0, m1, m2)``, one per body (§9.2)
``rest_length_m``   unstrained tether length ``L0``, or          m
                    ``(L1, L2)``, one per tether S0-S1, S0-S2
``axial_stiffness_N``  tether axial stiffness ``EA``, or          N
                    ``(EA1, EA2)``, one per tether
``orbit_rate_rad_s``   orbital rate ``Omega``                     rad/s
``mu_m3_s2``        gravitational parameter ``mu``               m^3/s^2
``eccentricity``    eccentricity ``e`` of the orbit of O (§9)    --
``orbit_radius_m``  ``r_O = (mu/Omega^2)^(1/3)``                 m
``altitude_m``      ``r_O - R_E`` (equatorial radius)            m
``drag_area_m2``    each body's area facing the flow (§13.2)     m^2
``drag_coefficient``  each body's drag coefficient ``C_D``       --
``j2``              the Earth's oblateness acts (§13.1)          --
``inclination_rad``  O's orbit's inclination (§13.3)             rad
``argument_of_latitude_rad``  O's start from the ascending node  rad
``atmosphere``      the density model of the drag (§13.2)        --
==================  ===========================================  ============

J2 and drag (docs/model.md §13) are off by default (``j2=False``, ``drag_area_m2=0``): the run
is then the paper's, computed as it always was. With either on, O's orbit is integrated with
the formation and starts circular (``eccentricity`` must be 0) at ``altitude_m``: the altitude
follows from ``orbit_rate_rad_s`` (``r_O = (mu/Omega^2)^(1/3)``), or give it with
`FormationParams.at_altitude`.

On an eccentric orbit (``e > 0``, docs/model.md §9) ``Omega`` is the mean motion ``n``
and ``orbit_radius_m`` the semi-major axis ``a``; the period ``2 pi/Omega`` is the same.

Internally the model works in the *L0 unit*: lengths over ``L0``, time
``tau = Omega t``. Its two numbers are ``rho = r_O/L0`` (orbit radius in tether
lengths) and ``kappa = EA/(m Omega^2 L0)`` (tether stiffness over the orbital
scale; ``sqrt(kappa)`` is the tether frequency in units of ``Omega``).

An asymmetric formation (docs/model.md §9.2) takes tether S0-S1 and body S1 as the
reference: ``L0 = L1``, ``kappa = EA1/(m1 Omega^2 L1)``, and four ratios
(`FormationParams.ratios`): ``m0/m1``, ``m2/m1``, ``L2/L1``, ``EA2/EA1``, all 1 for the
paper's formation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, cast

import equinox as eqx
import numpy as np

from ..core.display import fields_repr
from ..core.validation import (
    EARTH_MU_M3_S2,
    EARTH_RADIUS_M,
    MAX_TETHER_FREQUENCY,
    MAX_TETHER_OVER_ORBIT,
    check_eccentricity,
    check_finite,
    check_formation,
    check_non_negative,
    check_per_entry,
    check_positive,
)
from . import paper
from .atmosphere import MIN_DRAG_ALTITUDE_M, ExponentialAtmosphere, Msis

PER_ENTRY = {
    "mass_kg": (3, "body S0, S1, S2"),
    "rest_length_m": (2, "tether S0-S1, S0-S2"),
    "axial_stiffness_N": (2, "tether S0-S1, S0-S2"),
    "tether_mass_kg": (2, "tether S0-S1, S0-S2"),
    "drag_area_m2": (3, "body S0, S1, S2"),
    "drag_coefficient": (3, "body S0, S1, S2"),
}
"""The fields that take one value per body or per tether: (count, what each entry is)."""
MAY_BE_ZERO = ("tether_mass_kg", "drag_area_m2", "drag_coefficient")
"""The `PER_ENTRY` fields that may be 0 (each entry finite and ``>= 0``)."""
ENVIRONMENT = (
    "drag_area_m2",
    "drag_coefficient",
    "j2",
    "inclination_rad",
    "argument_of_latitude_rad",
    "atmosphere",
)
"""The fields of the environment (docs/model.md §13)."""
RATIOS = ("m0_over_m1", "m2_over_m1", "L2_over_L1", "EA2_over_EA1")
"""The dimensionless ratios of an asymmetric formation (docs/model.md §9.2), in this order."""


def per_entry(name: str) -> Callable[[Any], Any]:
    """The converter of a `PER_ENTRY` field: one number, or one per body or tether; entries
    that are all equal are kept as one number (the paper's formation, computed as it always is)."""
    count, what = PER_ENTRY[name]

    def convert(value):
        check = check_non_negative if name in MAY_BE_ZERO else None  # a massless tether, no drag: 0
        checked = check_per_entry(name, value, count, what, check)
        return checked[0] if isinstance(checked, tuple) and len(set(checked)) == 1 else checked

    return convert


def one_value(value: float | tuple[float, ...], name: str) -> float:
    """A `PER_ENTRY` field as its one number, where the caller needs equal bodies and tethers;
    a ``ValueError`` naming the field for one value per body or tether."""
    if isinstance(value, tuple):
        raise ValueError(
            f"{name} must be one number here (equal bodies and tethers), got one per entry: {value!r}"
        )
    return value


class FormationParams(eqx.Module):
    """SI parameters of the linear tethered formation; defaults are the paper's values.

    Every field but ``eccentricity`` and ``tether_mass_kg`` must be finite and strictly
    positive, ``eccentricity`` in ``[0, 0.9)`` (docs/model.md §9), ``tether_mass_kg`` (one
    number or one per tether; default 0, massless) finite and ``>= 0`` (§10: a tether with
    mass runs as a bead chain, ``RunOptions(beads=...)``); a ``ValueError`` naming the field
    (and the entry) is raised otherwise. ``mass_kg`` takes one number (every body) or ``(m0, m1, m2)``;
    ``rest_length_m`` and ``axial_stiffness_N`` one number or one per tether
    ``(S0-S1, S0-S2)`` (docs/model.md §9.2). Fields are Python floats; the model of a run
    (`ltsf_jax.physics.dynamics.Model`) carries its numbers as arrays, so one compiled solve
    serves every parameter set, and derivatives with respect to them exist (see
    `ltsf_jax.analyses.sensitivity`).
    """

    mass_kg: float | tuple[float, float, float] = eqx.field(
        default=paper.MASS_KG, converter=per_entry("mass_kg")
    )
    rest_length_m: float | tuple[float, float] = eqx.field(
        default=paper.REST_LENGTH_M, converter=per_entry("rest_length_m")
    )
    axial_stiffness_N: float | tuple[float, float] = eqx.field(
        default=paper.AXIAL_STIFFNESS_N, converter=per_entry("axial_stiffness_N")
    )
    orbit_rate_rad_s: float = paper.ORBIT_RATE_RAD_S
    mu_m3_s2: float = paper.MU_M3_S2
    eccentricity: float = 0.0
    tether_mass_kg: float | tuple[float, float] = eqx.field(
        default=0.0, converter=per_entry("tether_mass_kg")
    )
    drag_area_m2: float | tuple[float, float, float] = eqx.field(
        default=0.0, converter=per_entry("drag_area_m2")
    )
    drag_coefficient: float | tuple[float, float, float] = eqx.field(
        default=2.2, converter=per_entry("drag_coefficient")
    )
    j2: bool = False
    inclination_rad: float = 0.0
    argument_of_latitude_rad: float = 0.0
    atmosphere: ExponentialAtmosphere | Msis = eqx.field(default_factory=ExponentialAtmosphere)

    def __check_init__(self):
        for f in dataclasses.fields(self):
            if f.name != "eccentricity" and f.name not in PER_ENTRY and f.name not in ENVIRONMENT:
                check_positive(f.name, getattr(self, f.name))
        check_eccentricity(self.eccentricity)
        check_environment(self)
        check_formation(
            self.masses_kg,
            self.rest_lengths_m,
            self.axial_stiffnesses_N,
            self.orbit_rate_rad_s,
            self.mu_m3_s2,
            self.eccentricity,
        )

    __repr__ = fields_repr

    # --- one value per body and per tether (docs/model.md §9.2) --------------------------
    @property
    def masses_kg(self) -> tuple[float, float, float]:
        """``(m0, m1, m2)``, kg."""
        m = self.mass_kg
        return m if isinstance(m, tuple) else (m, m, m)

    @property
    def rest_lengths_m(self) -> tuple[float, float]:
        """``(L1, L2)`` of the tethers S0-S1, S0-S2, m."""
        L = self.rest_length_m
        return L if isinstance(L, tuple) else (L, L)

    @property
    def axial_stiffnesses_N(self) -> tuple[float, float]:
        """``(EA1, EA2)``, N."""
        EA = self.axial_stiffness_N
        return EA if isinstance(EA, tuple) else (EA, EA)

    @property
    def tether_masses(self) -> tuple[float, float] | None:
        """``(M1/m1, M2/m1)``: each tether's mass over S1's (docs/model.md §10), or ``None`` for
        massless tethers (the default)."""
        M = self.tether_mass_kg if isinstance(self.tether_mass_kg, tuple) else (self.tether_mass_kg,) * 2
        return None if M == (0.0, 0.0) else (M[0] / self.masses_kg[1], M[1] / self.masses_kg[1])

    @property
    def ratios(self) -> tuple[float, float, float, float] | None:
        """``(m0/m1, m2/m1, L2/L1, EA2/EA1)`` (`RATIOS`), or ``None`` when every body and
        every tether is the same (the paper's formation, computed as it always was)."""
        (m0, m1, m2), (L1, L2), (E1, E2) = self.masses_kg, self.rest_lengths_m, self.axial_stiffnesses_N
        if m0 == m1 == m2 and L1 == L2 and E1 == E2:
            return None
        return (m0 / m1, m2 / m1, L2 / L1, E2 / E1)

    @property
    def drag_areas_m2(self) -> tuple[float, float, float]:
        """``(A0, A1, A2)``, m^2."""
        A = self.drag_area_m2
        return A if isinstance(A, tuple) else (A, A, A)

    @property
    def drag_coefficients(self) -> tuple[float, float, float]:
        """``(C_D0, C_D1, C_D2)``."""
        C = self.drag_coefficient
        return C if isinstance(C, tuple) else (C, C, C)

    @property
    def drag(self) -> bool:
        """Drag acts on some body (an area and a coefficient above 0)."""
        return any(a * c > 0.0 for a, c in zip(self.drag_areas_m2, self.drag_coefficients))

    @property
    def perturbed(self) -> bool:
        """J2 or drag acts (docs/model.md §13): O's orbit is integrated with the formation."""
        return bool(self.j2) or self.drag

    @classmethod
    def at_altitude(cls, altitude_m: float, **fields) -> FormationParams:
        """The formation with O at ``altitude_m`` above the equatorial radius, m: its
        ``orbit_rate_rad_s = sqrt(mu/(R_E + h)^3)``; ``fields``: any other field."""
        h = check_positive("altitude_m", altitude_m)
        mu = fields.get("mu_m3_s2", paper.MU_M3_S2)
        return cls(orbit_rate_rad_s=math.sqrt(mu / (EARTH_RADIUS_M + h) ** 3), **fields)

    # --- derived SI quantities -------------------------------------------------------
    @property
    def orbit_radius_m(self) -> float:
        """Circular-orbit radius ``r_O = (mu/Omega^2)^(1/3)`` (docs/model.md §1), m; the
        semi-major axis ``a`` on an eccentric orbit (§9)."""
        return (self.mu_m3_s2 / self.orbit_rate_rad_s**2) ** (1.0 / 3.0)

    @property
    def altitude_m(self) -> float:
        """O's altitude above the equatorial radius ``r_O - R_E``, m (the mean on an eccentric orbit)."""
        return self.orbit_radius_m - EARTH_RADIUS_M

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
        """Radial tether frequency ``sqrt(EA/(m L0))`` with the mother held, rad/s (tether
        S0-S1 with body S1)."""
        return math.sqrt(self.axial_stiffnesses_N[0] / (self.masses_kg[1] * self.rest_lengths_m[0]))

    @property
    def force_scale_N(self) -> float:
        """Force unit ``m Omega^2 l_r`` of the dimensionless force ``F_bar`` (docs/model.md §2), N
        (``m = m1``)."""
        return self.masses_kg[1] * self.orbit_rate_rad_s**2 * self.reference_length_m

    # --- dimensionless groups of docs/model.md §2 ----------------------------------------------
    @property
    def r_bar(self) -> float:
        """``r_bar = r_O / l_r`` (P12); 1 for a circular orbit."""
        return self.orbit_radius_m / self.reference_length_m

    @property
    def K_bar(self) -> float:
        """``K_bar = EA / (m Omega^2 l_r)`` (P13), about 12.1 for the paper (``EA1``, ``m1``)."""
        return self.axial_stiffnesses_N[0] / self.force_scale_N

    @property
    def L0_bar(self) -> float:
        """``L0_bar = L0 / l_r`` (P13), about 1.44e-3 for the paper (``L0 = L1``)."""
        return self.rest_lengths_m[0] / self.reference_length_m

    @property
    def groups(self) -> DimensionlessGroups:
        """The dimensionless groups of this parameter set."""
        ratios = dict(zip(RATIOS, self.ratios or (1.0,) * 4))
        return DimensionlessGroups(
            r_bar=self.r_bar, K_bar=self.K_bar, L0_bar=self.L0_bar, eccentricity=self.eccentricity, **ratios
        )

    # --- internal L0 unit ---------------------------------------------------------------
    @property
    def rho(self) -> float:
        """``rho = r_O / L0``: orbit radius in tether lengths (internal unit; ``L0 = L1``)."""
        return self.orbit_radius_m / self.rest_lengths_m[0]

    @property
    def kappa(self) -> float:
        """``kappa = EA / (m Omega^2 L0)``: stiffness in the internal L0 unit (``EA1``, ``m1``, ``L1``)."""
        return self.axial_stiffnesses_N[0] / (
            self.masses_kg[1] * self.orbit_rate_rad_s**2 * self.rest_lengths_m[0]
        )

    @property
    def length_unit_m(self) -> float:
        """Internal length unit (``L0``; ``L1`` of an asymmetric formation), m."""
        return self.rest_lengths_m[0]


def check_environment(p: FormationParams) -> None:
    """Refuse an environment (docs/model.md §13) the model does not describe, naming the field."""
    if not isinstance(p.j2, (bool, np.bool_)):
        raise ValueError(f"j2 must be True or False, got {p.j2!r}")
    i = check_finite("inclination_rad", p.inclination_rad)
    if not 0.0 <= i <= math.pi:
        raise ValueError(f"inclination_rad must be in [0, pi] (allowed range [0, 3.1416]), got {i!r}")
    check_finite("argument_of_latitude_rad", p.argument_of_latitude_rad)
    if not isinstance(p.atmosphere, (ExponentialAtmosphere, Msis)):
        raise ValueError(
            f"atmosphere must be ExponentialAtmosphere() or Msis(...), got {type(p.atmosphere).__name__}"
        )
    if not p.perturbed:
        return
    if p.mu_m3_s2 != EARTH_MU_M3_S2:
        raise ValueError(
            f"J2 and drag are the Earth's: mu_m3_s2 must be the Earth's {EARTH_MU_M3_S2:g}, "
            f"got {p.mu_m3_s2!r}"
        )
    if p.eccentricity != 0.0:
        raise ValueError(
            f"under J2 or drag O starts on a circular orbit: eccentricity must be 0, got {p.eccentricity!r}"
        )
    lowest = p.altitude_m - max(p.rest_lengths_m)
    if p.drag and lowest < MIN_DRAG_ALTITUDE_M:
        raise ValueError(
            f"altitude_m = {p.altitude_m:.6g} m puts the lowest body {lowest / 1e3:.4g} km up; under drag "
            f"every body must fly at least {MIN_DRAG_ALTITUDE_M / 1e3:g} km up (altitude_m >= "
            f"{MIN_DRAG_ALTITUDE_M + max(p.rest_lengths_m):.6g} m)"
        )


class DimensionlessGroups(eqx.Module):
    """The groups of docs/model.md §2 that fix the dimensionless dynamics (P12–P14).

    ``r_bar = r_O/l_r``, ``K_bar = EA/(m Omega^2 l_r)``, ``L0_bar = L0/l_r``;
    ``Omega_bar = 1`` by the choice of time unit; ``eccentricity`` of the orbit (§9, in
    ``[0, 0.9)``); the asymmetric formation's ratios ``m0_over_m1``, ``m2_over_m1``,
    ``L2_over_L1``, ``EA2_over_EA1`` (§9.2, default 1: equal bodies and tethers, whose
    ``EA``, ``m``, ``L0`` are then those of S1 and its tether). Two systems with equal
    groups have equal dimensionless trajectories (dynamic similarity, docs/model.md §8).
    """

    r_bar: float = 1.0
    K_bar: float = FormationParams().K_bar
    L0_bar: float = FormationParams().L0_bar
    eccentricity: float = 0.0
    m0_over_m1: float = 1.0
    m2_over_m1: float = 1.0
    L2_over_L1: float = 1.0
    EA2_over_EA1: float = 1.0

    def __check_init__(self):
        for f in dataclasses.fields(self):
            if f.name != "eccentricity":
                check_positive(f.name, getattr(self, f.name))
        check_eccentricity(self.eccentricity)
        longest = self.L0_bar * max(1.0, self.L2_over_L1)
        if longest > MAX_TETHER_OVER_ORBIT * self.r_bar:
            raise ValueError(
                f"L0_bar = {self.L0_bar!r} (L2/L1 = {self.L2_over_L1!r}) makes a tether "
                f"{longest / self.r_bar:.3g} of "
                f"the orbit's radius; each must be at most {MAX_TETHER_OVER_ORBIT:g} of it"
            )
        fastest = max(self.kappa, self.kappa * self.EA2_over_EA1 / self.m2_over_m1) ** 0.5
        if not fastest <= MAX_TETHER_FREQUENCY:
            raise ValueError(
                f"K_bar, L0_bar and the ratios make a tether oscillate at {fastest:.3g} Omega (the paper's: "
                "92); "
                f"allowed up to {MAX_TETHER_FREQUENCY:g} Omega"
            )

    __repr__ = fields_repr

    @property
    def ratios(self) -> tuple[float, float, float, float] | None:
        """`FormationParams.ratios` of these groups: ``None`` when all four are 1."""
        values = cast(tuple[float, float, float, float], tuple(float(getattr(self, name)) for name in RATIOS))
        return None if values == (1.0,) * 4 else values

    @property
    def rho(self) -> float:
        """``r_O / L0 = r_bar / L0_bar``."""
        return self.r_bar / self.L0_bar

    @property
    def kappa(self) -> float:
        """``EA/(m Omega^2 L0) = K_bar / L0_bar``."""
        return self.K_bar / self.L0_bar
