"""Dynamic similarity between the orbital formation and its air-bearing ground testbed (docs/model.md §8).

The dimensionless equations of docs/model.md §2 (P12–P14) depend only on the groups

    r_bar = r_O/l_r,   K_bar = EA/(m Omega^2 l_r),   L0_bar = L0/l_r,   F_bar = F/(m Omega^2 l_r),

with ``l_r = (mu/Omega^2)^(1/3)`` and ``tau = Omega t``. A testbed reproduces them when
every group matches and ``tau = Omega t = Omega_g t_g`` (docs/model.md §8). The testbed's free
choices are its simulator mass ``m_g``, its "orbit rate" ``Omega_g`` (the rate the
thrusters emulate) and its tether length ``L_g0``; everything else follows:

==========================  ==============================================  =============
testbed quantity            from the groups                                  paper testbed
==========================  ==============================================  =============
``l_rg`` (= ``r_Og``)       ``L_g0 / L0_bar``                                ~312.7 m
``mu_g``                    ``Omega_g^2 l_rg^3``                             ~7.64e4 m^3/s^2
Earth centre                ``(0, 0, r_Og)`` in the testbed's o-xyz          z = ~312.7 m
``EA_g``                    ``K_bar m_g Omega_g^2 l_rg``                     ~89.95 N
time scale ``t_g/t``        ``Omega/Omega_g``                                0.0218
length scale ``x_g/x``      ``l_rg/l_r = L_g0/L0``                           4.5e-5
force scale ``F_g/F``       ``m_g Omega_g^2 l_rg / (m Omega^2 l_r)``         ~4.5e-5
==========================  ==============================================  =============

With a geometrically scaled tether, ``EA_g/EA = L_g0/L0``, the ``K_bar`` condition
reduces to the paper's (P16) ``m_g Omega_g^2 = m Omega^2``. The paper's testbed
(``m_g = 9.5 kg``, ``Omega_g = 0.05 rad/s``, ``L_g0 = 0.45 m``) satisfies (P16) only
approximately: ``m_g Omega_g^2 / (m Omega^2) = 0.02375/0.023762 = 0.99949``, so a
geometric tether (``EA_g = 90 N``) has ``K_bar`` high by ``+5.05e-4``; the gas-driven
mass drift from 9.75 to 9.25 kg moves ``K_bar`` by ``-2.5 % .. +2.7 %`` during a run
(`group_mismatch`, `p16_residual`).

**The (P10) issue.** We read the paper's testbed tether force (P10) as the orbital
tension scaled by the mass and length ratios, ``T_g = (m_g/m)(L_g0/L0) T``, i.e.
``EA_g = EA (m_g/m)(L_g0/L0)`` (forces scaled as mass x length, the time unit left
unchanged). Its stiffness group is then

    K_bar_g / K_bar = (m_g/m)(L_g0/L0) * (m Omega^2 l_r)/(m_g Omega_g^2 l_rg) = (Omega/Omega_g)^2,

whatever ``m_g``: (P10) is consistent with similarity, and with (P16), only when
``Omega_g = Omega``. For the paper's numbers it makes the tether 2,104 times too soft
(``K_bar`` x 4.75e-4; tether frequency ~2 Omega_g instead of ~92 Omega_g). The consistent
law is ``T_g = (m_g Omega_g^2 L_g0)/(m Omega^2 L0) T``, which (P16) turns into the
geometric ``T_g = (L_g0/L0) T`` (`p10_axial_stiffness_N`, `p10_stiffness_factor`).
This module never uses (P10); `testbed_for` derives ``EA_g`` from ``K_bar``.

Initial conditions ``(theta0, omega0/Omega)`` are dimensionless and map unchanged
(``omega_g0 = (omega0/Omega) Omega_g``); SI states, times, forces and whole
`~ltsf_jax.solvers.integrate.Trajectory` records map with the scales above.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..core.validation import check_positive
from ..physics.params import RATIOS, FormationParams, one_value, per_entry
from ..solvers.integrate import Trajectory

PAPER_TESTBED = dict(mass_kg=9.5, orbit_rate_rad_s=0.05, rest_length_m=0.45)
"""The paper's testbed choices (docs/model.md §8)."""

GROUP_NAMES = ("r_bar", "K_bar", "L0_bar", *RATIOS)


def group_mismatch(orbit: FormationParams, testbed: FormationParams) -> dict[str, float]:
    """Relative mismatch ``group_testbed/group_orbit - 1`` of ``r_bar``, ``K_bar``, ``L0_bar``
    and the asymmetric formation's ratios (``m0/m1``, ``m2/m1``, ``L2/L1``, ``EA2/EA1``, all
    1 for equal bodies and tethers; docs/model.md §9.2).

    ``F_bar`` is matched by construction of the force map (`TestbedParams.force_ratio`)
    and ``Omega_bar = 1`` on both sides, so these decide similarity (docs/model.md §8).
    """
    a, b = orbit.groups, testbed.groups
    return {name: getattr(b, name) / getattr(a, name) - 1.0 for name in GROUP_NAMES}


def p16_residual(orbit: FormationParams, *, mass_kg: float, orbit_rate_rad_s: float) -> float:
    """``m_g Omega_g^2 / (m Omega^2) - 1``: how far a testbed is from (P16).

    For a geometrically scaled tether (``EA_g/EA = L_g0/L0``) the ``K_bar`` mismatch is
    ``1/(1 + p16_residual) - 1``.
    """
    check_positive("mass_kg", mass_kg)
    check_positive("orbit_rate_rad_s", orbit_rate_rad_s)
    return (
        mass_kg * orbit_rate_rad_s**2 / (one_value(orbit.mass_kg, "mass_kg") * orbit.orbit_rate_rad_s**2)
        - 1.0
    )


def geometric_axial_stiffness_N(orbit: FormationParams, *, rest_length_m: float) -> float:
    """Geometrically scaled tether ``EA_g = EA L_g0/L0`` (the assumption behind P16), N."""
    check_positive("rest_length_m", rest_length_m)
    return (
        one_value(orbit.axial_stiffness_N, "axial_stiffness_N")
        * rest_length_m
        / one_value(orbit.rest_length_m, "rest_length_m")
    )


def p10_axial_stiffness_N(orbit: FormationParams, *, mass_kg: float, rest_length_m: float) -> float:
    """Testbed stiffness of our reading of the paper's (P10): ``EA (m_g/m)(L_g0/L0)``, N.

    Inconsistent with similarity unless ``Omega_g = Omega`` (see the module docstring and
    `p10_stiffness_factor`); provided to document and demonstrate the issue, not for use.
    """
    check_positive("mass_kg", mass_kg)
    check_positive("rest_length_m", rest_length_m)
    EA, m, L0 = (one_value(getattr(orbit, n), n) for n in ("axial_stiffness_N", "mass_kg", "rest_length_m"))
    return EA * (mass_kg / m) * (rest_length_m / L0)


def p10_stiffness_factor(orbit: FormationParams, *, orbit_rate_rad_s: float) -> float:
    """``K_bar(P10 testbed)/K_bar(orbit) = (Omega/Omega_g)^2``; 1 only when ``Omega_g = Omega``."""
    check_positive("orbit_rate_rad_s", orbit_rate_rad_s)
    return (orbit.orbit_rate_rad_s / orbit_rate_rad_s) ** 2


class TestbedParams(eqx.Module):
    """SI parameters of a ground testbed and the orbital formation it emulates (docs/model.md §8).

    Build it with `testbed_for`. Fields (Python floats, all finite and > 0):

    - ``mass_kg``: nominal simulator mass ``m_g`` (the one the on-board computer uses), or
      one per simulator ``(m_g0, m_g1, m_g2)`` for an asymmetric formation (§9.2);
    - ``rest_length_m``: testbed tether length ``L_g0``, or one per tether;
    - ``axial_stiffness_N``: testbed tether stiffness ``EA_g``, or one per tether;
    - ``orbit_rate_rad_s``: emulated orbit rate ``Omega_g`` (one "orbit" is ``2 pi/Omega_g``);
    - ``mu_m3_s2``: equivalent gravitational parameter ``mu_g`` of the emulated Earth;
    - ``orbit``: the orbital `FormationParams`.

    The testbed's own equivalent orbit is `formation` (a `FormationParams`), so every
    orbital tool (``simulate``, ``groups``) applies to it unchanged; it keeps the orbit's
    eccentricity and ratios, dimensionless groups (docs/model.md §9). The testbed's plant
    and rig (`ltsf_jax.testbed.plant`, `ltsf_jax.testbed.rig`) emulate a circular orbit and
    equal simulators only.
    """

    __test__ = False  # not a pytest test class despite the name

    mass_kg: float | tuple[float, float, float] = eqx.field(converter=per_entry("mass_kg"))
    rest_length_m: float | tuple[float, float] = eqx.field(converter=per_entry("rest_length_m"))
    axial_stiffness_N: float | tuple[float, float] = eqx.field(converter=per_entry("axial_stiffness_N"))
    orbit_rate_rad_s: float
    mu_m3_s2: float
    orbit: FormationParams = FormationParams()

    def __check_init__(self):
        for name in ("orbit_rate_rad_s", "mu_m3_s2"):
            check_positive(name, getattr(self, name))
        if not isinstance(self.orbit, FormationParams):
            raise ValueError(f"orbit must be a FormationParams, got {type(self.orbit).__name__}")

    # --- the testbed as an equivalent orbit -------------------------------------------
    @property
    def formation(self) -> FormationParams:
        """The testbed's equivalent orbital system (``m_g, L_g0, EA_g, Omega_g, mu_g``)."""
        return FormationParams(
            mass_kg=self.mass_kg,
            rest_length_m=self.rest_length_m,
            axial_stiffness_N=self.axial_stiffness_N,
            orbit_rate_rad_s=self.orbit_rate_rad_s,
            mu_m3_s2=self.mu_m3_s2,
            eccentricity=self.orbit.eccentricity,
        )

    @property
    def orbit_radius_m(self) -> float:
        """Equivalent orbit radius ``r_Og = (mu_g/Omega_g^2)^(1/3)``, m."""
        return self.formation.orbit_radius_m

    @property
    def earth_centre_m(self) -> tuple[float, float, float]:
        """Equivalent Earth-centre position ``(0, 0, r_Og)`` in the testbed's o-xyz, m."""
        return (0.0, 0.0, self.orbit_radius_m)

    @property
    def orbital_period_s(self) -> float:
        """One emulated orbit ``2 pi/Omega_g``, s (125.66 s for the paper's testbed)."""
        return 2.0 * math.pi / self.orbit_rate_rad_s

    @property
    def tether_frequency_rad_s(self) -> float:
        """``sqrt(EA_g/(m_g L_g0))``, rad/s."""
        return self.formation.tether_frequency_rad_s

    @property
    def force_scale_N(self) -> float:
        """Testbed force unit ``m_g Omega_g^2 l_rg`` (``F_bar = F_g/force_scale_N``), N."""
        return self.formation.force_scale_N

    @property
    def groups(self):
        """Dimensionless groups of the testbed (`~ltsf_jax.physics.params.DimensionlessGroups`)."""
        return self.formation.groups

    def mismatch(self) -> dict[str, float]:
        """`group_mismatch` of this testbed against its orbit (0 when built by `testbed_for`)."""
        return group_mismatch(self.orbit, self.formation)

    # --- scales ------------------------------------------------------------------------
    @property
    def length_ratio(self) -> float:
        """Testbed metres per orbital metre, ``l_rg/l_r``."""
        return self.formation.reference_length_m / self.orbit.reference_length_m

    @property
    def time_ratio(self) -> float:
        """Testbed seconds per orbital second, ``Omega/Omega_g`` (from ``tau = Omega t = Omega_g t_g``)."""
        return self.orbit.orbit_rate_rad_s / self.orbit_rate_rad_s

    @property
    def velocity_ratio(self) -> float:
        """Testbed m/s per orbital m/s, ``length_ratio/time_ratio``."""
        return self.length_ratio / self.time_ratio

    @property
    def force_ratio(self) -> float:
        """Testbed newtons per orbital newton, ``m_g Omega_g^2 l_rg/(m Omega^2 l_r)`` (equal ``F_bar``)."""
        return self.force_scale_N / self.orbit.force_scale_N

    # --- maps, orbit -> testbed and back -----------------------------------------------
    def time_to_testbed(self, t_s: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Orbital time (s) to testbed time (s)."""
        return jnp.asarray(t_s) * self.time_ratio

    def time_to_orbit(self, t_s: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Testbed time (s) to orbital time (s)."""
        return jnp.asarray(t_s) / self.time_ratio

    def length_to_testbed(self, x_m: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Orbital positions/lengths (m) to testbed (m)."""
        return jnp.asarray(x_m) * self.length_ratio

    def length_to_orbit(self, x_m: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Testbed positions/lengths (m) to orbital (m)."""
        return jnp.asarray(x_m) / self.length_ratio

    def velocity_to_testbed(self, v_m_s: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Orbital velocities (m/s) to testbed (m/s)."""
        return jnp.asarray(v_m_s) * self.velocity_ratio

    def velocity_to_orbit(self, v_m_s: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Testbed velocities (m/s) to orbital (m/s)."""
        return jnp.asarray(v_m_s) / self.velocity_ratio

    def force_to_testbed(self, force_N: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Orbital forces (N) to testbed forces (N), keeping ``F_bar``."""
        return jnp.asarray(force_N) * self.force_ratio

    def force_to_orbit(self, force_N: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
        """Testbed forces (N) to orbital forces (N), keeping ``F_bar``."""
        return jnp.asarray(force_N) / self.force_ratio

    def spin_rate_to_testbed(self, omega_ratio: float) -> float:
        """Initial spin ``omega0/Omega`` (dimensionless) to the testbed's ``omega_g0`` in rad/s."""
        return float(omega_ratio) * self.orbit_rate_rad_s

    def spin_rate_to_orbit(self, omega_g_rad_s: float) -> float:
        """Testbed spin rate (rad/s) to the dimensionless ``omega0/Omega`` (= ``omega_g0/Omega_g``)."""
        return float(omega_g_rad_s) / self.orbit_rate_rad_s

    def trajectory_to_testbed(self, traj: Trajectory) -> Trajectory:
        """An orbital `Trajectory` (SI) as the testbed would record it (SI, testbed units)."""
        return self._map(traj, self.time_ratio, self.length_ratio, self.formation)

    def trajectory_to_orbit(self, traj: Trajectory) -> Trajectory:
        """A testbed `Trajectory` (SI) as the orbit's (SI, orbital units)."""
        return self._map(traj, 1.0 / self.time_ratio, 1.0 / self.length_ratio, self.orbit)

    @staticmethod
    def _map(traj: Trajectory, kt: float, kx: float, target: FormationParams) -> Trajectory:
        return Trajectory(
            t_s=traj.t_s * kt,
            positions_m=traj.positions_m * kx,
            velocities_m_s=traj.velocities_m_s * (kx / kt),
            result=traj.result,
            success=traj.success,
            num_steps=traj.num_steps,
            orbit_rate_rad_s=target.orbit_rate_rad_s,
            length_unit_m=target.length_unit_m,
            situation=traj.situation,
            rest_length_m=None if traj.rest_length_m is None else traj.rest_length_m * kx,
            model=traj.model,
        )


def testbed_for(
    params: FormationParams,
    *,
    mass_kg: float,
    orbit_rate_rad_s: float,
    rest_length_m: float,
    axial_stiffness_N: float | None = None,
) -> TestbedParams:
    """Derive the testbed that is dynamically similar to ``params`` (docs/model.md §8, P12–P16).

    **Arguments:**
    - ``params``: the orbital `FormationParams`.
    - ``mass_kg``, ``orbit_rate_rad_s``, ``rest_length_m``: the testbed's free choices
      ``m_g``, ``Omega_g``, ``L_g0`` (paper: 9.5 kg, 0.05 rad/s, 0.45 m; `PAPER_TESTBED`).
    - ``axial_stiffness_N``: the testbed tether's ``EA_g``. ``None`` (default) derives it
      from ``K_bar`` so every group matches; pass a value (e.g.
      `geometric_axial_stiffness_N`) to model a given tether and read the residual
      mismatch from `TestbedParams.mismatch`.

    For an asymmetric formation (docs/model.md §9.2) these are S1's simulator and its
    tether; the others follow from the ratios (``m_g0 = (m0/m1) m_g``, ``L_g2 = (L2/L1)
    L_g0``, ``EA_g2 = (EA2/EA1) EA_g``), so every group matches, ratios included.

    **Returns:** `TestbedParams` with ``l_rg = L_g0/L0_bar``, ``mu_g = Omega_g^2 l_rg^3``
    (so ``r_bar = 1`` and ``L0_bar`` match exactly) and ``EA_g = K_bar m_g Omega_g^2 l_rg``.

    **Example:** ``testbed_for(FormationParams(), **PAPER_TESTBED).axial_stiffness_N`` is
    89.95 N; ``geometric_axial_stiffness_N`` would give 90 N, i.e. (P16) off by 5.05e-4.
    """
    for name, value in (
        ("mass_kg", mass_kg),
        ("orbit_rate_rad_s", orbit_rate_rad_s),
        ("rest_length_m", rest_length_m),
    ):
        check_positive(name, value)
    l_rg = rest_length_m / params.L0_bar
    mu_g = orbit_rate_rad_s**2 * l_rg**3
    if axial_stiffness_N is None:
        axial_stiffness_N = params.K_bar * mass_kg * orbit_rate_rad_s**2 * l_rg
    masses: float | tuple[float, float, float] = mass_kg
    lengths: float | tuple[float, float] = rest_length_m
    stiffnesses: float | tuple[float, float] = axial_stiffness_N
    if (
        params.ratios is not None
    ):  # every body and tether scaled with S1's and its tether's: the ratios kept (§9.2)
        m0, m2, l2, s2 = params.ratios
        masses, lengths = (
            (m0 * mass_kg, float(mass_kg), m2 * mass_kg),
            (float(rest_length_m), l2 * rest_length_m),
        )
        stiffnesses = (float(axial_stiffness_N), s2 * axial_stiffness_N)
    scalar = lambda v: v if isinstance(v, tuple) else float(v)
    return TestbedParams(
        mass_kg=scalar(masses),
        rest_length_m=scalar(lengths),
        axial_stiffness_N=scalar(stiffnesses),
        orbit_rate_rad_s=float(orbit_rate_rad_s),
        mu_m3_s2=float(mu_g),
        orbit=params,
    )


testbed_for.__test__ = False  # the name starts with "test": keep pytest from collecting it
