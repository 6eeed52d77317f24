"""J2 and drag (docs/model.md §13): how they move situation 1's equilibrium and critical values.

For O at 300, 400 and 600 km, on an orbit inclined 51.6 deg, and four environments (the Kepler
frame; J2; drag; both), with the paper's formation (20 t bodies, 10 km tethers) each body
presenting ``--area`` m^2 (default 20) at ``C_D = 2.2`` to Vallado's exponential atmosphere,
this script

- runs the equilibrium (``theta0 = 0``, ``omega0 = 0``, pre-stretched, the situation's defaults)
  for ``--orbits`` orbits (default 10) with `ltsf_jax.simulate` and prints the mean tilt of S1
  from the local vertical at S0 (mrad) with its range, the mean strain of the two tethers,
  S0's drift along the track from O (km: the start puts S0 at O with O's velocity, which is not
  the free formation's orbit) and O's loss of altitude (m);
- finds the critical values at ``theta0 = 0``, ``omega0 < 0`` over the same horizon
  (`ltsf_jax.critical_values`, the batched loop, brackets of 1e-3).

``python benchmarks/environment_study.py [--orbits 10] [--area 20]`` (``--smoke``: 0.3 orbit,
one altitude, no critical values) prints a markdown table.
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402

INCLINATION = math.radians(51.6)


def environments(area: float) -> dict:
    return {
        "Kepler": {},
        "J2": dict(j2=True, inclination_rad=INCLINATION),
        "drag": dict(drag_area_m2=area, inclination_rad=INCLINATION),
        "J2 + drag": dict(j2=True, drag_area_m2=area, inclination_rad=INCLINATION),
    }


def equilibrium(p: lj.FormationParams, orbits: float) -> dict:
    """The run from the equilibrium: S1's tilt from the local vertical at S0 (the frame's ``z`` is
    O's, and S0 drifts along the track from O), the mean strain, S0's drift and O's drop."""
    tr = lj.simulate(p, 1, 0.0, 0.0, orbits=orbits, prestretch=True, n_save=int(200 * orbits) + 1)
    free = tr.orbit_position_m is None
    r = np.full(len(tr.t_s), p.orbit_radius_m) if free else np.linalg.norm(np.asarray(tr.orbit_position_m), axis=1)
    x0, z0 = np.asarray(tr.positions_m[:, 0, 0]), np.asarray(tr.positions_m[:, 0, 2])
    tilt = np.asarray(tr.angle_rad) + np.arctan2(x0, r - z0)  # S0's vertical is turned by -x0/r from O's
    return dict(
        ok=bool(tr.success), tilt=float(tilt.mean()), tilt_lo=float(tilt.min()), tilt_hi=float(tilt.max()),
        strain=float(np.asarray(tr.segment_strains).mean()), drift=float(x0[-1]),
        drop=math.nan if free else float(r[0] - r[-1]),
    )


def cell(b) -> str:
    """A critical value as a table cell: the value, or a fragmented fringe's onset interval."""
    if b.fragmented:
        return f"fragmented [{b.interval[0]:.4f}, {b.interval[1]:.4f}]"
    return "none" if math.isnan(b.value) else f"{b.value:.4f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orbits", type=float, default=10.0)
    ap.add_argument("--area", type=float, default=20.0, help="each body's drag area, m^2 (default 20)")
    ap.add_argument("--altitudes", default="300,400,600", help="O's altitudes, km")
    ap.add_argument("--no-critical", action="store_true", help="leave out the critical values")
    ap.add_argument("--smoke", action="store_true", help="0.3 orbit at 400 km, no critical values")
    args = ap.parse_args(argv)
    if args.smoke:
        args.orbits, args.altitudes, args.no_critical = 0.3, "400", True
    rows = []
    for km in (float(v) for v in args.altitudes.split(",")):
        for name, kw in environments(args.area).items():
            p = lj.FormationParams.at_altitude(km * 1e3, **kw)
            t = time.perf_counter()
            row = dict(km=km, name=name, **equilibrium(p, args.orbits))
            if not args.no_critical:
                c = lj.critical_values(p, 1, orbits=args.orbits, theta0=0.0, sign=-1)
                row |= dict(pendulum=cell(c.pendulum), spinning=cell(c.spinning))
            rows.append(row)
            print(f"{km:g} km, {name}: {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
    print(
        f"{datetime.date.today()}: `python benchmarks/environment_study.py --orbits {args.orbits:g} "
        f"--area {args.area:g}`, situation 1, inclination 51.6 deg, C_D 2.2, exponential atmosphere\n"
    )
    print("| altitude | environment | mean tilt (mrad) | tilt range (mrad) | mean strain | S0's drift (km) | "
          "O's drop (m) | pendulum limit | spinning onset |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        crit = f"{r['pendulum']} | {r['spinning']}" if "pendulum" in r else "– | –"
        drop = "–" if math.isnan(r["drop"]) else f"{r['drop']:.1f}"
        print(f"| {r['km']:g} km | {r['name']} | {1e3 * r['tilt']:+.4f} | [{1e3 * r['tilt_lo']:+.3f}, "
              f"{1e3 * r['tilt_hi']:+.3f}] | {r['strain']:.5e} | {r['drift'] / 1e3:+.2f} | {drop} | {crit} |"
              + ("" if r["ok"] else " failed"))


if __name__ == "__main__":
    main()
