"""Sweeps over an asymmetric formation's ratios (docs/model.md §9.2) as well as over the starts.

`ratio_params` sets one of the ratios ``m0/m1``, ``m2/m1``, ``L2/L1``, ``EA2/EA1`` of a
`FormationParams` (S1 and its tether S0-S1 stay as they are); `ratio_sweep` runs
`ltsf_jax.sweep` at each value of one ratio and stacks the maps along a labelled dim of
that name; `ratio_critical_values` gives the critical values on one line ``theta0 =
const`` at each value (`ltsf_jax.critical_values`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from ..core.validation import check_choice, check_grid
from ..physics.params import RATIOS, FormationParams
from .critical import CriticalResult, critical_values
from .sweep import sweep

RATIO_LABELS = {
    "m0_over_m1": "m0/m1",
    "m2_over_m1": "m2/m1",
    "L2_over_L1": "L2/L1",
    "EA2_over_EA1": "EA2/EA1",
}
RATIO_FIELDS = {
    "m0_over_m1": "mass_kg",
    "m2_over_m1": "mass_kg",
    "L2_over_L1": "rest_length_m",
    "EA2_over_EA1": "axial_stiffness_N",
}
"""The `FormationParams` field each ratio changes."""


def ratio_params(params: FormationParams, ratio: str, value: float) -> FormationParams:
    """``params`` with ``ratio`` (one of `ltsf_jax.physics.params.RATIOS`) set to ``value``,
    by changing ``m0``, ``m2``, ``L2`` or ``EA2``; the other bodies and tethers keep theirs."""
    check_choice("ratio", ratio, RATIOS)
    value = float(check_grid(ratio, [value])[0])
    (m0, m1, m2), (L1, _), (E1, _) = params.masses_kg, params.rest_lengths_m, params.axial_stiffnesses_N
    change = {
        "m0_over_m1": dict(mass_kg=(value * m1, m1, m2)),
        "m2_over_m1": dict(mass_kg=(m0, m1, value * m1)),
        "L2_over_L1": dict(rest_length_m=(L1, value * L1)),
        "EA2_over_EA1": dict(axial_stiffness_N=(E1, value * E1)),
    }[ratio]
    return dataclasses.replace(params, **change)


def ratio_sweep(
    params: FormationParams,
    situation,
    ratio: str,
    values,
    theta0,
    omega_ratio,
    options=None,
    *,
    progress: bool = True,
    **kwargs,
) -> xr.Dataset:
    """`ltsf_jax.sweep` over ``(theta0, omega_ratio)`` at each value of ``ratio``.

    **Returns:** the maps stacked along a dim named ``ratio`` (e.g. ``m0_over_m1``) with
    the values as its coordinate; the attributes are those of the first map, with the
    parameter the ratio changes recorded per value (``param_<field>`` dropped, the values
    in the coordinate) and ``ratio_axis`` naming the dim. ``options``, ``**kwargs``: as in
    `ltsf_jax.sweep`. The values of an asymmetric formation share one compiled program
    (the ratios are arrays of the model); a value at which every body and tether is equal
    runs the paper's formation's own program, compiled once more.
    """
    check_choice("ratio", ratio, RATIOS)
    vals = check_grid(ratio, values)
    maps = [
        sweep(
            ratio_params(params, ratio, v), situation, theta0, omega_ratio, options, progress=False, **kwargs
        )
        for v in tqdm(vals, desc=f"{RATIO_LABELS[ratio]} sweep", unit="map", disable=not progress)
    ]
    ds = xr.concat(
        [m.drop_attrs(deep=False) for m in maps],
        dim=xr.Variable(ratio, vals, {"units": "1", "long_name": f"ratio {RATIO_LABELS[ratio]}"}),
    )
    attrs = {k: v for k, v in maps[0].attrs.items() if k != f"param_{RATIO_FIELDS[ratio]}"}
    return ds.assign_attrs(attrs | {"ratio_axis": ratio})


def ratio_critical_values(
    params: FormationParams, situation, ratio: str, values, options=None, search=None, **settings
) -> list[CriticalResult]:
    """`ltsf_jax.critical_values` at each value of ``ratio`` (``options``, ``search`` and the
    keywords as there: ``theta0``, ``sign``, ``tol``, ...)."""
    check_choice("ratio", ratio, RATIOS)
    return [
        critical_values(ratio_params(params, ratio, v), situation, options, search, **settings)
        for v in np.asarray(check_grid(ratio, values))
    ]
