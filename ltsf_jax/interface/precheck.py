"""What the command line refuses before JAX loads: every check that needs no computation.

Right after the arguments are parsed (`ltsf_jax.interface.cli.main`): the formation
(`ltsf_jax.core.validation.check_formation`: the orbit outside the Earth, tethers small
beside the orbit, tethers a run can step through), the grid's results against the memory
or the store's disk, every output path (`ltsf_jax.interface.outputs`), an existing store's
settings against this run's, and a Ray cluster's address. Plain Python and zarr: a mistake
is one line within a second, and no third party's log line comes first.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import numpy as np

from ..core import resources, validation
from ..physics import paper
from ..physics.situations import get_situation
from . import outputs

# a stored sweep's settings (`ltsf_jax.analyses.schema.attributes`) -> the flag that sets them
SETTING_FLAGS = {
    "situation": "--situation",
    "orbits": "--orbits",
    "mother": "--mother",
    "rtol": "--rtol",
    "atol": "--atol",
    "solver": "--solver",
    "steps_per_orbit": "--steps-per-orbit",
    "collapse_threshold": "--threshold",
    "chunk_size": "--chunk-size",
    "theta0": "--theta0",
    "omega_ratio": "--omega",
    "param_mass_kg": "--mass-kg",
    "param_rest_length_m": "--rest-length-m",
    "param_axial_stiffness_N": "--axial-stiffness-N",
    "param_orbit_rate_rad_s": "--orbit-rate-rad-s",
    "param_eccentricity": "--eccentricity",
    "param_tether_mass_kg": "--tether-mass-kg",
    "beads": "--beads",
    "true_anomaly0_rad": "--true-anomaly0",
    "tilt0_rad": "--tilt0",
    "tilt_rate0": "--tilt-rate0",
    "control": "--control",
    "dtype": "--dtype",
    "early_exit": "--early-exit",
    "adaptive": "--adaptive",
    "refine_coarse": "--coarse",
    "max_steps": "the step budget (set by --orbits and --rtol)",
    "theta0 grid": "--theta0",
    "omega_ratio grid": "--omega",
}
RAY_TIMEOUT_S = 2.0
"""How long a Ray cluster's address may take to answer a connection."""


class SettingsMismatch(ValueError):
    """A store written with other settings: ``(setting, in the store, in this run)`` each."""

    def __init__(self, path, differences: list[tuple[str, object, object]]):
        self.path, self.differences = path, differences
        named = {name for name, _, _ in differences}
        # then the step budget's difference says nothing new
        budget_follows = named & {"orbits", "rtol", "solver", "steps_per_orbit", "beads"}
        parts = [
            f"{SETTING_FLAGS.get(name, name)} {stored} (this run: {wanted})"
            for name, stored, wanted in differences
            if not (name == "max_steps" and budget_follows)
        ]
        super().__init__(
            f"the store {path} was written with other settings: {'; '.join(parts)}; rerun with the store's "
            "values, or give another --store path"
        )


def entries(value, count: int) -> list[float]:
    """A per-body or per-tether flag's value as ``count`` numbers."""
    return list(value) if isinstance(value, tuple) else [value] * count


def stored_form(value):
    """A per-entry value as a sweep's attributes hold it: one number when the entries are equal."""
    if isinstance(value, tuple):
        return float(value[0]) if len(set(value)) == 1 else [float(v) for v in value]
    return float(value)


def check_request(args) -> None:
    """Every refusal of the parsed ``args`` that needs no JAX (module docstring)."""
    if hasattr(args, "mass_kg"):
        validation.check_formation(
            entries(args.mass_kg, 3),
            entries(args.rest_length_m, 2),
            entries(args.axial_stiffness_N, 2),
            args.orbit_rate_rad_s,
            paper.MU_M3_S2,
            args.eccentricity,
        )
    if getattr(args, "out", None):
        outputs.check_zarr_output(args.out)
    store = getattr(args, "store", None)
    if store:
        outputs.check_store_output(store)
    elif getattr(args, "executor", "serial") != "serial" or getattr(args, "address", None) is not None:
        raise ValueError("--executor ray and --address need --store (the workers write into it)")
    if getattr(args, "plot", None):
        outputs.check_plot_output(args.plot)
    if getattr(args, "animate", None):
        outputs.check_animation_output(args.animate)
    if getattr(args, "html", None):
        outputs.check_html_output(args.html)
        if args.examples < 1:
            raise ValueError(f"--examples: must be at least 1, got {args.examples}")
    if args.command == "domain":
        if args.coarse is not None and not args.adaptive:
            raise ValueError("--coarse sets the coarse grid of --adaptive: add --adaptive")
        if args.adaptive:
            refinement(args).stride((len(args.theta0), len(args.omega)))
        runs, what = len(args.theta0) * len(args.omega), f"a grid of {len(args.theta0)} x {len(args.omega)}"
        if store:
            resources.check_fits_on_disk(runs, Path(store).resolve().parent, what)
            if outputs.is_zarr_store(Path(store)):
                check_store_settings(Path(store), args)
        else:
            resources.check_fits_in_memory(runs, what)
        if getattr(args, "address", None) not in (None, "auto"):
            check_ray_address(args.address)


def refinement(args):
    """The `ltsf_jax.analyses.adaptive.Refinement` of ``--adaptive`` and ``--coarse``."""
    # imported here: plain NumPy, no JAX
    from ..analyses.adaptive import Refinement

    return Refinement(coarse=args.coarse)


def run_settings(args) -> dict:
    """The settings of ``args`` that a store records as they are (the rest, such as the
    default tolerances, need the library's resolution: the store's own check, after JAX)."""
    want = {
        "situation": args.situation,
        "orbits": float(args.orbits),
        "collapse_threshold": float(args.threshold),
        "dtype": args.dtype,
        "beads": int(args.beads),
        "early_exit": int(args.early_exit),
        "adaptive": int(args.adaptive),
        "true_anomaly0_rad": float(args.true_anomaly0),
        "tilt0_rad": float(args.tilt0),
        "tilt_rate0": float(args.tilt_rate0),
        "control": args.control,
        "mother": args.mother or get_situation(args.situation).default_mother,
        "param_mass_kg": stored_form(args.mass_kg),
        "param_rest_length_m": stored_form(args.rest_length_m),
        "param_axial_stiffness_N": stored_form(args.axial_stiffness_N),
        "param_orbit_rate_rad_s": float(args.orbit_rate_rad_s),
        "param_eccentricity": float(args.eccentricity),
        "param_tether_mass_kg": stored_form(args.tether_mass_kg),
    }
    # the solver and its steps where given (their defaults need the library's resolution)
    want |= {
        name: getattr(args, name) for name in ("solver", "steps_per_orbit") if getattr(args, name) is not None
    }
    want |= {name: float(getattr(args, name)) for name in ("rtol", "atol") if getattr(args, name) is not None}
    return want


def check_store_settings(path: Path, args) -> None:
    """Refuse a store whose recorded settings or grids differ from this run's (the flags
    a store records as they are, `run_settings`)."""
    try:
        meta = json.loads((path / "zarr.json").read_text())
    except (OSError, ValueError):
        return  # not readable as a sweep store: the store's own check says what it is
    stored = meta.get("attributes", {})
    if "situation" not in stored:
        return
    differences = [
        (k, stored.get(k, "<absent>"), v) for k, v in run_settings(args).items() if stored.get(k) != v
    ]
    for name, values in (("theta0", args.theta0), ("omega_ratio", args.omega)):
        grid = stored_grid(path, name)
        if grid is not None and (grid.shape != values.shape or not np.array_equal(grid, values)):
            differences.append((f"{name} grid", describe(grid), describe(values)))
    if differences:
        raise SettingsMismatch(path, differences)


def stored_grid(path: Path, name: str) -> np.ndarray | None:
    """A store's coordinate ``name``, read with zarr (``None`` where it has none)."""
    # imported here: zarr is needed only when a store is given
    import zarr

    try:
        return np.asarray(zarr.open_array(str(path / name), mode="r")[...])
    except Exception:  # noqa: BLE001 - no such coordinate: the store's own check decides
        return None


def describe(values) -> str:
    """A grid in a few words: its size and range."""
    v = np.asarray(values, dtype=float)
    return f"{v.size} values in [{v.min():.6g}, {v.max():.6g}]" if v.size else "no values"


def check_ray_address(address: str) -> None:
    """Refuse a Ray address (``HOST:PORT`` or ``ray://HOST:PORT``) that no server answers."""
    target = address.removeprefix("ray://")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"--address must be auto, HOST:PORT or ray://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_TIMEOUT_S):
            pass
    except OSError as err:
        reason = err.strerror or type(err).__name__
        raise ValueError(
            f"--address {address}: no Ray cluster answers there ({reason}); start one with 'ray start "
            "--head', or leave --address out for a local one"
        ) from None
