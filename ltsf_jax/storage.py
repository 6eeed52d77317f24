"""Resumable chunked sweep storage: one zarr store laid out on the full grid (issue 8).

A sweep (SPEC §7) over ``theta0 × omega_ratio`` (or paired ``point``\\ s), optionally
times parameter axes (``EA``, ``L0``, ``m``, ``Omega``, ...: `PARAM_ALIASES`), is split
into *chunks*: tiles of the grid that are one compiled batch each. The store holds

- every variable of `ltsf_jax.sweep.sweep` (``motion``, the diagnostics and the final
  state, which has trailing ``body`` and ``axis`` dims) on the full grid, zarr-chunked
  exactly on the tiles, so every chunk is written by one writer into
  its own zarr chunks (safe for concurrent workers without locks);
- ``done``: one ``int8`` flag per chunk (one zarr chunk each), set to 1 only after all
  variables of the chunk are written: a crash or ``kill -9`` mid-chunk leaves the flag 0
  and the chunk is recomputed on the next run (idempotent: same values);
- the settings and parameters as attributes (those of `sweep` plus ``max_steps``,
  ``paired``, ``chunk_tile``, ``param_axes``): reopening a store with other settings,
  grids or parameter values raises a ``ValueError`` that names the first difference.

Unfinished cells read as NaN (floats) and -1 (integer variables, ``motion``). The store
is a plain zarr v3 group readable by ``xarray.open_zarr(path, consolidated=False)`` or
`open_store`. Only local (or shared-filesystem) paths are supported: the template is
created in a temporary directory and renamed into place, so a store is either complete
metadata or absent.

Units: ``theta0`` rad, ``omega_ratio`` = omega0/Omega (1), parameter axes in SI (the
`ltsf_jax.params.FormationParams` field names: kg, m, N, rad/s, m^3/s^2).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import shutil
import uuid
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from . import __version__
from .classify import SOLVE_STATUS_MEANINGS, Motion
from .diagnose import LoopSettings, check_solver, loop_settings
from .dynamics import make_model
from .integrate import check_orbits
from .params import FormationParams
from .situations import get_situation
from .sweep import _STATE_VARIABLES, _VARIABLES, STATE_COORDS, STATE_SHAPE, check_grid

STORE_FORMAT = 4  # 2: with num_rejected_steps; 3: with solver, steps_per_orbit; 4: with the final state

#: Accepted short names of parameter axes -> `FormationParams` field (the dataset dim).
PARAM_ALIASES = {
    "EA": "axial_stiffness_N",
    "L0": "rest_length_m",
    "m": "mass_kg",
    "Omega": "orbit_rate_rad_s",
    "mu": "mu_m3_s2",
}
_PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(FormationParams))
_PARAM_UNITS = {"mass_kg": "kg", "rest_length_m": "m", "axial_stiffness_N": "N", "orbit_rate_rad_s": "rad/s", "mu_m3_s2": "m^3/s^2"}

# Variables and their on-disk dtype / fill value for unfinished cells.
_INT_VARS = {"spin_sign_changes", "num_steps", "num_rejected_steps", "status"}
_DATA_VARS = ("motion",) + tuple(_VARIABLES) + tuple(_STATE_VARIABLES)
_NOT_COMPARED = {"ltsf_jax_version", "note"}  # recorded, not part of the settings


def _dtype(name: str):
    return np.int8 if name == "motion" else np.int64 if name in _INT_VARS else np.float64


def _trailing(name: str) -> tuple[int, ...]:
    """The shape a variable has per run: ``(3, 3)`` for the final state, else ``()``."""
    return STATE_SHAPE if name in _STATE_VARIABLES else ()


def _fill(name: str):
    return np.nan if _dtype(name) is np.float64 else -1


def _jsonable(value):
    """The value as it reads back from zarr attributes (lists, floats, ints, strings)."""
    return json.loads(json.dumps(value))


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """Everything that fixes a stored sweep: grid, parameters, settings and chunk tiles.

    Build it with `SweepSpec.make` (validates and resolves defaults). Fields:

    - ``params``: base `FormationParams` (SI); ``param_axes``: ``((field, values), ...)``
      swept parameters (SI, dataset dims in this order, before the grid dims);
    - ``situation`` (1, 2, 3), ``theta0`` (rad), ``omega_ratio`` (omega0/Omega), ``paired``;
    - ``orbits`` (horizon, orbital periods), ``collapse_threshold`` (fraction of L0),
      ``mother`` (resolved), ``control``, ``prestretch``, ``rtol``, ``atol`` (L0 units),
      ``max_steps`` (resolved);
    - ``tile``: chunk shape over the grid dims (``(n_theta0, n_omega)`` or ``(n_point,)``);
      parameter dims have tile 1. ``batch`` = runs per chunk = product of ``tile``.
    """

    params: FormationParams
    situation: int
    theta0: tuple[float, ...]
    omega_ratio: tuple[float, ...]
    paired: bool
    param_axes: tuple[tuple[str, tuple[float, ...]], ...]
    orbits: float
    collapse_threshold: float
    mother: str
    control: str
    prestretch: bool
    rtol: float
    atol: float
    max_steps: int
    solver: str
    steps_per_orbit: int
    tile: tuple[int, ...]

    @classmethod
    def make(
        cls,
        params: FormationParams,
        situation,
        theta0,
        omega_ratio,
        *,
        param_axes: dict | None = None,
        paired: bool = False,
        orbits: float = 10.0,
        collapse_threshold: float = 0.95,
        mother: str | None = None,
        control: str = "ideal",
        prestretch: bool = False,
        rtol: float = 1e-8,
        atol: float = 1e-9,
        max_steps: int | None = None,
        solver: str = "tsit5",
        steps_per_orbit: int = 1024,
        chunk_size: int = 2048,
    ) -> "SweepSpec":
        """Validate the arguments of `ltsf_jax.distributed.sweep_to_store` into a spec.

        ``param_axes``: ``{name: values}`` with ``name`` a `FormationParams` field or an
        alias of `PARAM_ALIASES` (``"EA"``, ``"L0"``, ``"m"``, ``"Omega"``), values in SI.
        ``chunk_size``: at most this many runs per chunk; the tile is
        ``(max(1, chunk_size // n_omega) theta0 rows, min(chunk_size, n_omega) omegas)``.
        """
        if not isinstance(params, FormationParams):
            raise ValueError(f"params must be a FormationParams, got {type(params).__name__}")
        sit = get_situation(situation)
        th = check_grid("theta0", theta0, open_bound=0.5 * math.pi)
        om = check_grid("omega_ratio", omega_ratio)
        if paired and th.size != om.size:
            raise ValueError(f"paired=True needs theta0 and omega_ratio of equal length, got {th.size} and {om.size}")
        if not (0.0 < float(collapse_threshold) <= 1.0):
            raise ValueError(f"collapse_threshold must be in (0, 1] (a fraction of L0), got {collapse_threshold!r}")
        orbits = check_orbits(orbits)
        try:
            cs = int(chunk_size)
        except (TypeError, ValueError):
            raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}") from None
        if cs < 1 or cs != chunk_size:
            raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
        axes = []
        for name, values in (param_axes or {}).items():
            field = PARAM_ALIASES.get(name, name)
            if field not in _PARAM_FIELDS:
                raise ValueError(f"unknown parameter axis {name!r}; use one of {sorted(PARAM_ALIASES)} or a FormationParams field {_PARAM_FIELDS}")
            if field in dict(axes):
                raise ValueError(f"parameter axis {field!r} given twice")
            vals = check_grid(field, values)
            if np.unique(vals).size != vals.size:
                raise ValueError(f"parameter axis {field!r} has repeated values")
            for v in vals:  # every combination must be a valid FormationParams
                dataclasses.replace(params, **{field: float(v)})
            axes.append((field, tuple(float(v) for v in vals)))
        if paired:
            tile = (min(cs, th.size),)
        else:
            cw = min(cs, om.size)
            tile = (min(th.size, max(1, cs // cw)), cw)
        mother = sit.default_mother if mother is None else mother
        if mother not in ("free", "held"):
            raise ValueError(f"mother must be 'free', 'held' or None, got {mother!r}")
        settings = loop_settings(orbits, rtol=rtol, atol=atol, max_steps=max_steps, solver=solver, steps_per_orbit=steps_per_orbit)
        check_solver(make_model(params.rho, params.kappa, sit, mother=mother, control=control), settings)
        return cls(
            params=params, situation=sit.number, theta0=tuple(float(v) for v in th), omega_ratio=tuple(float(v) for v in om),
            paired=bool(paired), param_axes=tuple(axes), orbits=orbits, collapse_threshold=float(collapse_threshold),
            mother=mother, control=str(control), prestretch=bool(prestretch), rtol=settings.rtol, atol=settings.atol,
            max_steps=settings.max_steps, solver=settings.solver, steps_per_orbit=int(settings.steps_per_orbit), tile=tile,
        )

    def loop_settings(self) -> LoopSettings:
        """The `ltsf_jax.diagnose.LoopSettings` of the spec."""
        return LoopSettings(rtol=self.rtol, atol=self.atol, max_steps=self.max_steps, solver=self.solver, steps_per_orbit=self.steps_per_orbit)

    # --- layout ---------------------------------------------------------------------
    @property
    def grid_dims(self) -> tuple[str, ...]:
        return ("point",) if self.paired else ("theta0", "omega_ratio")

    @property
    def dims(self) -> tuple[str, ...]:
        """Dataset dims of every variable: parameter axes, then the grid."""
        return tuple(name for name, _ in self.param_axes) + self.grid_dims

    @property
    def shape(self) -> tuple[int, ...]:
        grid = (len(self.theta0),) if self.paired else (len(self.theta0), len(self.omega_ratio))
        return tuple(len(v) for _, v in self.param_axes) + grid

    @property
    def chunk_shape(self) -> tuple[int, ...]:
        """zarr chunk shape of the variables: 1 along parameter axes, ``tile`` on the grid."""
        return (1,) * len(self.param_axes) + self.tile

    @property
    def chunk_dims(self) -> tuple[str, ...]:
        """Dims of ``done``: parameter axes, then ``<grid dim>_chunk``."""
        return tuple(name for name, _ in self.param_axes) + tuple(f"{d}_chunk" for d in self.grid_dims)

    @property
    def chunk_grid(self) -> tuple[int, ...]:
        """Number of chunks along each dim."""
        return tuple(math.ceil(n / c) for n, c in zip(self.shape, self.chunk_shape))

    @property
    def n_chunks(self) -> int:
        return math.prod(self.chunk_grid)

    @property
    def batch(self) -> int:
        """Lanes per chunk (edge chunks are padded up to it)."""
        return math.prod(self.tile)

    def chunk_index(self, k: int) -> tuple[int, ...]:
        """Index of chunk ``k`` (C order over `chunk_grid`) in the ``done`` array."""
        if not 0 <= int(k) < self.n_chunks:
            raise ValueError(f"chunk id must be in [0, {self.n_chunks}), got {k!r}")
        return tuple(int(i) for i in np.unravel_index(int(k), self.chunk_grid))

    def chunk_region(self, k: int) -> tuple[slice, ...]:
        """The slices of chunk ``k`` in the full variables."""
        return tuple(slice(i * c, min((i + 1) * c, n)) for i, c, n in zip(self.chunk_index(k), self.chunk_shape, self.shape))

    def chunk_lanes(self, k: int):
        """``(theta0, omega_ratio, rho, kappa, shape)`` of chunk ``k``: 1-D lanes in C order
        over the chunk's region of ``shape`` (rad, 1, r_O/L0, EA/(m Omega^2 L0))."""
        region = self.chunk_region(k)
        n_par = len(self.param_axes)
        replace = {name: vals[region[i].start] for i, (name, vals) in enumerate(self.param_axes)}
        p = dataclasses.replace(self.params, **replace) if replace else self.params
        grid = region[n_par:]
        th, om = np.asarray(self.theta0), np.asarray(self.omega_ratio)
        if self.paired:
            t, w = th[grid[0]], om[grid[0]]
        else:
            T, W = np.meshgrid(th[grid[0]], om[grid[1]], indexing="ij")
            t, w = T.ravel(), W.ravel()
        shape = tuple(s.stop - s.start for s in region)
        return t, w, np.full(t.size, p.rho), np.full(t.size, p.kappa), shape

    # --- metadata -------------------------------------------------------------------
    def attrs(self) -> dict:
        """Dataset attributes: those of `sweep` (swept parameters left out) plus the store's."""
        swept = {name for name, _ in self.param_axes}
        out = {f"param_{f}": float(getattr(self.params, f)) for f in _PARAM_FIELDS if f not in swept}
        out |= {
            "situation": self.situation, "mother": self.mother, "control": self.control, "orbits": self.orbits,
            "collapse_threshold": self.collapse_threshold, "prestretch": int(self.prestretch), "rtol": self.rtol,
            "atol": self.atol, "max_steps": self.max_steps, "solver": self.solver, "steps_per_orbit": self.steps_per_orbit,
            "paired": int(self.paired), "chunk_tile": list(self.tile),
            "param_axes": [name for name, _ in self.param_axes], "ltsf_store_format": STORE_FORMAT,
            "ltsf_jax_version": __version__,
            "note": "classes near a boundary depend on the horizon and the collapse threshold (SPEC §7)",
        }
        return out

    def coords(self) -> dict:
        th, om = np.asarray(self.theta0), np.asarray(self.omega_ratio)
        coords = {name: (name, np.asarray(vals), {"units": _PARAM_UNITS[name], "long_name": f"parameter axis {name}"}) for name, vals in self.param_axes}
        t_attrs = {"units": "rad", "long_name": "initial angle theta0"}
        w_attrs = {"units": "1", "long_name": "initial spin rate omega0/Omega"}
        if self.paired:
            coords |= {"theta0": ("point", th, t_attrs), "omega_ratio": ("point", om, w_attrs)}
        else:
            coords |= {"theta0": ("theta0", th, t_attrs), "omega_ratio": ("omega_ratio", om, w_attrs)}
        return coords

    def template(self) -> xr.Dataset:
        """The empty store as a Dataset (unfinished cells: NaN / -1; ``done`` all 0)."""
        ds = xr.Dataset(coords={k: xr.Variable(*v) for k, v in self.coords().items()})
        for name in _DATA_VARS:
            dims = self.dims + (tuple(STATE_COORDS) if _trailing(name) else ())
            ds[name] = (dims, np.full(self.shape + _trailing(name), _fill(name), dtype=_dtype(name)))
        ds = ds.assign_coords(STATE_COORDS)
        ds["motion"].attrs.update({
            "long_name": "motion class (SPEC §7)",
            "flag_values": [int(m) for m in Motion],
            "flag_meanings": " ".join(m.label.replace("-", "_") for m in Motion),
            "missing_value_note": "-1: chunk not computed yet (see done)",
        })
        for name, (units, long_name) in (_VARIABLES | _STATE_VARIABLES).items():
            ds[name].attrs.update(units=units, long_name=long_name)
        ds["status"].attrs.update(flag_values=[0, 1, 2], flag_meanings=SOLVE_STATUS_MEANINGS)
        ds["done"] = (self.chunk_dims, np.zeros(self.chunk_grid, dtype=np.int8), {
            "long_name": "chunk finished (1) or missing (0)",
            "chunk_tile": list(self.chunk_shape),
        })
        ds.attrs.update(self.attrs())
        return ds

    def encoding(self) -> dict:
        enc = {}
        for name in _DATA_VARS:
            enc[name] = {"chunks": self.chunk_shape + _trailing(name)}
            if _dtype(name) is not np.float64:
                enc[name]["fill_value"] = -1  # zarr fill only: xarray keeps integer dtypes
        enc["done"] = {"chunks": (1,) * len(self.chunk_grid), "fill_value": 0}
        return enc


class ChunkStore:
    """A zarr sweep store on disk for one `SweepSpec` (create with `ChunkStore.open`).

    ``write_chunk(k, results)`` writes chunk ``k`` and then its ``done`` flag;
    ``done_mask()`` / ``pending()`` tell what is left. Many processes may write distinct
    chunks of one store at once (each chunk is its own zarr chunk in every array).
    """

    def __init__(self, path: Path, spec: SweepSpec):
        import zarr

        self.path = Path(path)
        self.spec = spec
        self._group = zarr.open_group(str(self.path), mode="r+")
        self._arrays = {name: self._group[name] for name in _DATA_VARS + ("done",)}

    @classmethod
    def open(cls, path, spec: SweepSpec, *, create: bool = True) -> "ChunkStore":
        """Open the store at ``path`` for ``spec``, creating it when absent (``create``).

        Raises ``ValueError`` when the store was written with other settings, or is not a
        sweep store.
        """
        path = Path(os.fspath(path))
        if not path.exists():
            if not create:
                raise ValueError(f"no sweep store at {path}")
            _create(path, spec)
        check_compatible(path, spec)
        return cls(path, spec)

    def done_mask(self) -> np.ndarray:
        """``bool`` array of shape `SweepSpec.chunk_grid`: chunk finished."""
        arr = self._arrays["done"]
        try:
            return np.asarray(arr[...]) == 1
        except Exception:  # a flag torn by a kill mid-write: read flag by flag, torn = missing
            out = np.zeros(self.spec.chunk_grid, dtype=bool)
            for idx in itertools.product(*(range(n) for n in self.spec.chunk_grid)):
                try:
                    out[idx] = int(arr[idx]) == 1
                except Exception:
                    pass
            return out

    def pending(self) -> list[int]:
        """Ids of the chunks not finished yet, in order."""
        return [int(k) for k in np.flatnonzero(~self.done_mask().ravel())]

    def write_chunk(self, k: int, results: dict[str, np.ndarray]) -> None:
        """Write chunk ``k`` (``results``: flat lanes of each variable, C order over the
        chunk's region; ``motion`` included), then set its ``done`` flag."""
        region = self.spec.chunk_region(k)
        shape = tuple(s.stop - s.start for s in region)
        for name in _DATA_VARS:
            self._arrays[name][region] = np.asarray(results[name], dtype=_dtype(name)).reshape(shape + _trailing(name))
        self._arrays["done"][self.spec.chunk_index(k)] = 1

    def dataset(self) -> xr.Dataset:
        """The store as a lazily loaded `xarray.Dataset` (see `open_store`)."""
        return open_store(self.path)


def _create(path: Path, spec: SweepSpec) -> None:
    """Write the template into a temporary sibling directory, then rename it into place."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            spec.template().to_zarr(str(tmp), mode="w-", encoding=spec.encoding(), consolidated=False, zarr_format=3)
        try:
            os.rename(tmp, path)
        except OSError:
            if not path.exists():
                raise  # someone else created it in between: fine, it is checked next
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _describe(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{v.size} values in [{v.min():.6g}, {v.max():.6g}]" if v.size else "no values"


def check_compatible(path, spec: SweepSpec) -> None:
    """Raise ``ValueError`` naming the first setting in which the store at ``path`` differs
    from ``spec`` (settings, parameters, grid and parameter-axis values, chunk tiles)."""
    import zarr

    try:
        group = zarr.open_group(str(path), mode="r")
        attrs = dict(group.attrs)
    except Exception as err:
        raise ValueError(f"{path} exists but is not a readable zarr store ({err}); remove it or choose another --store path") from None
    found = attrs.get("ltsf_store_format")
    if found != STORE_FORMAT:
        what = "is not an ltsf sweep store" if found is None else f"is an ltsf sweep store of format {found}"
        raise ValueError(f"{path} exists but {what}; this version writes format {STORE_FORMAT}: remove it or choose another path")
    want = _jsonable(spec.attrs())
    diffs = [
        f"{key} = {attrs.get(key, '<absent>')!r} in the store, {want.get(key, '<absent>')!r} in this run"
        for key in sorted(set(want) | set(attrs))
        if key not in _NOT_COMPARED and (key not in attrs or key not in want or attrs[key] != want[key])
    ]
    if diffs:
        raise ValueError(
            f"store {path} was written with different settings: {'; '.join(diffs)}; "
            "rerun with the store's settings or use another store path"
        )
    for name, (_, values, _) in spec.coords().items():
        stored = np.asarray(group[name][...]) if name in group else None
        if stored is None or stored.shape != values.shape or not np.array_equal(stored, values):
            have = "absent" if stored is None else _describe(stored)
            raise ValueError(
                f"store {path} was written with a different {name} grid: {have} in the store, {_describe(values)} in this run; "
                "rerun with the store's grid or use another store path"
            )


def open_store(path) -> xr.Dataset:
    """Open a sweep store as a lazily loaded `xarray.Dataset` (``.load()`` to read it all).

    Same variables and attributes as `ltsf_jax.sweep.sweep` (plus ``done`` and the store
    attributes); cells of unfinished chunks are NaN / -1.
    """
    path = Path(os.fspath(path))
    if not path.exists():
        raise ValueError(f"no sweep store at {path}")
    ds = xr.open_dataset(str(path), engine="zarr", chunks=None, consolidated=False)
    return ds[[v for v in _DATA_VARS + ("done",) if v in ds.data_vars]]


def store_progress(path) -> tuple[int, int]:
    """``(finished chunks, total chunks)`` of the store at ``path``."""
    ds = open_store(path)
    done = np.asarray(ds["done"].values)
    return int((done == 1).sum()), int(done.size)
