"""Batched sweeps over initial conditions: the motion-class domains of SPEC §7.

`sweep` runs the one-sample diagnostic loop of `ltsf_jax.diagnose` on lanes fed from a
queue (`ltsf_jax.diagnose.run_queue`), over chunks of a fixed size (one compile per
chunk size; the last chunk is padded), with a tqdm progress bar over chunks, and returns a labelled `xarray.Dataset`: dims
``theta0`` × ``omega_ratio`` (grid) or ``point`` (paired points), the class ``motion``
and the diagnostics as variables (the state where each run ended too), parameters and
settings as attributes. Memory per lane is a few scalars; no trajectory is stored.

Save and load: ``ds.to_zarr("map.zarr")`` / ``xarray.open_zarr("map.zarr")`` (or
``to_netcdf``).
"""

from __future__ import annotations

import dataclasses
import math
import os
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from . import __version__
from .backend import cpu_tuned_jit
from .classify import SOLVE_STATUS_MEANINGS, Diagnostics, Motion, classify
from .diagnose import LoopSettings, check_solver, loop_settings, run_queue
from .dynamics import make_model
from .initial import initial_full
from .integrate import check_orbits
from .params import FormationParams
from .situations import get_situation

_VARIABLES = {
    "min_distance_01": ("1", "minimum distance S0-S1 over L0"),
    "min_distance_02": ("1", "minimum distance S0-S2 over L0"),
    "max_abs_angle": ("rad", "maximum of |alpha(t)| (unwrapped)"),
    "angle_min": ("rad", "minimum of the unwrapped angle alpha"),
    "angle_max": ("rad", "maximum of the unwrapped angle alpha"),
    "total_rotation": ("rad", "alpha(T) - alpha(0)"),
    "spin_sign_changes": ("1", "number of sign changes of alpha'"),
    "slack_fraction": ("1", "fraction of the horizon with a slack tether"),
    "jacobi_drift": ("Omega^2 L0^2", "max |J(t) - J(0)| per unit mass"),
    "num_steps": ("1", "accepted steps"),
    "num_rejected_steps": ("1", "rejected step tries"),
    "status": ("1", "solver status code"),
    "final_time": ("rad", "Omega t at the end of the run: the horizon, or the last accepted step of a failed solve"),
}
#: Per-run variables over (body, axis) as well: the state at ``final_time``, orbital frame.
_STATE_VARIABLES = {
    "final_position": ("1", "position at final_time over L0"),
    "final_velocity": ("1", "velocity at final_time over Omega L0"),
}
STATE_COORDS = {  # variable-length strings: zarr v3 specifies them (fixed-length ones warn)
    "body": np.array(["S0", "S1", "S2"], dtype=object),
    "axis": np.array(["x", "y", "z"], dtype=object),
}
STATE_SHAPE = tuple(len(v) for v in STATE_COORDS.values())  # (3, 3): the per-run shape of those variables


def check_grid(name: str, values, *, open_bound: float | None = None) -> np.ndarray:
    """A finite, non-empty 1-D float array; optionally inside ``(-open_bound, open_bound)``."""
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values, got {arr[~np.isfinite(arr)][:3]} ...")
    if open_bound is not None and np.any(np.abs(arr) >= open_bound):
        raise ValueError(f"{name} must lie in the open interval (-{open_bound:.6g}, {open_bound:.6g}), got values up to {np.abs(arr).max():.6g}")
    return arr


def default_chunk_size() -> int:
    """Runs per compiled batch: 8192 on a CPU (a progress tick every ~6 s per orbit on 2
    cores; measured 17 % faster than 2048, whose queues idle longer at their ends), 65536
    on an accelerator (enough lanes to fill it)."""
    return 8192 if jax.default_backend() == "cpu" else 65536


def host_threads(devices, runs: int) -> int:
    """Concurrent slices per device for a chunk of ``runs``: on a CPU host, the cores this
    process may use divided among the ``devices``, but no slice under 2 runs (measured:
    a one-run slice compiles to a program whose results differ from a batch's in the
    last bits); 1 on an accelerator (one slice fills it)."""
    if jax.default_backend() != "cpu":
        return 1
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)  # (macOS: no affinity)
    cores = max(1, usable // len(devices))
    return max(1, min(cores, runs // (2 * len(devices))))


def dispatch_chunk(model, lanes, tau1: float, prestretch: bool, settings: LoopSettings, devices=None, threads: int = 1) -> dict[str, np.ndarray]:
    """Run one chunk on ``devices``, ``threads`` slices per device (see `host_threads`).

    Slice ``i`` of ``k`` takes every ``k``-th lane from lane ``i`` (the chunk comes sorted
    by expected length, so each slice gets its share of long and short runs). Every slice
    runs the same one-device executable, so the results do not depend on the placement.
    On a CPU the slices run in concurrent threads, one core each: XLA spreads the small
    kernels of *one* loop over the cores at a high synchronisation cost (measured: 1.7x
    the time of two concurrent loops). ``lanes``: ``(theta0, omega_ratio, rho, kappa)``
    of equal length, a multiple of ``len(devices) * threads``; ``devices=None``: the
    default device. Returns the `Diagnostics` fields as NumPy arrays, in lane order.
    """
    devices = (jax.devices()[0],) if devices is None else tuple(devices)
    k = len(devices) * int(threads)
    dyn, static = eqx.partition(model, eqx.is_array)

    def run(i):
        dev = devices[i % len(devices)]
        if len(devices) == 1 and dev == jax.devices()[0]:
            put = jnp.asarray  # uncommitted arrays: one shared compile
        else:
            put = lambda a: jax.device_put(jnp.asarray(a), dev)
        lane_model = eqx.combine(jax.tree.map(put, dyn), static)
        out = _run_chunk(lane_model, *(put(a[i::k]) for a in lanes), put(tau1), prestretch, settings)
        return {f.name: np.asarray(getattr(out, f.name)) for f in dataclasses.fields(Diagnostics)}

    if k == 1:
        return run(0)
    with ThreadPoolExecutor(k) as pool:
        parts = list(pool.map(run, range(k)))
    return {f: np.stack([p[f] for p in parts], axis=1).reshape((-1,) + parts[0][f].shape[1:]) for f in parts[0]}


@cpu_tuned_jit
def _run_chunk(model, theta0, omega_ratio, rho, kappa, tau1, prestretch, settings):
    def initial(t, w, r, k):
        return initial_full(eqx.tree_at(lambda m: (m.rho, m.kappa), model, (r, k)), t, w, prestretch)

    y0 = jax.vmap(initial)(theta0, omega_ratio, rho, kappa)
    return run_queue(model, y0, rho, kappa, tau1, settings)


def run_points(
    params: FormationParams,
    situation,
    theta0: np.ndarray,
    omega_ratio: np.ndarray,
    *,
    orbits: float = 10.0,
    mother: str | None = None,
    control: str = "ideal",
    prestretch: bool = False,
    rtol: float = 1e-8,
    atol: float = 1e-9,
    max_steps: int | None = None,
    solver: str = "tsit5",
    steps_per_orbit: int = 1024,
    chunk_size: int | None = None,
    progress: bool = True,
    rho: np.ndarray | None = None,
    kappa: np.ndarray | None = None,
    devices=None,
) -> dict[str, np.ndarray]:
    """Diagnostics for paired points ``(theta0[k], omega_ratio[k])`` as NumPy arrays.

    The batched core of `sweep`: chunks of ``chunk_size`` runs, the last one padded by
    repeating its final point (padding results are dropped); each chunk runs on
    ``LoopSettings.lanes`` concurrent lanes fed from a queue (`ltsf_jax.diagnose.run_queue`).
    ``rho``, ``kappa`` (`FormationParams.rho`, `.kappa`, one per point) vary the
    parameters per run; default: those of ``params`` for every point. Runs are queued by
    decreasing ``|omega_ratio|`` (long runs first, so that the short ones fill the end;
    results come back in the input order) and each chunk is split over ``devices``
    (default: all local devices) and, on a CPU, over threads, one per core
    (`dispatch_chunk`, `host_threads`).
    """
    chunk_size = default_chunk_size() if chunk_size is None else chunk_size
    if int(chunk_size) < 1:
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    model = make_model(params.rho, params.kappa, situation, mother=mother, control=control)
    orbits = check_orbits(orbits)
    settings = loop_settings(orbits, rtol=rtol, atol=atol, max_steps=max_steps, solver=solver, steps_per_orbit=steps_per_orbit)
    check_solver(model, settings)
    n = theta0.size
    lanes = [theta0, omega_ratio, np.full(n, params.rho) if rho is None else rho, np.full(n, params.kappa) if kappa is None else kappa]
    lanes = [np.asarray(a, dtype=float) for a in lanes]
    if any(a.shape != (n,) for a in lanes):
        raise ValueError(f"theta0, omega_ratio, rho and kappa must be 1-D of one length, got shapes {[a.shape for a in lanes]}")
    devices = tuple(jax.local_devices()) if devices is None else tuple(devices)
    threads = host_threads(devices, min(int(chunk_size), n))
    n_slices = len(devices) * threads
    chunk_size = math.ceil(min(int(chunk_size), n) / n_slices) * n_slices
    n_chunks = math.ceil(n / chunk_size)
    order = np.argsort(-np.abs(lanes[1]), kind="stable")
    pad = n_chunks * chunk_size - n
    lanes = [np.concatenate([a[order], np.full(pad, a[order][-1])]) for a in lanes]
    tau1 = 2.0 * math.pi * orbits
    parts = []
    for k in tqdm(range(n_chunks), desc=f"situation {model.situation.number}", unit="chunk", disable=not progress):
        sl = slice(k * chunk_size, (k + 1) * chunk_size)
        parts.append(dispatch_chunk(model, [a[sl] for a in lanes], tau1, prestretch, settings, devices, threads))
    result = {}
    for f in parts[0]:
        flat = np.concatenate([p[f] for p in parts])[:n]
        result[f] = np.empty_like(flat)
        result[f][order] = flat
    return result


def sweep(
    params: FormationParams,
    situation,
    theta0,
    omega_ratio,
    *,
    orbits: float = 10.0,
    paired: bool = False,
    collapse_threshold: float = 0.95,
    mother: str | None = None,
    control: str = "ideal",
    prestretch: bool = False,
    rtol: float = 1e-8,
    atol: float = 1e-9,
    max_steps: int | None = None,
    solver: str = "tsit5",
    steps_per_orbit: int = 1024,
    chunk_size: int | None = None,
    progress: bool = True,
) -> xr.Dataset:
    """Classify the motion over initial conditions (SPEC §7) in one batched solve.

    **Arguments:**
    - ``params``, ``situation`` (1, 2, 3): as in `ltsf_jax.simulate`.
    - ``theta0`` (rad, inside ``(-pi/2, pi/2)``), ``omega_ratio`` (``omega0/Omega``):
      1-D arrays; their Cartesian grid, or paired points when ``paired=True``.
    - ``orbits``: horizon; ``collapse_threshold``: tether collapse below this fraction
      of ``L0``.
    - ``mother``, ``control``, ``prestretch``, ``rtol``, ``atol``, ``max_steps``: as in
      `ltsf_jax.simulate` (``max_steps=None``: `ltsf_jax.diagnose.loop_settings`).
    - ``solver``: ``"tsit5"`` (default; adaptive, ``rtol``/``atol`` set its steps),
      ``"dopri5"``, ``"dopri8"``, or ``"blanes_moan4"``, a fixed-step symplectic splitting
      with the Coriolis rotation exact and ``steps_per_orbit`` steps per orbit (the
      tolerances unused; measured 3-7x faster per map at 97-98 % class agreement with a
      tight reference, `benchmarks/README.md`; `ltsf_jax.diagnose.LoopSettings`).
    - ``chunk_size``: runs per compiled batch, one tick of the progress bar (memory is
      O(chunk_size); the batch runs on `ltsf_jax.diagnose.LoopSettings` ``lanes``);
      default `default_chunk_size`.

    **Returns:** an `xarray.Dataset` with ``motion`` (`Motion` codes, CF flags) and the
    diagnostics of `ltsf_jax.classify.Diagnostics`, with ``final_position`` and
    ``final_velocity`` over the extra dims ``body`` (S0, S1, S2) and ``axis`` (x, y, z);
    a lane whose solve failed has ``motion = failed`` and keeps the diagnostics of what
    was integrated.
    """
    sit = get_situation(situation)
    th = check_grid("theta0", theta0, open_bound=0.5 * math.pi)
    om = check_grid("omega_ratio", omega_ratio)
    if paired:
        if th.size != om.size:
            raise ValueError(f"paired=True needs theta0 and omega_ratio of equal length, got {th.size} and {om.size}")
        th_flat, om_flat, dims, shape = th, om, ("point",), (th.size,)
        coords = {"theta0": ("point", th), "omega_ratio": ("point", om)}
    else:
        T, W = np.meshgrid(th, om, indexing="ij")
        th_flat, om_flat, dims, shape = T.ravel(), W.ravel(), ("theta0", "omega_ratio"), T.shape
        coords = {"theta0": th, "omega_ratio": om}
    out = run_points(
        params, sit, th_flat, om_flat, orbits=orbits, mother=mother, control=control, prestretch=prestretch,
        rtol=rtol, atol=atol, max_steps=max_steps, solver=solver, steps_per_orbit=steps_per_orbit, chunk_size=chunk_size,
        progress=progress,
    )
    diag = Diagnostics(**out)
    motion = np.asarray(classify(diag, collapse_threshold)).reshape(shape)
    ds = xr.Dataset(coords=coords)
    ds["motion"] = (dims, motion, {
        "long_name": "motion class (SPEC §7)",
        "flag_values": np.array([int(m) for m in Motion], dtype=np.int8),
        "flag_meanings": " ".join(m.label.replace("-", "_") for m in Motion),
    })
    for name, (units, long_name) in _VARIABLES.items():
        ds[name] = (dims, out[name].reshape(shape), {"units": units, "long_name": long_name})
    for name, (units, long_name) in _STATE_VARIABLES.items():
        ds[name] = (dims + tuple(STATE_COORDS), out[name].reshape(shape + STATE_SHAPE), {"units": units, "long_name": long_name})
    ds = ds.assign_coords(STATE_COORDS)
    ds["status"].attrs["flag_values"] = np.array([0, 1, 2], dtype=np.int64)
    ds["status"].attrs["flag_meanings"] = SOLVE_STATUS_MEANINGS
    ds["theta0"].attrs.update(units="rad", long_name="initial angle theta0")
    ds["omega_ratio"].attrs.update(units="1", long_name="initial spin rate omega0/Omega")
    ds.attrs.update(
        {f"param_{f.name}": float(getattr(params, f.name)) for f in dataclasses.fields(params)}
        | {
            "situation": sit.number,
            "mother": mother or sit.default_mother,
            "control": control,
            "orbits": float(orbits),
            "collapse_threshold": float(collapse_threshold),
            "prestretch": int(prestretch),
            "rtol": float(rtol),
            "atol": float(atol),
            "solver": solver,
            "steps_per_orbit": int(steps_per_orbit),
            "ltsf_jax_version": __version__,
            "note": "classes near a boundary depend on the horizon and the collapse threshold (SPEC §7)",
        }
    )
    return ds


def motion_labels(ds: xr.Dataset) -> xr.DataArray:
    """The ``motion`` variable as strings (``"pendulum-like"``, ...)."""
    return xr.apply_ufunc(np.vectorize(lambda c: Motion(int(c)).label), ds["motion"])
