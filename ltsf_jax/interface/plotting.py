"""Matplotlib figures in the paper's style: domain maps, trajectories, distances and spin,
``|lambda|_max`` curves, boundary overlays; and, from their own modules, a trajectory's
animation (`animate`, `ltsf_jax.interface.animation`) and a map's self-contained HTML
page (`to_html`, `ltsf_jax.interface.page`).

Every figure function takes an optional ``ax`` (or ``axes``) and returns the axes it drew
on, so figures compose in notebooks.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.patches import Patch

from ..analyses.classify import Motion
from ..analyses.design import equivalent_spin
from ..analyses.lambda_max import LambdaMaxCurve
from ..physics.thrust import thrust_directions
from .animation import Animation, animate

__all__ = [
    "COLOURS",
    "Animation",
    "animate",
    "asymmetry",
    "boundary_overlay",
    "deployment",
    "distances_and_spin",
    "domain_map",
    "lambda_max_curve",
    "plane_km",
    "spin_up",
    "to_html",
    "trajectory_plane",
    "trajectory_summary",
]

COLOURS = {
    Motion.PENDULUM: "#4c72b0",
    Motion.SPINNING: "#dd8452",
    Motion.IRREGULAR: "#55a868",
    Motion.FAILED: "#8c8c8c",
}


def asymmetry(attrs: dict) -> str:
    """``", asymmetric: m0/m1 = 20, L2/L1 = 0.8"`` for the ratios of an asymmetric formation in a
    sweep's attributes (docs/model.md §9.2), ``""`` for equal bodies and tethers."""
    per = lambda name, n: (lambda v: list(v) if isinstance(v, list) else [v] * n)(
        attrs.get(f"param_{name}", 1.0)
    )
    (m0, m1, m2), (L1, L2), (E1, E2) = per("mass_kg", 3), per("rest_length_m", 2), per("axial_stiffness_N", 2)
    ratios = [("m0/m1", m0 / m1), ("m2/m1", m2 / m1), ("L2/L1", L2 / L1), ("EA2/EA1", E2 / E1)]
    shown = [f"{name} = {r:.3g}" for name, r in ratios if r != 1.0]
    return ", asymmetric: " + ", ".join(shown) if shown else ""


def domain_map(ds, ax=None, title: str | None = None):
    """Motion classes of a grid `ltsf_jax.sweep` over ``omega0/Omega`` (x) and ``theta0`` (y)."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    cmap = ListedColormap([COLOURS[m] for m in Motion])
    norm = BoundaryNorm(np.arange(len(Motion) + 1) - 0.5, cmap.N)
    motion = np.asarray(ds["motion"].transpose("theta0", "omega_ratio"))
    ax.pcolormesh(ds["omega_ratio"], ds["theta0"], motion, cmap=cmap, norm=norm, shading="nearest")
    present = set(np.unique(motion).tolist())
    handles = [
        Patch(color=COLOURS[m], label=m.label) for m in Motion if int(m) in present or m != Motion.FAILED
    ]
    ax.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=len(handles), frameon=False
    )
    ax.set_xlabel(r"$\omega_0/\Omega$")
    ax.set_ylabel(r"$\theta_0$ (rad)")
    sit, e = ds.attrs.get("situation", "?"), ds.attrs.get("param_eccentricity", 0.0)
    orbit = f", $e$ = {e:g}, $\\nu_0$ = {ds.attrs.get('true_anomaly0_rad', 0.0):.3g}" if e else ""
    horizon, collapse = ds.attrs.get("orbits", "?"), ds.attrs.get("collapse_threshold", 0.95)
    body = asymmetry(ds.attrs)
    ax.set_title(title or f"situation {sit}{body}: {horizon:g} orbits, collapse < {collapse:g} $L_0${orbit}")
    return ax


def plane_km(traj) -> np.ndarray:
    """S1 and S2 relative to S0 in the situation's plane (``e_a``, ``e_b``), km: shape (n, 2, 2),
    indexed [time, S1/S2, a/b]."""
    return np.asarray(traj.separations_m) @ np.asarray(traj.situation.basis).T / 1e3


def trajectory_plane(traj, ax=None):
    """S1 and S2 relative to S0 in the situation's plane (``e_a`` right, ``e_b`` up), km."""
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4.5), constrained_layout=True)
    ab = plane_km(traj)
    for k, colour in ((0, "C0"), (1, "C3")):
        ax.plot(ab[:, k, 0], ab[:, k, 1], lw=0.6, color=colour, label=f"S{k + 1}")
    ax.plot([0], [0], "ko", ms=4, label="S0")
    names = {1: ("x", "z"), 2: ("y", "z"), 3: ("x", "-y")}[traj.situation.number]
    ax.set_xlabel(f"{names[0]} (km)")
    ax.set_ylabel(f"{names[1]} (km)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper right", fontsize="small")
    return ax


def distances_and_spin(traj, axes=None):
    """``d01``, ``d02`` (m) and ``omega/Omega`` against the true anomaly ``nu = Omega t``."""
    if axes is None:
        _, axes = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True, constrained_layout=True)
    nu = np.asarray(traj.true_anomaly)
    d = np.asarray(traj.tether_distances_m)
    axes[0].plot(nu, d[:, 0], lw=0.7, label="$d_{01}$")
    axes[0].plot(nu, d[:, 1], lw=0.7, ls="--", label="$d_{02}$")
    rest = traj.length_unit_m if traj.rest_length_m is None else np.asarray(traj.rest_length_m)[:, 0]
    axes[0].plot(nu, np.broadcast_to(rest, nu.shape), color="k", lw=0.5, label="$L_1$")
    axes[0].set_ylabel("distance (m)")
    axes[0].legend(fontsize="small")
    axes[1].plot(nu, np.asarray(traj.spin_ratio), lw=0.7)
    axes[1].set_ylabel(r"$\omega/\Omega$")
    axes[1].set_xlabel(r"true anomaly $\nu = \Omega t$ (rad)")
    return axes


def spin_up(runs: dict, target: float | None = None, axes=None):
    """Spin-ups by thrust (docs/model.md §12): for each ``label: Trajectory`` of ``runs``, the
    tangential thrust on S1 (N), the rigid line's invariant ``w`` (`ltsf_jax.analyses.design`;
    ``target`` drawn dashed) and the least tether strain, against orbits."""
    if axes is None:
        _, axes = plt.subplots(3, 1, figsize=(6.4, 6.6), sharex=True, constrained_layout=True)
    for label, traj in runs.items():
        orbits = np.asarray(traj.t_s) * traj.orbit_rate_rad_s / (2.0 * np.pi)
        sep = np.asarray(traj.separations_m[:, 0])
        e_t = np.stack(thrust_directions(tuple(sep[:, k] for k in range(3)), traj.situation)[1], -1)
        force = (
            np.zeros_like(orbits)
            if traj.thrust_N is None
            else np.sum(np.asarray(traj.thrust_N[:, 0]) * e_t, -1)
        )
        axes[0].plot(orbits, force, lw=0.8, label=label)
        axes[1].plot(orbits, np.asarray(equivalent_spin(traj.angle_rad, traj.spin_ratio)), lw=0.8)
        axes[2].plot(orbits, np.min(np.asarray(traj.segment_strains), axis=-1), lw=0.6)
    if target is not None:
        axes[1].axhline(target, color="k", ls="--", lw=0.6)
    axes[0].set_ylabel("tangential thrust\non S1 (N)")
    axes[0].legend(fontsize="small")
    axes[1].set_ylabel(r"$w$ ($\Omega$)")
    axes[2].axhline(0.0, color="k", lw=0.5)
    axes[2].set_ylabel("least strain")
    axes[2].set_xlabel("orbits")
    return axes


def deployment(runs: dict, target: float | None = None, axes=None):
    """Deployments by reel (docs/model.md §11): for each ``label: Trajectory`` of ``runs``, the
    rest length of tether 1 (m), the peak tether tension (N), the rigid line's invariant ``w``
    (`ltsf_jax.analyses.design`; ``target`` drawn dashed) and the least tether strain, against orbits."""
    if axes is None:
        _, axes = plt.subplots(4, 1, figsize=(6.4, 8.0), sharex=True, constrained_layout=True)
    for label, traj in runs.items():
        orbits = np.asarray(traj.t_s) * traj.orbit_rate_rad_s / (2.0 * np.pi)
        axes[0].plot(orbits, np.asarray(traj.rest_length_m[:, 0]), lw=0.9, label=label)
        axes[1].plot(orbits, np.max(np.asarray(traj.segment_tensions_N), axis=-1), lw=0.6)
        axes[2].plot(orbits, np.asarray(equivalent_spin(traj.angle_rad, traj.spin_ratio)), lw=0.8)
        axes[3].plot(orbits, np.min(np.asarray(traj.segment_strains), axis=-1), lw=0.6)
    if target is not None:
        axes[2].axhline(target, color="k", ls="--", lw=0.6)
    axes[0].set_ylabel("rest length (m)")
    axes[0].legend(fontsize="small")
    axes[1].set_ylabel("peak tension (N)")
    axes[1].set_yscale("symlog", linthresh=100.0)
    axes[2].set_ylabel(r"$w$ ($\Omega$)")
    axes[3].axhline(0.0, color="k", lw=0.5)
    axes[3].set_ylabel("least strain")
    axes[3].set_xlabel("orbits")
    return axes


def trajectory_summary(traj, title: str | None = None):
    """One figure: the plane trajectory beside distances and spin rate."""
    fig = plt.figure(figsize=(11, 4.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, width_ratios=[1, 1.6])
    trajectory_plane(traj, fig.add_subplot(gs[:, 0]))
    ax1 = fig.add_subplot(gs[0, 1])
    distances_and_spin(traj, [ax1, fig.add_subplot(gs[1, 1], sharex=ax1)])
    if title:
        fig.suptitle(title)
    return fig


def boundary_overlay(ax, curve, **style):
    """Draw a `ltsf_jax.boundary_curve` (``omega0/Omega = sign * omega_c``) on a domain map."""
    sign = curve.attrs.get("sign", -1)
    kw = dict(color="k", lw=1.5, label=f"{curve.attrs.get('boundary', '')} boundary")
    kw.update(style)
    ax.plot(sign * np.asarray(curve["omega_c"]), np.asarray(curve["theta0"]), **kw)
    return ax


def lambda_max_curve(curves, ax=None, *, labels=None, out_of_plane: bool = False):
    """One or more `ltsf_jax.lambda_max_curve` results: ``|lambda|_max`` against
    ``omega0/Omega`` on the paper's linear axis, with the line ``|lambda| = 1``.

    Points where Newton did not converge or the orbit goes slack are drawn hollow.
    ``out_of_plane=True`` draws the out-of-plane ``|lambda|_max`` (docs/model.md §6.2)
    of each curve as well, with crosses.
    """
    if isinstance(curves, LambdaMaxCurve):
        curves = [curves]
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    for i, c in enumerate(curves):
        label = labels[i] if labels else f"situation {c.situation} ({c.at})"
        w, lam = np.asarray(c.omega_ratios), np.asarray(c.lambda_max)
        good = np.asarray(c.converged) & np.asarray(c.taut)
        (line,) = ax.plot(w[good], lam[good], ".", label=label)
        ax.plot(w[~good], lam[~good], "o", mfc="none", color=line.get_color())
        if out_of_plane:
            lam_n = np.asarray(c.out_of_plane_lambda_max)
            ax.plot(w[good], lam_n[good], "x", color=line.get_color(), label=f"{label}, out of plane")
    ax.axhline(1.0, color="k", lw=0.5)
    ax.set_xlabel(r"$\omega_0/\Omega$")
    ax.set_ylabel(r"$|\lambda|_{\max}$")
    ax.legend()
    return ax


def to_html(ds, path=None, **options) -> str:
    """The map ``ds`` as one self-contained HTML page: `ltsf_jax.interface.page.to_html`."""
    from .page import to_html as page  # the page's module draws on this one's colours

    return page(ds, path, **options)
