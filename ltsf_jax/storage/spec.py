"""`SweepSpec`: everything that fixes a stored sweep, and how its grid is cut into chunks.

A sweep (docs/model.md §7) over ``theta0 × omega_ratio`` (or paired ``point``\\ s),
optionally times parameter axes (``EA``, ``L0``, ``m``, ``Omega``, ...: `PARAM_ALIASES`),
is split into *chunks*: tiles of the grid that are one compiled batch each. Parameter
dims have tile 1, so a chunk lies at one parameter point; its runs pass that point's
``rho = r_O/L0`` and ``kappa = EA/(m Omega^2 L0)`` per lane to the same compiled chunk
function, so a parameter study costs no extra compile.

Units: ``theta0`` rad, ``omega_ratio`` = omega0/Omega (1), parameter axes in SI (the
`ltsf_jax.physics.params.FormationParams` field names: kg, m, N, rad/s, m^3/s^2).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import xarray as xr

from ..analyses import schema
from ..analyses.adaptive import Refinement, as_refinement
from ..core.validation import MAX_SPIN_RATIO, check_fraction, check_grid, check_int
from ..physics.params import ENVIRONMENT, FormationParams
from ..physics.situations import get_situation
from ..solvers.options import RunOptions
from ..solvers.record import RunRecord, on_host, resolve_loop

#: Accepted short names of parameter axes -> `FormationParams` field (the dataset dim).
PARAM_ALIASES = {
    "EA": "axial_stiffness_N",
    "L0": "rest_length_m",
    "m": "mass_kg",
    "Omega": "orbit_rate_rad_s",
    "mu": "mu_m3_s2",
}
PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(FormationParams) if f.name not in ENVIRONMENT)
"""The fields a parameter axis may sweep: the formation's numbers, not the environment's (§13)."""


def default_store_chunk(runs: int) -> int:
    """Runs per chunk of a new store of ``runs``: about a tenth of them, so that an interrupted
    map keeps most of its work, at least 64 and at most 2048 (the compiled batch's cost per
    run flattens out by then)."""
    return int(min(2048, max(64, math.ceil(runs / 10))))


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """Everything that fixes a stored sweep: grid, parameters, settings and chunk tiles.

    Build it with `SweepSpec.make` (validates and resolves defaults). Fields:

    - ``params``: base `FormationParams` (SI); ``param_axes``: ``((field, values), ...)``
      swept parameters (SI, dataset dims in this order, before the grid dims);
    - ``situation`` (1, 2, 3), ``theta0`` (rad), ``omega_ratio`` (omega0/Omega), ``paired``;
    - ``record``: the runs' `ltsf_jax.solvers.record.RunRecord` (the batched loop's
      settings, the step budget sized for the stiffest tether over the parameter axes; its
      model's numbers on the host, `ltsf_jax.solvers.record.on_host`, so that a spec sent
      to a Ray worker unpickles as float64); ``collapse_threshold`` (fraction of L0);
    - ``tile``: chunk shape over the grid dims (``(n_theta0, n_omega)`` or ``(n_point,)``);
      parameter dims have tile 1. ``batch`` = runs per chunk = product of ``tile``.
    - ``refinement``: an adaptive map's `ltsf_jax.analyses.adaptive.Refinement` (``None``:
      every cell); its levels run in batches of ``batch`` cells.
    """

    params: FormationParams
    situation: int
    theta0: tuple[float, ...]
    omega_ratio: tuple[float, ...]
    paired: bool
    param_axes: tuple[tuple[str, tuple[float, ...]], ...]
    record: RunRecord
    collapse_threshold: float
    tile: tuple[int, ...]
    refinement: Refinement | None = None

    @classmethod
    def make(
        cls,
        params: FormationParams,
        situation,
        theta0,
        omega_ratio,
        options: RunOptions | None = None,
        *,
        param_axes: dict | None = None,
        paired: bool = False,
        collapse_threshold: float = 0.95,
        chunk_size: int = 2048,
        refine=None,
        **settings,
    ) -> SweepSpec:
        """Validate the arguments of `ltsf_jax.storage.executors.sweep_to_store` into a spec.

        ``param_axes``: ``{name: values}`` with ``name`` a `FormationParams` field or an
        alias of `PARAM_ALIASES` (``"EA"``, ``"L0"``, ``"m"``, ``"Omega"``), values in SI.
        ``chunk_size``: at most this many runs per chunk; the tile is
        ``(max(1, chunk_size // n_omega) theta0 rows, min(chunk_size, n_omega) omegas)``.
        ``refine``: as in `ltsf_jax.sweep` (a grid without parameter axes).
        """
        if not isinstance(params, FormationParams):
            raise ValueError(f"params must be a FormationParams, got {type(params).__name__}")
        sit = get_situation(situation)
        th = check_grid("theta0", theta0, open_bound=0.5 * math.pi)
        om = check_grid("omega_ratio", omega_ratio, open_bound=MAX_SPIN_RATIO * (1 + 1e-15))
        if paired and th.size != om.size:
            raise ValueError(
                f"paired=True needs theta0 and omega_ratio of equal length, got {th.size} and {om.size}"
            )
        check_fraction("collapse_threshold", collapse_threshold)
        cs = check_int("chunk_size", chunk_size)
        refinement = as_refinement(refine)
        if refinement is not None:
            if paired or param_axes:
                raise ValueError(
                    "refine needs a theta0 x omega_ratio grid without parameter axes (one adaptive map per "
                    "parameter point)"
                )
            refinement.stride((th.size, om.size))
        axes = []
        if param_axes and params.perturbed:
            raise ValueError(
                "parameter axes need a Kepler frame (each lane carries one rho and kappa); under J2 or drag "
                "(docs/model.md §13) O's orbit is integrated once per parameter point: one sweep per value"
            )
        if param_axes and params.ratios is not None:
            raise ValueError(
                "parameter axes need equal bodies and tethers (each lane carries one rho and kappa); for an "
                "asymmetric formation sweep a ratio with ltsf_jax.ratio_sweep, one sweep per value"
            )
        for name, values in (param_axes or {}).items():
            field = PARAM_ALIASES.get(name, name)
            if field not in PARAM_FIELDS:
                raise ValueError(
                    f"unknown parameter axis {name!r}; use one of {sorted(PARAM_ALIASES)} or a "
                    f"FormationParams field {PARAM_FIELDS}"
                )
            if field == "eccentricity":
                raise ValueError(
                    "eccentricity cannot be a parameter axis (a sweep's runs share one orbit of O); "
                    "run one sweep per eccentricity"
                )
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
        names = [name for name, _ in axes]
        kappas = [
            dataclasses.replace(params, **dict(zip(names, combo))).kappa
            for combo in itertools.product(*(v for _, v in axes))
        ]
        record = on_host(
            resolve_loop(params, sit, options, settings, kappa=kappas, collapse_threshold=collapse_threshold)
        )
        return cls(
            params=params,
            situation=sit.number,
            theta0=tuple(float(v) for v in th),
            omega_ratio=tuple(float(v) for v in om),
            paired=bool(paired),
            param_axes=tuple(axes),
            record=record,
            collapse_threshold=float(collapse_threshold),
            tile=tile,
            refinement=refinement,
        )

    # --- layout ---------------------------------------------------------------------
    @property
    def dims(self) -> tuple[str, ...]:
        """Dataset dims of every variable: parameter axes, then the grid."""
        return schema.grid_dims(self.paired, self.param_axes)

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
        n_par = len(self.param_axes)
        return self.dims[:n_par] + tuple(f"{d}_chunk" for d in self.dims[n_par:])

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
        return tuple(
            slice(i * c, min((i + 1) * c, n))
            for i, c, n in zip(self.chunk_index(k), self.chunk_shape, self.shape)
        )

    def cell_lanes(self, flat: np.ndarray):
        """``(theta0, omega_ratio, rho, kappa)`` of the grid cells ``flat`` (C order; a grid
        without parameter axes)."""
        rows, cols = np.unravel_index(np.asarray(flat), self.shape)
        n = rows.size
        t, w = np.asarray(self.theta0)[rows], np.asarray(self.omega_ratio)[cols]
        return t, w, np.full(n, self.params.rho), np.full(n, self.params.kappa)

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
        """Dataset attributes: those of `ltsf_jax.sweep` (`ltsf_jax.analyses.schema.attributes`)."""
        return schema.attributes(
            self.record,
            collapse_threshold=self.collapse_threshold,
            paired=self.paired,
            param_axes=self.param_axes,
            refinement=None if self.refinement is None else self.refinement.attrs(),
        )

    def coords(self) -> dict[str, xr.Variable]:
        """The dataset's coordinates (`ltsf_jax.analyses.schema.grid_coords`)."""
        return schema.grid_coords(self.theta0, self.omega_ratio, self.paired, self.param_axes)
