"""The critical spin rates of situation 1 while the formation is deployed or retrieved (docs/model.md §11.2).

The paper's pendulum limit and spinning onset (situation 1, ``theta0 = 0``, ``omega0 < 0``,
published ``|omega0/Omega| = 1.33`` and ``1.83`` for tethers of constant length) searched by
`ltsf_jax.critical_values` on the batched loop, with the reel running from the start: the
exponential law ``L' = c L`` (Kissel's rate law) between half and full length, out
(deployment, ``c > 0``) or in (retrieval, ``c < 0``), then held. ``omega0`` is the spin at
``t = 0``, at the schedule's first length. Each row is one search at the package's defaults
(10 orbits, the unstretched start); prints the two boundaries' intervals (``*``: fragmented, a
chaotic fringe: the first value of the new class to the last of the old) and the runs taken.

    python benchmarks/deployment_critical.py [--smoke]
"""

from __future__ import annotations

import argparse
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
    rows = {
        "none (L0 throughout)": None,
        "deploy 0.5 -> 1 L0, c = 0.25 Omega": ReelSchedule.exponential(0.5 * L0, L0, 0.25 * W),
        "deploy 0.5 -> 1 L0, c = 0.5 Omega": ReelSchedule.exponential(0.5 * L0, L0, 0.5 * W),
        "retrieve 1 -> 0.5 L0, c = -0.25 Omega": ReelSchedule.exponential(L0, 0.5 * L0, -0.25 * W),
        "retrieve 1 -> 0.5 L0, c = -0.5 Omega": ReelSchedule.exponential(L0, 0.5 * L0, -0.5 * W),
    }
    settings = dict(theta0=0.0, sign=-1)
    if args.smoke:
        rows = {"deploy 0.9 -> 1 L0, c = 0.5 Omega": ReelSchedule.exponential(0.9 * L0, L0, 0.5 * W)}
        settings.update(orbits=1.0, step=0.5, tol=0.1)
    print(f"{'reel':40s} {'pendulum limit':>20s} {'spinning onset':>20s} {'runs':>6s} {'s':>6s}")
    for name, reel in rows.items():
        t0 = time.perf_counter()
        res = lj.critical_values(p, 1, reel=reel, progress=False, **settings)
        show = lambda b: f"[{b.interval[0]:.3f}, {b.interval[1]:.3f}]" + ("*" if b.fragmented else "")
        print(f"{name:40s} {show(res.pendulum):>20s} {show(res.spinning):>20s} {res.runs:6d} "
              f"{time.perf_counter() - t0:6.1f}", flush=True)


if __name__ == "__main__":
    main()
