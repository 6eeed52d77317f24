"""The critical spin rates of situation 1 while the formation is deployed or retrieved (docs/model.md §11.2).

The paper's pendulum limit and spinning onset (situation 1, ``theta0 = 0``, ``omega0 < 0``,
published ``|omega0/Omega| = 1.33`` and ``1.83`` for tethers of constant length) searched by
`ltsf_jax.critical_values` on the batched loop, with the reel running from the start: the
S-curve `ReelSchedule.smooth` between half and full length, out (deployment) or in
(retrieval), over half an orbit or one, then held; it starts and stops at rest, so the
sub-satellites leave and arrive with their tethers (an open-loop law that stops at speed, the
exponential one, leaves them bouncing slack on the undamped tethers). ``omega0`` is the spin
at ``t = 0``, at the schedule's first length. Each row is one search at the package's defaults
(10 orbits, the unstretched start) over ``|omega0/Omega| <= 12``; prints the two boundaries'
intervals (``*``: fragmented, a chaotic fringe: the first value of the new class to the last of
the old) and the runs taken.

    python benchmarks/deployment_critical.py [--smoke]
"""

from __future__ import annotations

import argparse
import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.physics.reel import ReelSchedule  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="one reel, a short horizon and a coarse search")
    args = ap.parse_args()
    p = lj.FormationParams()
    L0, W = p.rest_length_m, p.orbit_rate_rad_s
    orbit = 2 * math.pi / W
    rows = {
        "none (L0 throughout)": None,
        "deploy 0.5 -> 1 L0 in 1 orbit": ReelSchedule.smooth(0.5 * L0, L0, orbit),
        "deploy 0.5 -> 1 L0 in 0.5 orbit": ReelSchedule.smooth(0.5 * L0, L0, 0.5 * orbit),
        "retrieve 1 -> 0.5 L0 in 1 orbit": ReelSchedule.smooth(L0, 0.5 * L0, orbit),
        "retrieve 1 -> 0.5 L0 in 0.5 orbit": ReelSchedule.smooth(L0, 0.5 * L0, 0.5 * orbit),
    }
    settings = dict(theta0=0.0, sign=-1, hi=12.0)  # a deployment slows the spin: its onset lies beyond 6
    if args.smoke:
        rows = {"deploy 0.9 -> 1 L0 in 0.2 orbit": ReelSchedule.smooth(0.9 * L0, L0, 0.2 * orbit)}
        settings.update(orbits=1.0, step=0.5, tol=0.1)
    print(f"{'reel':36s} {'peak rate (m/s)':>16s} {'pendulum limit':>18s} {'spinning onset':>18s} {'runs':>6s} {'s':>6s}")
    for name, reel in rows.items():
        t0 = time.perf_counter()
        res = lj.critical_values(p, 1, reel=reel, progress=False, **settings)
        show = lambda b: f"[{b.interval[0]:.3f}, {b.interval[1]:.3f}]" + ("*" if b.fragmented else "")
        rate = 0.0 if reel is None else reel.peak_rate_m_s
        print(f"{name:36s} {rate:16.2f} {show(res.pendulum):>18s} {show(res.spinning):>18s} {res.runs:6d} "
              f"{time.perf_counter() - t0:6.1f}", flush=True)


if __name__ == "__main__":
    main()
