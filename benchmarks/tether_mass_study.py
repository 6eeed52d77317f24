"""Does tether mass move the critical spin rates or reshape the irregular band? Situation 1
mapped against the tethers' mass (docs/model.md §10).

For each tether-to-satellite mass ratio (default 0, 0.01, 0.1, 0.3; each tether weighs that
fraction of a satellite) this script

- maps situation 1 on an ``N x N`` grid of ``theta0 in [-1.5, 1.5]``,
  ``omega0/Omega in [-6, 6]`` (10 orbits, paper defaults, mother free) with ``--beads``
  beads per tether (the splitting at its default step; the massless map twice: Tsit5 at
  rtol 1e-8 and the splitting at 1024 steps per orbit, so that the solver's share of any
  difference shows), timing each map, and counts the classes and the cells whose class
  differs from the massless Tsit5 map;
- finds the critical values at ``theta0 = 0`` for both signs of ``omega0`` (pendulum limit
  and spinning onset, `ltsf_jax.critical_values`, class bisection to ``--tol``) with
  ``--critical-beads`` beads per tether, so that the change from doubling the beads shows.

Results are kept in ``--out`` (a map per netCDF file, the critical values in one JSON file)
and reused when the script runs again, so an interrupted study resumes.

    python benchmarks/tether_mass_study.py [--n 32] [--orbits 10] [--beads 8]
        [--critical-beads 2,4,8] [--beads-for '0.01=4/2,4'] [--plot docs/figures/tether_mass_maps.png]

(``--smoke``: 4 x 4 cells, 0.2 orbit, ratios 0 and 0.1, 2 beads.) Prints two markdown tables.
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

import ltsf_jax as lj  # noqa: E402

M = lj.Motion


def params_of(ratio: float) -> lj.FormationParams:
    return lj.FormationParams(tether_mass_kg=ratio * lj.FormationParams().mass_kg)


def mapped(out: pathlib.Path, name: str, ratio: float, beads: int, solver: str | None, th, om, orbits):
    """The map ``name`` from ``out`` or computed (and saved there), with its wall time."""
    path = out / f"{name}.nc"
    if path.exists():
        ds = xr.load_dataset(path)
        return ds, float(ds.attrs["study_seconds"])
    opts = lj.RunOptions(orbits=orbits, beads=beads, solver=solver)
    t = time.perf_counter()
    ds = lj.sweep(params_of(ratio), 1, th, om, opts, progress=False)
    seconds = time.perf_counter() - t
    ds.attrs["study_seconds"] = seconds
    ds.to_netcdf(path)
    return ds, seconds


def critical(
    store: dict,
    out: pathlib.Path,
    ratio: float,
    beads: int,
    sign: int,
    orbits: float,
    tol: float,
    solver=None,
):
    key = f"{ratio:g}/{beads}/{sign}" + (f"/{solver}" if solver else "")
    if key not in store:
        t = time.perf_counter()
        r = lj.critical_values(
            params_of(ratio), 1, orbits=orbits, beads=beads, solver=solver, theta0=0.0, sign=sign, tol=tol
        )
        store[key] = dict(
            {
                b: [s.value, *s.interval, not s.fragmented]
                for b, s in (("pendulum", r.pendulum), ("spinning", r.spinning))
            },
            runs=r.runs,
            seconds=time.perf_counter() - t,
        )
        (out / "critical.json").write_text(json.dumps(store, indent=1))
        print(f"critical {key}: {store[key]}", file=sys.stderr, flush=True)
    return store[key]


def shown(entry) -> str:
    """A boundary as a value (clean) or an onset interval."""
    value, lo, hi, clean = entry
    return f"{value:.3f}" if clean else f"[{lo:.3f}, {hi:.3f}]"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=32, help="grid points per axis (default 32)")
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--ratios", default="0,0.01,0.1,0.3", help="each tether's mass over a satellite's")
    ap.add_argument("--beads", type=int, default=8, help="beads per tether of the maps (default 8)")
    ap.add_argument("--critical-beads", default="2,4,8", help="beads per tether of the critical values")
    ap.add_argument(
        "--beads-for",
        default="",
        help="other beads for some ratios, RATIO=MAP_BEADS/CRITICAL_BEADS;... (e.g. '0.01=4/2,4': the "
        "lightest tethers' chains are the stiffest, their runs the longest)",
    )
    ap.add_argument("--tol", type=float, default=2e-3, help="the critical values' bracket width")
    ap.add_argument("--out", default="benchmarks/tether_mass", help="where the maps and values are kept")
    ap.add_argument("--plot", help="draw the maps into this figure file")
    ap.add_argument("--skip-critical", action="store_true", help="the maps only")
    ap.add_argument("--smoke", action="store_true", help="4 x 4 cells, 0.2 orbit, ratios 0 and 0.1, 2 beads")
    args = ap.parse_args(argv)
    if args.smoke:
        args.n, args.orbits, args.ratios, args.beads, args.critical_beads = 4, 0.2, "0,0.1", 2, "2"
        args.out = str(pathlib.Path(args.out) / "smoke")
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ratios = [float(v) for v in args.ratios.split(",")]
    crit_beads = {r: [int(b) for b in args.critical_beads.split(",")] for r in ratios}
    map_beads = dict.fromkeys(ratios, args.beads)
    for item in filter(None, args.beads_for.split(";")):
        ratio, rest = item.split("=")
        b_map, b_crit = rest.split("/")
        map_beads[float(ratio)], crit_beads[float(ratio)] = int(b_map), [int(b) for b in b_crit.split(",")]
    th, om = np.linspace(-1.5, 1.5, args.n), np.linspace(-6.0, 6.0, args.n)

    maps = {}
    for ratio in ratios:
        runs = [("tsit5", 0), ("blanes_moan4", 0)] if ratio == 0 else [(None, map_beads[ratio])]
        for solver, beads in runs:
            name = f"map_n{args.n}_o{args.orbits:g}_r{ratio:g}_b{beads}" + (f"_{solver}" if solver else "")
            maps[ratio, solver] = mapped(out, name, ratio, beads, solver, th, om, args.orbits)
            print(f"map {name}: {maps[ratio, solver][1]:.0f} s", file=sys.stderr, flush=True)

    store = json.loads((out / "critical.json").read_text()) if (out / "critical.json").exists() else {}
    if not args.skip_critical:
        for ratio in ratios:
            for beads, solver in (
                [(0, None), (0, "blanes_moan4")] if ratio == 0 else [(b, None) for b in crit_beads[ratio]]
            ):
                for sign in (-1, 1):
                    critical(store, out, ratio, beads, sign, args.orbits, args.tol, solver)

    reference = np.asarray(maps[ratios[0], "tsit5"][0]["motion"]) if ratios[0] == 0 else None
    print(
        f"{datetime.date.today()}: `python benchmarks/tether_mass_study.py --n {args.n} "
        f"--orbits {args.orbits:g} --beads {args.beads}"
        + (f" --beads-for '{args.beads_for}'" if args.beads_for else "")
        + "`, situation 1, paper defaults (mother free, "
        f"unstretched start), {args.n} x {args.n} cells, theta0 in [-1.5, 1.5], omega0/Omega in [-6, 6]; "
        f"{jax.devices()[0].platform}\n"
    )
    print(
        "| tether / satellite mass | beads | solver (steps per orbit) | s | pendulum-like | spinning "
        "| irregular | failed | cells unlike the massless map |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for (ratio, _), (ds, seconds) in maps.items():
        motion = np.asarray(ds["motion"])
        share = {m: 100 * float(np.mean(motion == int(m))) for m in M}
        spo = (
            f" ({ds.attrs['steps_per_orbit']})"
            if ds.attrs["solver"] == "blanes_moan4"
            else f" (rtol {ds.attrs['rtol']:g})"
        )
        unlike = "-" if reference is None else f"{100 * float(np.mean(motion != reference)):.1f} %"
        print(
            f"| {ratio:g} | {ds.attrs['beads']} | {ds.attrs['solver']}{spo} | {seconds:.0f} "
            f"| {share[M.PENDULUM]:.1f} % | {share[M.SPINNING]:.1f} % | {share[M.IRREGULAR]:.1f} % "
            f"| {share[M.FAILED]:.1f} % | {unlike} |"
        )
    if store:
        print(
            f"\nCritical |omega0/Omega| at theta0 = 0 (class bisection to {args.tol:g}; an interval "
            "where the classes alternate: the onset interval, docs/model.md §7.2)\n"
        )
        print(
            "| tether / satellite mass | beads | solver | omega0 < 0: pendulum limit | spinning onset "
            "| omega0 > 0: pendulum limit | spinning onset | runs | s |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for key, _ in sorted(
            store.items(), key=lambda kv: [float(u) for u in kv[0].split("/")[:3]] + kv[0].split("/")[3:]
        ):
            ratio, beads, sign, *solver = key.split("/")
            plus = "/".join([ratio, beads, "1", *solver])
            if sign != "-1" or plus not in store:
                continue
            neg, pos = store[key], store[plus]
            label = "Tsit5 (rtol 1e-8)" if beads == "0" and not solver else "splitting"
            print(
                f"| {ratio} | {beads} | {label} | {shown(neg['pendulum'])} | {shown(neg['spinning'])} "
                f"| {shown(pos['pendulum'])} | {shown(pos['spinning'])} | {neg['runs'] + pos['runs']} "
                f"| {neg['seconds'] + pos['seconds']:.0f} |"
            )
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        shown_maps = [(key, ds) for key, (ds, _) in maps.items() if key[1] != "blanes_moan4"]
        fig, axes = plt.subplots(
            1, len(shown_maps), figsize=(3.6 * len(shown_maps), 3.9), squeeze=False, constrained_layout=True
        )
        for ax, ((ratio, _), ds) in zip(axes[0], shown_maps):
            label = "massless" if ratio == 0 else f"tethers of {ratio:g} satellite, {ds.attrs['beads']} beads"
            lj.plotting.domain_map(ds, ax=ax, title=label)
            if ax is not axes[0, 0]:  # one legend, under the first map
                ax.get_legend().remove()
        fig.suptitle(f"Situation 1, {args.orbits:g} orbits: the motion classes against the tethers' mass")
        fig.savefig(args.plot, dpi=110)
        print(f"\nwrote {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
