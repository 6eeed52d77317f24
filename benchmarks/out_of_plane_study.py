"""Out of the plane (docs/model.md §6.2): which of situation 1's motions leave the orbit plane.

Situation 1, paper parameters, free mother.

- **Map**: the paper's domain (``--n`` x ``--n`` cells, ``theta0 in [-1.5, 1.5]``,
  ``omega0/Omega in [-6, 6]``, unstretched starts, ``--orbits`` orbits), every start tilted
  ``--tilt`` rad out of the plane; the growth ``max_tilt / tilt`` per cell and, per motion
  class and sign of ``omega0``, the share of cells where the tilt grew more than
  ``--growth`` times.
- **Curve**: the out-of-plane ``|lambda|_max`` of the periodic orbits at ``theta0 = 0``
  over ``omega0/Omega in [-6, 6]`` (step ``--step``; `ltsf_jax.lambda_max_curve`), its
  unstable bands, and the growth a multiplier predicts over the map's horizon,
  ``|lambda|^(orbits / periods per orbit)``, beside the growth the map measured on its
  ``theta0 = 0`` row.
- **Rigid line**: the bands of the rigid line in Hill's field
  (`ltsf_jax.rigid_line_multipliers`, a 0.001 grid, edges by bisection to 1e-6).

Prints markdown tables; ``--plot FILE`` draws the map and both curves.

    python benchmarks/out_of_plane_study.py [--n 129] [--orbits 10] [--plot docs/figures/out_of_plane.png]
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402

UNIT = 1e-6  # |lambda| within this of 1 counts as 1 (the periodic-orbit verdict's default)


def bands(w, unstable, peak):
    """Maximal runs of consecutive ``unstable`` grid points: ``(w_first, w_last, peak)``."""
    out, k = [], 0
    while k < w.size:
        if unstable[k]:
            j = k
            while j + 1 < w.size and unstable[j + 1]:
                j += 1
            out.append((w[k], w[j], float(np.nanmax(peak[k : j + 1]))))
            k = j + 1
        else:
            k += 1
    return out


def rigid_trace(w):
    M, _ = lj.rigid_line_multipliers(np.atleast_1d(w))
    return np.asarray(M[:, 0, 0] + M[:, 1, 1])


def modulus(trace):
    """Largest multiplier modulus of a 2 x 2 block with det 1 from its trace."""
    return np.maximum(1.0, np.abs(trace) / 2 + np.sqrt(np.maximum(trace**2 / 4 - 1.0, 0.0)))


def rigid_bands(step):
    """Bands where the rigid line's ``|trace| > 2``, edges refined by bisection to 1e-6."""
    w = np.round(np.arange(-6.0, 6.0 + step / 2, step), 9)
    w = w[np.abs(w**2 - 3.0) > 1e-9]
    tr = rigid_trace(w)
    out = []
    for lo, hi, peak in bands(w, np.abs(tr) > 2.0, modulus(tr)):
        edges = []
        for edge, outward in ((lo, -step), (hi, step)):
            a, b = edge, edge + outward  # a inside the band, b outside (or the grid's end)
            if abs(b) > 6.0:
                edges.append(edge)
                continue
            for _ in range(int(np.ceil(np.log2(step / 1e-6)))):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if abs(rigid_trace(mid)[0]) > 2.0 else (a, mid)
            edges.append(a)
        out.append((edges[0], edges[1], peak))
    return out


def class_table(ds, tilt, growth):
    g = np.asarray(ds.max_tilt) / tilt
    motion = np.asarray(ds.motion)
    w = np.broadcast_to(np.asarray(ds.omega_ratio)[None, :], g.shape)
    lines = [f"| class | sign of omega0 | cells | tilt grew > {growth:g}x | median growth | 90th percentile |",
             "|---|---|---|---|---|---|"]
    for m in lj.Motion:
        for label, side in (("< 0", w < 0), ("> 0", w > 0)):
            sel = (motion == int(m)) & side
            if sel.sum() == 0:
                continue
            gs = g[sel]
            lines.append(f"| {m.label} | {label} | {sel.sum()} | {100 * np.mean(gs > growth):.1f} % | "
                         f"{np.median(gs):.3g} | {np.percentile(gs, 90):.3g} |")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=129, help="map cells per axis (odd: a theta0 = 0 row)")
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--tilt", type=float, default=1e-3, help="initial tilt, rad")
    ap.add_argument("--growth", type=float, default=10.0, help="tilt growth that counts as leaving the plane")
    ap.add_argument("--step", type=float, default=0.05, help="omega0/Omega step of the curve")
    ap.add_argument("--plot", default=None)
    ap.add_argument("--smoke", action="store_true", help="a 9 x 9 map over 1 orbit, a coarse curve (seconds)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.n, args.orbits, args.step = 9, 1.0, 1.0
    p = lj.FormationParams()
    print(f"# out of the plane, situation 1 — {time.strftime('%Y-%m-%d %H:%M')}\n")

    t = time.perf_counter()
    th, om = np.linspace(-1.5, 1.5, args.n), np.linspace(-6.0, 6.0, args.n)
    ds = lj.sweep(p, 1, th, om, orbits=args.orbits, tilt0_rad=args.tilt, progress=not args.smoke)
    t_map = time.perf_counter() - t
    print(f"map: {args.n} x {args.n}, {args.orbits:g} orbits, unstretched starts tilted {args.tilt:g} rad, "
          f"{t_map:.0f} s; growth = max_tilt / tilt\n")
    print(class_table(ds, args.tilt, args.growth) + "\n")

    t = time.perf_counter()
    w = np.round(np.arange(-6.0, 6.0 + args.step / 2, args.step), 9)
    w = w[w != 0.0]
    curve = lj.lambda_max_curve(p, 1, w)
    t_curve = time.perf_counter() - t
    good = np.asarray(curve.converged) & np.asarray(curve.taut)
    lam_n = np.asarray(curve.out_of_plane_lambda_max)
    orbits_per_period = np.asarray(curve.period_s) * p.orbit_rate_rad_s / (2 * np.pi)
    row = np.argmin(np.abs(th))
    measured = np.asarray(ds.max_tilt)[row] / args.tilt
    print(f"curve: theta0 = 0, step {args.step:g}, {w.size} spin rates, {int(good.sum())} periodic orbits found "
          f"(converged and taut), {t_curve:.0f} s\n")
    print("| band (elastic, grid) | peak out-of-plane abs(lambda) | predicted growth over the horizon "
          f"| map's growth at theta0 = {th[row]:.2g} (max in band) |")
    print("|---|---|---|---|")
    for lo, hi, peak in bands(w, good & (lam_n > 1 + UNIT), np.where(good, lam_n, np.nan)):
        k = (w >= lo) & (w <= hi)
        predicted = np.nanmax(np.where(good[k], lam_n[k] ** (args.orbits / orbits_per_period[k]), np.nan))
        near = (om >= lo - args.step) & (om <= hi + args.step)
        seen = f"{measured[near].max():.3g}" if near.any() else "–"
        print(f"| [{lo:+.2f}, {hi:+.2f}] | {peak:.4f} | {predicted:.3g} | {seen} |")
    missing = w[~good]
    print(f"\nno taut periodic orbit found at {missing.size} spin rates"
          + (f" (in [{missing.min():+.2f}, {missing.max():+.2f}])" if missing.size else "") + "\n")

    t = time.perf_counter()
    rigid = rigid_bands(0.1 if args.smoke else 0.001)
    print(f"rigid line (Hill's field), {time.perf_counter() - t:.0f} s\n")
    print("| band (rigid line) | width | peak abs(lambda) |\n|---|---|---|")
    for lo, hi, peak in rigid:
        print(f"| [{lo:+.6f}, {hi:+.6f}] | {hi - lo:.4f} | {peak:.4f} |")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax_map, ax_lam) = plt.subplots(2, 1, figsize=(7.5, 8.5), sharex=True, constrained_layout=True)
        g = np.log10(np.maximum(np.asarray(ds.max_tilt) / args.tilt, 1.0))
        mesh = ax_map.pcolormesh(om, th, g, shading="nearest", cmap="magma", vmin=0.0, vmax=max(2.0, float(g.max())))
        fig.colorbar(mesh, ax=ax_map, label=r"$\log_{10}$(max tilt / initial tilt)")
        ax_map.contour(om, th, np.asarray(ds.motion), levels=[0.5, 1.5], colors="c", linewidths=0.6)
        ax_map.set_ylabel(r"$\theta_0$ (rad)")
        ax_map.set_title(f"situation 1: a {args.tilt:g} rad tilt over {args.orbits:g} orbits (cyan: class boundaries)")
        w_fine = np.linspace(-6.0, 6.0, 2401)
        w_fine = w_fine[np.abs(w_fine**2 - 3.0) > 1e-6]
        tr = rigid_trace(w_fine)
        ax_lam.plot(w_fine, modulus(tr), "k-", lw=0.8, label="rigid line, out of plane")
        for lo, hi, _ in rigid:
            ax_lam.axvspan(lo, hi, color="0.85", lw=0)
        lj.plotting.lambda_max_curve(curve, ax_lam, labels=["periodic orbits"], out_of_plane=True)
        ax_lam.set_yscale("log")
        ax_lam.set_ylim(0.95, 12.0)  # hollow points above: orbits not found (their |lambda| means nothing)
        ax_lam.set_title(r"$|\lambda|_{\max}$ at $\theta_0 = 0$ (grey: the rigid line's unstable bands)")
        fig.savefig(args.plot, dpi=130)
        print(f"\nfigure: {args.plot}")


if __name__ == "__main__":
    main()
