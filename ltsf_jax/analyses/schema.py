"""The sweep dataset's schema: one description of its variables, coordinates, flags and
attributes, from which both the in-memory `ltsf_jax.sweep` result and the zarr store of
`ltsf_jax.storage` are built (so the two open as equal datasets).

Variables (`VARIABLES`): ``motion`` (`Motion` codes with CF flags) and every field of
`ltsf_jax.solvers.diagnostics.Diagnostics`, over the grid dims ``(theta0, omega_ratio)`` or
``(point,)``, after any parameter axes; the final state has trailing dims ``body`` (S0, S1, S2) and ``axis``
(x, y, z). Attributes record the parameters and the resolved run settings.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, NamedTuple

import numpy as np
import xarray as xr

from ..core.version import __version__
from ..physics.atmosphere import ExponentialAtmosphere, Msis, atmosphere_of
from ..physics.params import FormationParams
from ..physics.reel import ReelSchedule
from ..solvers.diagnostics import SolveStatus
from ..solvers.options import RunOptions
from ..solvers.record import RunRecord, resolved_field
from .classify import Motion


class Variable(NamedTuple):
    """One data variable: dtype, CF units and long name, extra attributes, and whether it
    has the trailing ``(body, axis)`` dims of a state."""

    dtype: type
    units: str
    long_name: str
    attrs: dict = {}
    state: bool = False


def _flags(codes) -> dict:
    return {
        "flag_values": [int(c) for c in codes],
        "flag_meanings": " ".join(c.label.replace("-", "_") for c in codes),
    }


VARIABLES: dict[str, Variable] = {
    "motion": Variable(np.int8, "1", "motion class (docs/model.md §7)", _flags(Motion)),
    "min_distance_01": Variable(np.float64, "1", "minimum distance S0-S1 over its rest length L1 (L0)"),
    "min_distance_02": Variable(np.float64, "1", "minimum distance S0-S2 over its rest length L2 (L0)"),
    "max_abs_angle": Variable(np.float64, "rad", "maximum of |alpha(t)| (unwrapped)"),
    "angle_min": Variable(np.float64, "rad", "minimum of the unwrapped angle alpha"),
    "angle_max": Variable(np.float64, "rad", "maximum of the unwrapped angle alpha"),
    "total_rotation": Variable(np.float64, "rad", "alpha(T) - alpha(0)"),
    "spin_sign_changes": Variable(np.int64, "1", "number of sign changes of alpha'"),
    "slack_fraction": Variable(np.float64, "1", "fraction of the horizon with a slack tether"),
    "jacobi_drift": Variable(np.float64, "Omega^2 L0^2", "max |J(t) - J(0)| per unit mass"),
    "num_steps": Variable(np.int64, "1", "accepted steps"),
    "num_rejected_steps": Variable(np.int64, "1", "rejected step tries"),
    "status": Variable(np.int64, "1", "solver status code", _flags(SolveStatus)),
    "final_position": Variable(np.float64, "1", "position at final_time over L0", state=True),
    "final_velocity": Variable(np.float64, "1", "velocity at final_time over Omega L0", state=True),
    "max_tilt": Variable(np.float64, "rad", "largest angle of a tether out of the situation's plane"),
    "final_time": Variable(
        np.float64,
        "rad",
        "Omega t at the end of the run: the horizon, the last accepted step of a failed solve, or "
        "where an early exit ended it",
    ),
    "computed": Variable(
        np.int8,
        "1",
        "1: the cell's run was computed; 0: an adaptive map filled it from the corners of a uniform block "
        "(docs/model.md §7.3; its diagnostics are missing)",
    ),
}

STATE_COORDS = {  # variable-length strings: zarr v3 specifies them (fixed-length ones warn)
    "body": np.array(["S0", "S1", "S2"], dtype=object),
    "axis": np.array(["x", "y", "z"], dtype=object),
}
STATE_SHAPE = tuple(len(v) for v in STATE_COORDS.values())  # (3, 3): the per-run shape of a state variable

PARAM_UNITS = {
    "mass_kg": "kg",
    "rest_length_m": "m",
    "axial_stiffness_N": "N",
    "orbit_rate_rad_s": "rad/s",
    "mu_m3_s2": "m^3/s^2",
}
NOTE = "classes near a boundary depend on the horizon and the collapse threshold (docs/model.md §7)"


def per_run_shape(name: str) -> tuple[int, ...]:
    """The shape variable ``name`` has per run: `STATE_SHAPE` for a state, else ``()``."""
    return STATE_SHAPE if VARIABLES[name].state else ()


def variable_dims(name: str, dims: tuple[str, ...]) -> tuple[str, ...]:
    """The dims of variable ``name`` over a grid of ``dims``: ``(body, axis)`` after them for a state."""
    return dims + (tuple(STATE_COORDS) if VARIABLES[name].state else ())


def variable_attrs(name: str) -> dict:
    """The attributes of variable ``name``: CF ``units``, ``long_name`` and its own (flags)."""
    var = VARIABLES[name]
    return {"units": var.units, "long_name": var.long_name} | var.attrs


def bytes_per_run() -> int:
    """Bytes of one run's results, every variable (the final state is most of them)."""
    return sum(
        np.dtype(v.dtype).itemsize * int(np.prod(per_run_shape(name))) for name, v in VARIABLES.items()
    )


def fill_value(name: str):
    """What an unfinished cell of a store holds: NaN for floats, -1 for integers."""
    return np.nan if VARIABLES[name].dtype is np.float64 else -1


def grid_dims(paired: bool, param_axes: tuple = ()) -> tuple[str, ...]:
    """Dims of every variable: the parameter axes' names, then ``point`` or ``(theta0, omega_ratio)``."""
    return tuple(name for name, _ in param_axes) + (("point",) if paired else ("theta0", "omega_ratio"))


def grid_coords(theta0, omega_ratio, paired: bool, param_axes: tuple = ()) -> dict[str, xr.Variable]:
    """Coordinates of a sweep over ``theta0`` (rad) × ``omega_ratio`` (or paired points) and
    ``param_axes`` (``((FormationParams field, SI values), ...)``), plus ``body`` and ``axis``."""
    th, om = np.asarray(theta0, dtype=float), np.asarray(omega_ratio, dtype=float)
    coords = {
        name: xr.Variable(
            name,
            np.asarray(vals, dtype=float),
            {"units": PARAM_UNITS[name], "long_name": f"parameter axis {name}"},
        )
        for name, vals in param_axes
    }
    t_attrs = {"units": "rad", "long_name": "initial angle theta0"}
    w_attrs = {"units": "1", "long_name": "initial spin rate omega0/Omega"}
    dim_t, dim_w = ("point", "point") if paired else ("theta0", "omega_ratio")
    coords["theta0"] = xr.Variable(dim_t, th, t_attrs)
    coords["omega_ratio"] = xr.Variable(dim_w, om, w_attrs)
    coords |= {name: xr.Variable(name, values) for name, values in STATE_COORDS.items()}
    return coords


def attributes(
    record: RunRecord,
    *,
    collapse_threshold: float,
    paired: bool,
    param_axes: tuple = (),
    refinement: dict | None = None,
) -> dict:
    """The dataset attributes, from the runs' `RunRecord`: the parameters not swept, the
    resolved run settings (a reel as `reel_attr`'s text), the grid's layout (``refinement``:
    an adaptive map's, `ltsf_jax.analyses.adaptive.Refinement.attrs`), the version. Plain
    JSON types, so that they read back from zarr unchanged."""
    swept = {name for name, _ in param_axes}
    params, o = record.params, record.options
    out = {
        f"param_{f.name}": param_attr(getattr(params, f.name))
        for f in dataclasses.fields(params)
        if f.name not in swept
    }
    return (
        out
        | {
            "situation": record.situation.number,
            "mother": o.mother,
            "control": o.control,
            "gains": [float(g) for g in o.gains],
            "orbits": float(o.orbits),
            "collapse_threshold": float(collapse_threshold),
            "prestretch": int(o.prestretch),
            "smoothing": float(o.smoothing),
            "solver": o.solver,
            "rtol": float(resolved_field(o.rtol, "rtol")),
            "atol": float(resolved_field(o.atol, "atol")),
            "max_steps": int(resolved_field(o.max_steps, "max_steps")),
            "steps_per_orbit": int(resolved_field(o.steps_per_orbit, "steps_per_orbit")),
            "beads": int(o.beads),
            "true_anomaly0_rad": float(o.true_anomaly0_rad),
            "tilt0_rad": float(o.tilt0_rad),
            "tilt_rate0": float(o.tilt_rate0),
            "dtype": o.dtype,
            "early_exit": int(bool(o.early_exit)),
            "paired": int(paired),
            "param_axes": [name for name, _ in param_axes],
            "ltsf_jax_version": __version__,
            "note": NOTE,
        }
        | (refinement or {"adaptive": 0})
        | ({"reel": reel_attr(o.reel)} if isinstance(o.reel, ReelSchedule) else {})
    )


def param_attr(value):
    """A parameter as plain JSON types: one number, one per body or tether (§9.2), a flag (J2) as
    0 or 1, an atmosphere as the JSON text of its settings (§13.2, read back by `map_settings`)."""
    if isinstance(value, tuple):
        return [float(u) for u in value]
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, (ExponentialAtmosphere, Msis)):
        return json.dumps(value.describe())
    return float(value)


def read_param(name: str, value):
    """A parameter attribute written by `param_attr`, back as the `FormationParams` field ``name``
    takes it (parsed, never evaluated)."""
    if name == "atmosphere":
        return atmosphere_of(json.loads(value))
    if name == "j2":
        return bool(value)
    return tuple(float(u) for u in value) if isinstance(value, (list, tuple, np.ndarray)) else float(value)


def reel_attr(reel: ReelSchedule) -> str:
    """A reel schedule as the JSON text of its fields (an attribute any store format keeps;
    read back by `map_settings`, parsed, never evaluated)."""
    fields = ("times_s", "lengths_m", "interpolation", "max_rate_m_s")
    return json.dumps({name: getattr(reel, name) for name in fields})


def results_dataset(
    results: dict[str, np.ndarray], coords: dict, dims: tuple[str, ...], shape: tuple[int, ...], attrs: dict
) -> xr.Dataset:
    """The dataset of computed ``results``: per variable, an array of ``shape +
    per_run_shape(name)`` values (flat arrays in C order are reshaped)."""
    ds = xr.Dataset(coords=coords)
    for name, var in VARIABLES.items():
        data = np.asarray(results[name], dtype=var.dtype).reshape(shape + per_run_shape(name))
        ds[name] = (variable_dims(name, dims), data, variable_attrs(name))
    ds.attrs.update(attrs)
    return ds


OPTION_ATTRS = (
    "mother",
    "control",
    "gains",
    "orbits",
    "prestretch",
    "smoothing",
    "solver",
    "rtol",
    "atol",
    "max_steps",
    "steps_per_orbit",
    "true_anomaly0_rad",
    "tilt0_rad",
    "tilt_rate0",
    "dtype",
    "early_exit",
    "beads",
)
"""The `RunOptions` fields that `attributes` records, by the same names."""


class MapSettings(NamedTuple):
    """What a grid map was computed with, read back from its attributes (`map_settings`)."""

    params: FormationParams
    situation: int
    options: RunOptions
    collapse_threshold: float


def map_settings(ds, who: str) -> MapSettings:
    """The parameters and run settings of a ``(theta0, omega_ratio)`` map made by
    `ltsf_jax.sweep` or a store (`attributes` read back), so that any of its cells can be
    run again as it was. ``who`` names the caller in the one-line `TypeError` or
    `ValueError` raised for anything else (a paired or parameter sweep included)."""
    if not isinstance(ds, xr.Dataset) or "motion" not in ds or "situation" not in ds.attrs:
        raise TypeError(
            f"{who}: expects a sweep dataset (ltsf_jax.sweep, or a store read by ltsf_jax.open_store), "
            f"got {type(ds).__name__}"
            + (" without the variable 'motion'" if isinstance(ds, xr.Dataset) else "")
        )
    if ds["motion"].dims != ("theta0", "omega_ratio"):
        raise ValueError(
            f"{who}: expects a (theta0, omega_ratio) grid map; this dataset's motion has dims "
            f"{ds['motion'].dims} (a paired or parameter sweep)"
        )
    attrs = ds.attrs
    fields = {f.name for f in dataclasses.fields(FormationParams)}
    stored: dict[str, Any] = {
        k[6:]: read_param(k[6:], v) for k, v in attrs.items() if k.startswith("param_") and k[6:] in fields
    }
    params = FormationParams(**stored)
    kw = {name: attrs[name] for name in OPTION_ATTRS if name in attrs}
    kw |= {"gains": tuple(kw.get("gains", (100.0, 20.0))), "prestretch": bool(kw.get("prestretch", 0))}
    kw["early_exit"] = bool(kw.get("early_exit", 0))
    if "reel" in attrs:  # a reel's schedule, as `reel_attr` wrote it
        kw["reel"] = ReelSchedule(**json.loads(attrs["reel"]))
    return MapSettings(
        params, int(attrs["situation"]), RunOptions(**kw), float(attrs.get("collapse_threshold", 0.95))
    )
