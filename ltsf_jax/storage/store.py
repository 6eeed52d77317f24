"""Resumable sweep stores: one zarr store laid out on the full grid of a `SweepSpec`.

The store holds every variable of `ltsf_jax.sweep` (`ltsf_jax.analyses.schema`) on the
full grid, zarr-chunked exactly on the spec's tiles, so every chunk is written by one
writer into its own zarr chunks (safe for concurrent workers without locks), and
``done``: one ``int8`` flag per chunk (one zarr chunk each), set to 1 only after all
variables of the chunk are written. A crash or ``kill -9`` mid-chunk leaves the flag 0
and the chunk is recomputed on the next run (idempotent: same values). Reopening a
store with other settings, grids or parameter values raises a ``ValueError`` that names
the first difference.

The dataset's attributes are the sweep's, so a finished store opens equal to the
in-memory `ltsf_jax.sweep` of the same grid (`open_store`, then ``drop_vars("done")``);
the store's own bookkeeping (format, chunk tile) sits in the attributes of ``done``.
Unfinished cells read as NaN (floats) and -1 (integer variables, ``motion``). The store
is a plain zarr v3 group with consolidated metadata (written once, when it is created: the
chunks only fill its arrays), readable by ``xarray.open_zarr(path)``. Only
local (or shared-filesystem) paths are supported: the template is created in a
temporary directory and renamed into place, so a store is either complete metadata or
absent.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import uuid
import warnings
from pathlib import Path
from typing import cast

import numpy as np
import xarray as xr
import zarr

from ..analyses import schema
from ..core.resources import check_fits_on_disk
from .spec import SweepSpec

# 2: num_rejected_steps; 3: solver, steps_per_orbit; 4: the final state;
# 5: the sweep's attributes, bookkeeping on `done`; 6: max_tilt and the start's tilt;
# 7: computed, early_exit, adaptive maps; 8: beads (tethers with mass)
STORE_FORMAT = 8
DATA_VARS = tuple(schema.VARIABLES)
_NOT_COMPARED = {"ltsf_jax_version", "note"}  # recorded, not part of the settings


def _jsonable(value):
    """The value as it reads back from zarr attributes (lists, floats, ints, strings)."""
    return json.loads(json.dumps(value))


class StoreMismatch(ValueError):
    """A store written with other settings than this run's.

    ``differences``: ``(setting, in the store, in this run)`` for each setting that
    differs, named as in the store's attributes (``orbits``, ``rtol``, ...;
    ``chunk_size``, ``theta0``, ``omega_ratio`` for the tiles and grids).
    """

    def __init__(self, path, differences: list[tuple[str, object, object]]):
        self.path, self.differences = path, differences
        said = "; ".join(f"{k} = {a!r} in the store, {b!r} in this run" for k, a, b in differences)
        super().__init__(
            f"store {path} was written with different settings: {said}; "
            "rerun with the store's settings or use another store path"
        )


def metadata(spec: SweepSpec) -> xr.Dataset:
    """The store's coordinates, attributes and ``done`` flags (all 0), without its data
    variables, which `_create` makes empty (unfinished cells read NaN / -1) without
    allocating them."""
    ds = xr.Dataset(coords=spec.coords(), attrs=spec.attrs())
    ds["done"] = (
        spec.chunk_dims,
        np.zeros(spec.chunk_grid, dtype=np.int8),
        {
            "long_name": "chunk finished (1) or missing (0)",
            "chunk_tile": list(spec.tile),
            "ltsf_store_format": STORE_FORMAT,
            "missing_value_note": "cells of chunks not done read NaN (floats) or -1 (integers, motion)",
        },
    )
    return ds


class ChunkStore:
    """A zarr sweep store on disk for one `SweepSpec` (create with `ChunkStore.open`).

    ``write_chunk(k, results)`` writes chunk ``k`` and then its ``done`` flag;
    ``done_mask()`` / ``pending()`` tell what is left. Many processes may write distinct
    chunks of one store at once (each chunk is its own zarr chunk in every array).
    """

    def __init__(self, path: Path, spec: SweepSpec):
        self.path = Path(path)
        self.spec = spec
        self._group = zarr.open_group(str(self.path), mode="r+")
        self._arrays = {name: cast(zarr.Array, self._group[name]) for name in DATA_VARS + ("done",)}

    @classmethod
    def open(cls, path, spec: SweepSpec, *, create: bool = True) -> ChunkStore:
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
                    out[idx] = int(cast(np.integer, arr[idx])) == 1  # one flag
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
        for name in DATA_VARS:
            self._arrays[name][region] = np.asarray(
                results[name], dtype=schema.VARIABLES[name].dtype
            ).reshape(shape + schema.per_run_shape(name))
        self._arrays["done"][self.spec.chunk_index(k)] = 1

    # --- cells of an adaptive map (written by one process: the driver) -------------------
    def _coords(self, flat: np.ndarray, name: str) -> tuple:
        """zarr coordinates of the grid cells ``flat`` (C order) in variable ``name``."""
        rows, cols = np.unravel_index(np.asarray(flat), self.spec.shape)
        trailing = schema.per_run_shape(name)
        if not trailing:
            return rows, cols
        k = (slice(None),) + (None,) * len(trailing)
        extra = tuple(
            np.arange(n)[(None,) * (1 + i) + (slice(None),) + (None,) * (len(trailing) - 1 - i)]
            for i, n in enumerate(trailing)
        )
        return (rows[k], cols[k]) + extra

    def computed_cells(self, flat: np.ndarray) -> np.ndarray:
        """Which of the cells ``flat`` hold a computed run (``computed == 1``)."""
        return np.asarray(self._arrays["computed"].vindex[self._coords(flat, "computed")]) == 1

    def read_cells(self, flat: np.ndarray, names) -> dict[str, np.ndarray]:
        """The variables ``names`` of the cells ``flat``."""
        return {name: np.asarray(self._arrays[name].vindex[self._coords(flat, name)]) for name in names}

    def write_cells(self, flat: np.ndarray, results: dict[str, np.ndarray]) -> None:
        """Write the runs of the cells ``flat`` (every variable), ``computed`` last: a cell
        counts as computed only once all its variables are in (a kill in between: recomputed)."""
        for name in DATA_VARS:
            if name != "computed":
                value = np.asarray(results[name], dtype=schema.VARIABLES[name].dtype)
                self._arrays[name].vindex[self._coords(flat, name)] = value
        self._arrays["computed"].vindex[self._coords(flat, "computed")] = np.ones(np.size(flat), np.int8)

    def finish_adaptive(self, motion: np.ndarray, computed: np.ndarray) -> None:
        """The filled cells' classes and ``computed = 0``, then every ``done`` flag."""
        self._arrays["motion"][...] = motion.astype(np.int8)
        self._arrays["computed"][...] = computed.astype(np.int8)
        self._arrays["done"][...] = np.ones(self.spec.chunk_grid, np.int8)

    def dataset(self) -> xr.Dataset:
        """The store as a lazily loaded `xarray.Dataset` (see `open_store`)."""
        return open_store(self.path)


def _create(path: Path, spec: SweepSpec) -> None:
    """Write the store's metadata into a temporary sibling folder, then rename it into
    place; the data variables are empty zarr arrays (no chunk is written until computed)."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    try:
        os.mkdir(tmp)
    except OSError as err:
        raise ValueError(f"store {path}: cannot be created ({err.strerror or err})") from None
    try:
        check_fits_on_disk(math.prod(spec.shape), tmp, f"store {path}")
    except ValueError:
        os.rmdir(tmp)
        raise
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            metadata(spec).to_zarr(
                str(tmp),
                mode="w",
                encoding={"done": {"chunks": (1,) * len(spec.chunk_grid), "fill_value": 0}},
                consolidated=False,
                zarr_format=3,
            )
        group = zarr.open_group(str(tmp), mode="r+")
        # xarray files coordinates that are not a dim's own (paired points' theta0, omega_ratio)
        # under the group while it has no variable; they belong to each variable, as xarray writes them
        shared = group.attrs.asdict().get("coordinates")
        if shared is not None:
            del group.attrs["coordinates"]
        for name, var in schema.VARIABLES.items():
            trailing = schema.per_run_shape(name)
            group.create_array(
                name,
                shape=spec.shape + trailing,
                chunks=spec.chunk_shape + trailing,
                dtype=var.dtype,
                fill_value=schema.fill_value(name),
                dimension_names=schema.variable_dims(name, spec.dims),
                attributes=schema.variable_attrs(name) | ({"coordinates": shared} if shared else {}),
            )
        with (
            warnings.catch_warnings()
        ):  # zarr 3 notes that consolidated metadata is an extension of its format
            warnings.simplefilter("ignore", UserWarning)
            zarr.consolidate_metadata(
                str(tmp)
            )  # the metadata is final: chunks fill the arrays, flags the done array
        try:
            os.rename(tmp, path)
        except OSError:
            if not path.exists():
                raise  # someone else created it in between: fine, it is checked next
    except OSError as err:
        raise ValueError(f"store {path}: cannot be created ({err.strerror or err})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _describe(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{v.size} values in [{v.min():.6g}, {v.max():.6g}]" if v.size else "no values"


def check_compatible(path, spec: SweepSpec) -> None:
    """Raise ``ValueError`` naming the first setting in which the store at ``path`` differs
    from ``spec`` (settings, parameters, grid and parameter-axis values, chunk tiles)."""
    try:
        group = zarr.open_group(
            str(path), mode="r", use_consolidated=False
        )  # each array's own metadata, as it is
        attrs = dict(group.attrs)
        done_attrs = dict(group["done"].attrs) if "done" in group else {}
    except Exception as err:
        raise ValueError(
            f"{path} exists but is not a readable zarr store ({err}); remove it or choose another --store "
            "path"
        ) from None
    found = done_attrs.get("ltsf_store_format", attrs.get("ltsf_store_format"))
    if found != STORE_FORMAT:
        what = "is not an ltsf sweep store" if found is None else f"is an ltsf sweep store of format {found}"
        raise ValueError(
            f"{path} exists but {what}; this version writes format {STORE_FORMAT}: remove it or choose "
            "another path"
        )
    want = _jsonable(spec.attrs())
    differences: list[tuple[str, object, object]] = [
        (key, attrs.get(key, "<absent>"), want.get(key, "<absent>"))
        for key in sorted(set(want) | set(attrs))
        if key not in _NOT_COMPARED and (key not in attrs or key not in want or attrs[key] != want[key])
    ]
    tile = cast("list[int] | None", done_attrs.get("chunk_tile"))  # as _create wrote it
    if tile != list(spec.tile):
        differences.append(("chunk_size", math.prod(tile or [0]), spec.batch))
    for name, var in spec.coords().items():
        if name in schema.STATE_COORDS:
            continue
        values = var.values
        stored = np.asarray(cast(zarr.Array, group[name])[...]) if name in group else None
        if stored is None or stored.shape != values.shape or not np.array_equal(stored, values):
            differences.append(
                (f"{name} grid", "absent" if stored is None else _describe(stored), _describe(values))
            )
    if differences:
        raise StoreMismatch(path, differences)


def stored_chunk_size(path) -> int | None:
    """The runs per chunk of the sweep store at ``path`` (``None`` if there is none)."""
    try:
        done = zarr.open_group(str(path), mode="r", use_consolidated=False)["done"]
        tile = cast("list[int] | None", done.attrs.get("chunk_tile"))
    except Exception:  # noqa: BLE001 - no store, or not a sweep store: the caller decides
        return None
    return math.prod(tile) if tile else None


def open_store(path) -> xr.Dataset:
    """Open a sweep store as a lazily loaded `xarray.Dataset` (``.load()`` to read it all).

    Same variables and attributes as `ltsf_jax.sweep` (plus ``done`` and the store
    attributes); cells of unfinished chunks are NaN / -1.
    """
    path = Path(os.fspath(path))
    if not path.exists():
        raise ValueError(f"no sweep store at {path}")
    try:
        ds = xr.open_dataset(str(path), engine="zarr", chunks=None, consolidated=True)
    except (KeyError, ValueError):  # a store written before its metadata was consolidated
        ds = xr.open_dataset(str(path), engine="zarr", chunks=None, consolidated=False)
    return ds[[v for v in DATA_VARS + ("done",) if v in ds.data_vars]]


def store_progress(path) -> tuple[int, int]:
    """``(finished chunks, total chunks)`` of the store at ``path``."""
    ds = open_store(path)
    done = np.asarray(ds["done"].values)
    return int((done == 1).sum()), int(done.size)


def store_runs(path) -> tuple[int, int]:
    """``(finished runs, total runs)`` of the store at ``path``: the cells whose class is written."""
    motion = np.asarray(open_store(path)["motion"].values)
    return int((motion >= 0).sum()), int(motion.size)
