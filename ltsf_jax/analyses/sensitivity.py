"""How the taut boundary moves: parameter sensitivities of a critical value, and the
boundary as a curve over ``theta0`` (docs/model.md §7.1).

Both work on the smooth indicator of `ltsf_jax.analyses.boundary`, whose root (the taut
boundary) is smooth in the parameters where the motion is taut: the implicit-function
theorem gives ``d omega_c / dp`` from two forward derivatives, and continuation in
``theta0`` follows the root from one Newton solve to the next.
"""

from __future__ import annotations

import math
from typing import cast

import jax.numpy as jnp
import numpy as np
import xarray as xr

from ..core.validation import check_choice, check_grid
from ..physics.dynamics import require_symmetric
from ..physics.params import FormationParams, one_value
from ..solvers.options import RunOptions
from .boundary import BOUNDARIES, indicator_jvp, omega_indicator
from .critical import BoundarySearch, ClassLine
from .search import SearchOptions, search_record, split_settings
from .taut import newton_in_bracket

SENSITIVITY_PARAMETERS = ("axial_stiffness_N", "rest_length_m", "mass_kg", "orbit_rate_rad_s")


def _internal_derivatives(params: FormationParams) -> dict[str, tuple[float, float]]:
    """``(d rho/dp, d kappa/dp)`` for ``rho = (mu/Omega^2)^(1/3)/L0``, ``kappa = EA/(m Omega^2 L0)``."""
    rho, kappa = params.rho, params.kappa
    EA, L0, m = (one_value(getattr(params, n), n) for n in ("axial_stiffness_N", "rest_length_m", "mass_kg"))
    return {
        "axial_stiffness_N": (0.0, kappa / EA),
        "rest_length_m": (-rho / L0, -kappa / L0),
        "mass_kg": (0.0, -kappa / m),
        "orbit_rate_rad_s": (
            -2.0 / 3.0 * rho / params.orbit_rate_rad_s,
            -2.0 * kappa / params.orbit_rate_rad_s,
        ),
    }


def critical_sensitivities(
    params: FormationParams,
    situation,
    root: BoundarySearch,
    options: RunOptions | None = None,
    search: SearchOptions | None = None,
    **settings,
) -> dict[str, float]:
    """``d|omega_c/Omega| / dp`` for ``p`` in EA, L0, m, Omega by the implicit-function theorem.

    ``g(omega_c(p), p) = 0`` gives ``d omega_c/dp = -(dg/dp)/(dg/d omega)``; the
    derivatives of the indicator come from ``jax.jvp`` through the solve, ``p`` enters only
    through ``rho`` and ``kappa``. Units: per N, per m, per kg, per rad/s. ``root`` must be
    a gradient result of `ltsf_jax.analyses.taut.critical_omega` converged by residual
    (``converged_by == "residual"``: a root of ``g``, not a bracket shrunk across a jump)
    with the same ``options`` and ``search`` (its ``theta0``, ``sign`` and ``indicator``)
    or keywords ``**settings``.
    """
    if root.method != "gradient" or not root.converged or root.converged_by != "residual":
        raise ValueError(
            "critical_sensitivities needs a gradient search converged by residual (the implicit-function "
            "theorem needs a "
            f"smooth root); got method={root.method!r}, converged_by={root.converged_by!r}"
            + (f": {root.note}" if root.note else "")
        )
    require_symmetric(
        params, "critical_sensitivities", "its derivatives are with respect to one m, L0 and EA"
    )
    if params.perturbed:
        raise ValueError(
            "critical_sensitivities differentiates with respect to rho and kappa, and under J2 or drag "
            "(docs/model.md §13) Omega and L0 also set O's integrated orbit, which it does not follow"
        )
    search, run = split_settings(search, settings)
    record = search_record(params, situation, options, run, search, prestretch=True)
    indicator = search.indicator.for_run(record)
    tau1 = jnp.asarray(record.tau1)
    sign, w = search.sign, search.sign * root.value
    grads = [
        float(
            indicator_jvp(
                record.model, search.theta0, w, jnp.asarray(t, float), root.boundary, tau1, indicator
            )[1]
        )
        for t in ((1, 0, 0), (0, 1, 0), (0, 0, 1))
    ]
    g_w, g_rho, g_kappa = grads
    return {
        name: -sign * (g_rho * dr + g_kappa * dk) / g_w
        for name, (dr, dk) in _internal_derivatives(params).items()
    }


def boundary_curve(
    params: FormationParams,
    situation,
    boundary: str,
    theta0,
    options: RunOptions | None = None,
    search: SearchOptions | None = None,
    *,
    start: float | None = None,
    **settings,
) -> xr.Dataset:
    """The taut boundary ``|omega_c/Omega|(theta0)`` by continuation (`ltsf_jax.analyses.boundary`).

    Walks the sorted ``theta0`` values (rad, inside ``(-pi/2, pi/2)``) outward from the one
    nearest 0, each Newton iteration started from its neighbour's root inside a bracket
    ``± search.step`` that is widened until the indicator changes sign. ``start`` seeds that
    first point (default: the middle of the class bracket on a scan of step ``search.step``
    there). Returns an `xarray.Dataset` over ``theta0`` with ``omega_c``
    (``|omega0/Omega|``), ``g`` (the indicator there), ``converged_by``, ``converged`` (by
    residual) and ``iterations``. Only roots converged by residual (``|g| < gtol``) are used:
    ``omega_c`` is NaN elsewhere, and each direction stops at the first point without one (a
    bracket shrunk across a jump of ``g``, or no sign change near the guess: the taut
    boundary has ended or jumped). ``options``, ``search`` (its ``sign``, ``step``,
    ``xtol``, ``gtol``, ``max_iter``, ``indicator`` and the seed's ``collapse_threshold``)
    and ``**settings``: as in `ltsf_jax.critical_omega`.
    """
    check_choice("boundary", boundary, BOUNDARIES)
    th = np.sort(check_grid("theta0", theta0, open_bound=0.5 * math.pi))
    search, run = split_settings(search, settings)
    record = search_record(params, situation, options, run, search, prestretch=True)
    indicator = search.indicator.for_run(record)
    model, sign, width = record.model, search.sign, search.step
    xtol, gtol, max_iter = search.xtol, search.gtol, search.max_iter
    tau1 = jnp.asarray(record.tau1)
    center = int(np.argmin(np.abs(th)))  # continuation runs outward from the theta0 nearest 0
    if start is None:
        line = ClassLine(record, search.replace(theta0=float(th[center])))
        line.coarse(0.0, 6.0, width)
        first, last = line.extremes(boundary)
        bracket = first if boundary == "pendulum" else last
        if bracket is None:
            raise ValueError(
                f"no {boundary} class change for |omega0/Omega| in [0, 6] at theta0 = {th[center]:.4f}: "
                "give start"
            )
        start = cast(float, 0.5 * (bracket[0] + bracket[1]))  # a NumPy float64 (a float)
    values = np.full(th.size, np.nan)
    residuals = np.full(th.size, np.nan)
    converged_by = np.full(th.size, "", dtype=object)
    iterations = np.zeros(th.size, int)
    inward = -1.0 if boundary == "pendulum" else 1.0  # direction of the regular side

    def solve(t0, guess):
        f = omega_indicator(model, float(t0), sign, boundary, tau1, indicator)
        regular, other, w = guess + inward * width, guess - inward * width, width
        for _ in range(8):
            if f(regular)[0] > 0 and not f(other)[0] > 0:
                return newton_in_bracket(f, regular, other, xtol, gtol, max_iter)
            w *= 2.0
            regular, other = max(guess + inward * w, 0.0), max(guess - inward * w, 0.0)
        return None  # no sign change near the guess: the boundary has ended

    for branch in (range(center, th.size), range(center - 1, -1, -1)):
        guess = float(start) if branch.start == center else values[center]
        for k in branch:
            if not math.isfinite(guess):
                break
            found = solve(th[k], guess)
            if found is None:
                converged_by[k] = "no sign change"
                break
            x, residuals[k], iterations[k], converged_by[k], _ = found
            if converged_by[k] != "residual":
                break
            values[k] = guess = x
    return xr.Dataset(
        {
            "omega_c": (
                "theta0",
                values,
                {"units": "1", "long_name": f"{boundary} taut boundary |omega0/Omega|"},
            ),
            "converged": (
                "theta0",
                converged_by == "residual",
                {"long_name": "a root converged by residual"},
            ),
            "g": ("theta0", residuals, {"long_name": "indicator at the last Newton iterate"}),
            "converged_by": (
                "theta0",
                converged_by.astype(str),
                {"long_name": "residual (a root) / bracket (a jump) / no sign change / ''"},
            ),
            "iterations": ("theta0", iterations),
        },
        coords={"theta0": ("theta0", th, {"units": "rad"})},
        attrs={
            "situation": record.situation.number,
            "boundary": boundary,
            "sign": int(sign),
            "orbits": float(record.options.orbits),
        },
    )
