"""Issue 5: boundary curves omega_c(theta0) for every boundary of every situation, on the maps.

For situations 1-3, both signs of ``omega0`` and both boundaries (pendulum limit, spinning
onset) the taut boundary is continued over ``theta0`` by `ltsf_jax.boundary_curve` (Newton
with exact derivatives, warm-started from the neighbour) and drawn on a domain map of
the same horizon (pre-stretched starts, as the gradient search uses). Each converged
point is checked against the classes of a fine paired sweep: regular at ``omega_c -/+
0.01`` towards the regular side, and not regular somewhere in ``+/-[0.005, 0.03]`` beyond
(the taut boundary is a lower bound of the class change: a brief slack need not collapse
the tether within the horizon). Prints a table; writes the figure.

    python benchmarks/boundary_curves.py                 # 2 orbits, 11 theta0 per curve: ~15 min
    python benchmarks/boundary_curves.py --orbits 10     # the paper's horizon (much longer)
    python benchmarks/boundary_curves.py --smoke         # situation 2, 5 theta0, under a minute
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.analyses.boundary import BOUNDARIES, IndicatorSettings  # noqa: E402
from ltsf_jax.analyses.sensitivity import boundary_curve  # noqa: E402
from ltsf_jax.interface.plotting import boundary_overlay, domain_map  # noqa: E402

OFFSETS = np.array([0.005, 0.01, 0.02, 0.03])  # beyond the boundary, towards the other class
INSIDE = 0.01


def on_class_change(params, situation, boundary, sign, curve, orbits) -> np.ndarray:
    """Per converged point: regular at INSIDE towards the regular side, not regular at some OFFSET beyond."""
    ok = np.asarray(curve["converged"])
    w = np.asarray(curve["omega_c"])[ok]
    th = np.asarray(curve["theta0"])[ok]
    if w.size == 0:
        return np.zeros(0, bool)
    out = 1.0 if boundary == "pendulum" else -1.0  # direction of the non-regular side in |omega|
    x = np.concatenate([w[:, None] - out * INSIDE, w[:, None] + out * OFFSETS[None, :]], axis=1)
    ds = lj.sweep(params, situation, np.repeat(th, x.shape[1]), sign * x.ravel(), paired=True, orbits=orbits,
                  prestretch=True, progress=False)
    m = np.asarray(ds["motion"]).reshape(x.shape)
    regular = lj.Motion.PENDULUM if boundary == "pendulum" else lj.Motion.SPINNING
    return (m[:, 0] == regular) & np.any(m[:, 1:] != regular, axis=1)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orbits", type=float, default=2.0)
    ap.add_argument("--n-theta", type=int, default=11, help="theta0 values per curve")
    ap.add_argument("--theta-max", type=float, default=1.2, help="curves over [-theta_max, theta_max] rad")
    ap.add_argument("--grid", type=int, default=48, help="domain-map resolution (theta0 rows; omega columns = 2 grid + 1)")
    ap.add_argument("--situations", default="1,2,3")
    ap.add_argument("--out", default="boundary_curves.png")
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.situations, args.n_theta, args.grid, args.orbits = "2", 5, 8, 2.0
    params = lj.FormationParams()
    situations = [int(s) for s in args.situations.split(",")]
    settings = IndicatorSettings(n_save=int(400 * args.orbits) + 1)
    thetas = np.linspace(-args.theta_max, args.theta_max, args.n_theta)
    print(f"# boundary curves — {time.strftime('%Y-%m-%d %H:%M')}: {args.orbits:g} orbits, pre-stretched starts, "
          f"{args.n_theta} theta0 in [-{args.theta_max}, {args.theta_max}] rad\n")
    print("| situation | sign | boundary | converged / theta0 | theta0 covered [rad] | omega_c at theta0≈0 | "
          "max jump between neighbours | on the class change | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    fig, axes = plt.subplots(1, len(situations), figsize=(6.4 * len(situations), 4.6), constrained_layout=True, squeeze=False)
    styles = {("pendulum", -1): "k-", ("pendulum", 1): "k--", ("spinning", -1): "m-", ("spinning", 1): "m--"}
    for ax, sit in zip(axes[0], situations):
        ds = lj.sweep(params, sit, np.linspace(-1.45, 1.45, args.grid), np.linspace(-6.0, 6.0, 2 * args.grid + 1),
                      orbits=args.orbits, prestretch=True, progress=False)
        domain_map(ds, ax=ax, title=f"situation {sit}: {args.orbits:g} orbits, pre-stretched, taut boundaries")
        for sign in (-1, 1):
            for b in BOUNDARIES:
                t = time.perf_counter()
                try:
                    curve = boundary_curve(params, sit, b, thetas, sign=sign, orbits=args.orbits, indicator=settings)
                except ValueError as err:  # no class change on the line theta0 = 0
                    print(f"| {sit} | {sign:+d} | {b} | 0 / {thetas.size} | – | – | – | – ({err}) | {time.perf_counter() - t:.0f} |")
                    continue
                ok = np.asarray(curve["converged"])
                w = np.asarray(curve["omega_c"])
                checks = on_class_change(params, sit, b, sign, curve, args.orbits)
                dt = time.perf_counter() - t
                if ok.any():
                    th_ok = thetas[ok]
                    c = int(np.argmin(np.abs(thetas)))
                    jump = np.nanmax(np.abs(np.diff(w[ok]))) if ok.sum() > 1 else 0.0
                    boundary_overlay(ax, curve.where(curve["converged"]), label=f"{b}, sign {sign:+d}", **_style(styles[(b, sign)]))
                    print(f"| {sit} | {sign:+d} | {b} | {ok.sum()} / {thetas.size} | [{th_ok.min():+.2f}, {th_ok.max():+.2f}] | "
                          f"{w[c]:.4f} | {jump:.3f} | {checks.sum()} / {checks.size} | {dt:.0f} |")
                else:
                    print(f"| {sit} | {sign:+d} | {b} | 0 / {thetas.size} | – | – | – | – | {dt:.0f} |")
        ax.legend(loc="upper left", fontsize=7)
    fig.savefig(args.out, dpi=110)
    print(f"\nfigure: {args.out}")


def _style(fmt: str) -> dict:
    return {"color": fmt[0], "ls": fmt[1:], "lw": 1.5}


if __name__ == "__main__":
    main()
