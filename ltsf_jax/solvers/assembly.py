"""The `Model` of a run: `FormationParams` (or `DimensionlessGroups`) and resolved `RunOptions`
in the model's units, each setting that chooses a term turned into it (a reel, a tension law,
thrust, tethers with mass, J2 and drag). `ltsf_jax.solvers.record` builds every run's model here.
"""

from __future__ import annotations

from ..physics.dynamics import Model, make_model, require_symmetric
from ..physics.environment import environment_of
from ..physics.graph import Graph, bead_chain
from ..physics.params import DimensionlessGroups, FormationParams
from ..physics.reel import Reel, ReelSchedule
from ..physics.situations import Situation
from ..physics.tension_law import TensionFeedback, TensionLaw
from ..physics.thrust import Thrust, ThrustSchedule
from .options import RunOptions


def run_model(
    params: FormationParams | DimensionlessGroups, situation: Situation, options: RunOptions
) -> Model:
    """The `Model` of ``params`` under ``options`` (mother ``None``: the situation's default;
    ``model="reduced"`` holds the mother and needs equal bodies)."""
    model = make_model(
        params.rho,
        params.kappa,
        situation,
        mother=options.mother_for(situation),
        control=options.control,
        gains=options.gains,
        smoothing=options.smoothing,
        eccentricity=params.eccentricity,
        true_anomaly0=options.true_anomaly0_rad,
        ratios=params.ratios,
        graph=tether_graph(params, options),
        reel=run_reel(params, options.reel) if isinstance(options.reel, ReelSchedule) else None,
        thrust=None if options.thrust is None else run_thrust(params, options.thrust),
        tension_law=run_tension_law(params, options.reel) if isinstance(options.reel, TensionLaw) else None,
        environment=environment_of(params),
    )
    if options.model == "reduced":
        require_symmetric(model, "model='reduced'", "its 4 states are S1's, with S2 its mirror image")
    if tilted(options) and situation.suppressed_axis is not None and options.control == "ideal":
        raise ValueError(
            f"tilt0_rad/tilt_rate0 start the formation out of situation {situation.number}'s plane, whose "
            "normal axis the ideal control holds at zero (it would cancel the tilt's acceleration, not its "
            "position): use control='none' (the tilt moves freely) or 'pd' (the control pulls it back)"
        )
    return model


def run_reel(params, schedule: ReelSchedule) -> Reel:
    """``schedule`` in the model's units of ``params`` (SI only: a reel's times and lengths are)."""
    if not isinstance(params, FormationParams):
        raise ValueError("reel is a schedule in SI (s, m): give the formation as FormationParams")
    return schedule.to_reel(params.length_unit_m, params.orbit_rate_rad_s)


def run_tension_law(params, law: TensionLaw) -> TensionFeedback:
    """``law`` in the model's units of ``params`` (SI only: a law's lengths and rates are)."""
    if not isinstance(params, FormationParams):
        raise ValueError("reel is a tension law in SI (m, 1/s): give the formation as FormationParams")
    if len(set(params.rest_lengths_m)) > 1:
        raise ValueError(
            f"a TensionLaw reels both tethers from one start_length_m, and rest_length_m = "
            f"{params.rest_lengths_m} differs between them: give one rest length (the law sets both)"
        )
    return law.to_feedback(params.length_unit_m, params.orbit_rate_rad_s)


def run_thrust(params, schedule: ThrustSchedule) -> Thrust:
    """``schedule`` in the model's units of ``params`` (SI only: a program's times and forces are)."""
    if not isinstance(params, FormationParams):
        raise ValueError("thrust is a program in SI (s, N): give the formation as FormationParams")
    return schedule.to_thrust(params.masses_kg, params.length_unit_m, params.orbit_rate_rad_s)


def tether_graph(params, options: RunOptions) -> Graph | None:
    """The bead chains of ``options.beads`` beads per tether (`ltsf_jax.physics.graph.bead_chain`),
    or ``None`` for massless tethers; a one-line error where the tethers' mass and the beads
    do not go together (docs/model.md §10)."""
    masses = getattr(params, "tether_masses", None)  # DimensionlessGroups: massless tethers only
    if options.beads == 0:
        if masses is not None:
            raise ValueError(
                f"tether_mass_kg = {params.tether_mass_kg!r} needs beads >= 1 (RunOptions(beads=...), "
                "docs/model.md §10): a massless tether has no place for its mass"
            )
        return None
    if masses is None or min(masses) == 0.0:
        raise ValueError(
            f"beads = {options.beads} needs a mass on both tethers (FormationParams(tether_mass_kg=...) > 0, "
            f"got {getattr(params, 'tether_mass_kg', 0.0)!r}): a bead of no mass has no motion of its own"
        )
    return bead_chain(params.ratios, masses, options.beads)


def tilted(options: RunOptions) -> bool:
    """The runs start out of the situation's plane (``tilt0_rad`` or ``tilt_rate0`` set)."""
    return (options.tilt0_rad, options.tilt_rate0) != (0.0, 0.0)
