"""FormationParams / DimensionlessGroups: paper defaults, derived quantities, validation.

Derived values are recomputed here from docs/model.md §1-§2 by hand (not through the class) and
checked against the rounded numbers that docs/model.md quotes.
"""

from __future__ import annotations

import math

import pytest

import ltsf_jax as lj

FIELDS = ("mass_kg", "rest_length_m", "axial_stiffness_N", "orbit_rate_rad_s", "mu_m3_s2")


def test_paper_defaults(params):
    assert params.mass_kg == 20e3
    assert params.rest_length_m == 10e3
    assert params.axial_stiffness_N == 2e6
    assert params.orbit_rate_rad_s == 1.090e-3
    assert params.mu_m3_s2 == 3.986004418e14


def test_derived_quantities_match_spec(params):
    m, L0, EA, W, mu = 20e3, 10e3, 2e6, 1.090e-3, 3.986004418e14
    rO = (mu / W**2) ** (1.0 / 3.0)
    assert params.orbit_radius_m == pytest.approx(rO, rel=1e-14)
    # docs/model.md quotes ~6.949e6 m: the exact value from its own mu and Omega is 6.9486e6 m
    assert params.orbit_radius_m == pytest.approx(6.9486e6, rel=1e-5)
    assert params.orbit_radius_m == pytest.approx(6.951e6, rel=1e-3)
    assert params.reference_length_m == pytest.approx(rO, rel=1e-14)
    assert params.orbital_period_s == pytest.approx(2 * math.pi / W, rel=1e-14)
    wt = math.sqrt(EA / (m * L0))
    assert params.tether_frequency_rad_s == pytest.approx(wt, rel=1e-14)
    assert wt == pytest.approx(0.1, rel=1e-12)  # docs/model.md: ~0.1 rad/s
    assert wt / W == pytest.approx(92, abs=0.5)  # docs/model.md: ~92 Omega
    assert params.force_scale_N == pytest.approx(m * W**2 * rO, rel=1e-14)
    # Dimensionless groups (P12-P14).
    assert params.r_bar == pytest.approx(1.0, rel=1e-15)
    assert params.K_bar == pytest.approx(EA / (m * W**2 * rO), rel=1e-14)
    assert params.K_bar == pytest.approx(12.1, abs=0.05)  # docs/model.md: ~12.1
    assert params.L0_bar == pytest.approx(L0 / rO, rel=1e-14)
    assert params.L0_bar == pytest.approx(1.44e-3, rel=3e-3)  # docs/model.md: ~1.44e-3
    g = params.groups
    assert isinstance(g, lj.DimensionlessGroups)
    assert (g.r_bar, g.K_bar, g.L0_bar) == pytest.approx((params.r_bar, params.K_bar, params.L0_bar), rel=1e-15)
    # Internal L0 unit: rho = r_O/L0, kappa = EA/(m Omega^2 L0) = (omega_t/Omega)^2.
    assert params.rho == pytest.approx(rO / L0, rel=1e-14)
    assert params.kappa == pytest.approx((wt / W) ** 2, rel=1e-13)
    assert g.rho == pytest.approx(params.rho, rel=1e-14)
    assert g.kappa == pytest.approx(params.kappa, rel=1e-14)


def test_default_groups_are_the_papers():
    g = lj.DimensionlessGroups()
    p = lj.FormationParams()
    assert g.r_bar == 1.0
    assert g.K_bar == pytest.approx(p.K_bar, rel=1e-15)
    assert g.L0_bar == pytest.approx(p.L0_bar, rel=1e-15)


def test_params_are_frozen(params):
    with pytest.raises(Exception):
        params.mass_kg = 1.0


@pytest.mark.parametrize("field", FIELDS)
@pytest.mark.parametrize("bad", [-1.0, 0.0, float("nan"), float("inf"), -float("inf"), "abc", None])
def test_bad_formation_params_raise_valueerror_naming_field(field, bad):
    with pytest.raises(ValueError, match=field):
        lj.FormationParams(**{field: bad})


@pytest.mark.parametrize("field", FIELDS)
def test_bad_param_message_states_allowed_range(field):
    with pytest.raises(ValueError) as info:
        lj.FormationParams(**{field: -3.0})
    msg = str(info.value)
    assert field in msg and "> 0" in msg and "-3.0" in msg


@pytest.mark.parametrize("field", ("r_bar", "K_bar", "L0_bar"))
@pytest.mark.parametrize("bad", [-1.0, 0.0, float("nan"), float("inf")])
def test_bad_groups_raise_valueerror_naming_field(field, bad):
    with pytest.raises(ValueError, match=field):
        lj.DimensionlessGroups(**{field: bad})


def test_small_positive_values_are_accepted():
    p = lj.FormationParams(mass_kg=9.5, rest_length_m=0.45, axial_stiffness_N=1e-3, orbit_rate_rad_s=0.05, mu_m3_s2=1e3)
    assert p.mass_kg == 9.5


def test_repr_shows_every_value():
    """``repr`` names every field with its value, defaults included, and reads back."""
    p = lj.FormationParams()
    text = repr(p)
    for f in ("mass_kg=20000.0", "rest_length_m=10000.0", "axial_stiffness_N=2000000.0", "orbit_rate_rad_s=0.00109", "mu_m3_s2="):
        assert f in text, text
    assert eval(text, {"FormationParams": lj.FormationParams, "ExponentialAtmosphere": lj.ExponentialAtmosphere}) == p
    assert "rtol=None" in repr(lj.RunOptions()) and "orbits=10.0" in repr(lj.RunOptions())


@pytest.mark.parametrize("value", ["20", True, None, [1.0]])
def test_a_non_number_is_refused_at_construction(value):
    with pytest.raises(ValueError, match="mass_kg must be (a number|one number or 3 numbers)"):
        lj.FormationParams(mass_kg=value)


def test_equal_entries_are_one_number(params):
    """A mass, rest length or stiffness given once per body or tether, all equal, is the
    paper's formation: stored as one number, so the equal-body analyses take it (the
    similarity layer's P16 residual below); unequal entries stay one per entry and an
    analysis that needs one number names the field."""
    from ltsf_jax.testbed.similarity import p16_residual

    equal = lj.FormationParams(mass_kg=(2e4, 2e4, 2e4), rest_length_m=[1e4, 1e4], axial_stiffness_N=(2e6, 2e6))
    assert equal == params and equal.mass_kg == 2e4 and equal.ratios is None
    assert p16_residual(equal, mass_kg=9.5, orbit_rate_rad_s=0.05) == p16_residual(params, mass_kg=9.5, orbit_rate_rad_s=0.05)
    unequal = lj.FormationParams(mass_kg=(2e4, 1e3, 1e3))
    assert unequal.mass_kg == (2e4, 1e3, 1e3)
    with pytest.raises(ValueError, match=r"mass_kg must be one number here \(equal bodies and tethers\)"):
        p16_residual(unequal, mass_kg=9.5, orbit_rate_rad_s=0.05)
