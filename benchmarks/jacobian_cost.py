"""Cost of exact Poincaré-map Jacobians against the primal map, and crossing schemes.

Prints, for a batch of section points (situation 1, pre-stretched starts, theta0 = 0,
omega0/Omega spread over [-6, -0.2]): the time of the primal map P, of DP by the
variational equations (with and without kink events) and by jax.jacfwd through diffrax
(ForwardMode), and the ratios; then poincare_points by "restart" and "refine".
Compile time is excluded (each call is run once before timing).

    python benchmarks/jacobian_cost.py            # batch of 1,000
    python benchmarks/jacobian_cost.py --smoke    # batch of 16 (CI)
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.analyses import poincare as pc  # noqa: E402


def timed(fn, repeat=1):
    jax.block_until_ready(fn())  # compile
    t = time.perf_counter()
    for _ in range(repeat):
        out = jax.block_until_ready(fn())
    return (time.perf_counter() - t) / repeat, out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--device", default=None)
    args = ap.parse_args()
    n = 16 if args.smoke else args.n
    p = lj.FormationParams()
    model = lj.make_model(p.rho, p.kappa, 1, mother="held")
    w = np.linspace(-6.0, -0.2, n)
    xi = np.stack([np.asarray(lj.initial_reduced(model, 0.0, wi, prestretch=True)) for wi in w])
    pts = xi @ pc.section_matrix(p, 1).T
    print(f"device: {jax.devices()[0]}, batch {n} section points, situation 1")
    t_p, m = timed(lambda: pc.poincare_map(p, 1, pts, jacobian=False).image)
    print(f"primal map P                : {t_p:8.3f} s")
    rows = [
        ("DP variational, kink events", dict(kink="events")),
        ("DP variational, kink step  ", dict(kink="step")),
        ("DP jacfwd (ForwardMode)    ", dict(kink="step", tangent="jacfwd")),
    ]
    for name, kw in rows:
        t_j, _ = timed(lambda: pc.poincare_jacobian(p, 1, pts, **kw))
        print(f"{name} : {t_j:8.3f} s  = {t_j / t_p:6.1f} x primal")
    th = np.zeros(min(n, 64))
    ww = np.linspace(-6.0, -0.2, th.size)
    for method in ("refine", "restart"):
        t_c, c = timed(lambda: pc.poincare_points(p, 1, th, ww, orbits=10.0, method=method, max_points=64).t_s)
        print(f"poincare_points {method:8s} ({th.size} runs x 10 orbits): {t_c:8.3f} s")
    t1 = {}
    for method in ("refine", "restart"):
        t1[method], _ = timed(lambda: pc.poincare_points(p, 1, 0.0, -0.8, orbits=10.0, method=method, max_points=64).t_s, 3)
        print(f"poincare_points {method:8s} (1 run x 10 orbits): {t1[method]:8.4f} s")


if __name__ == "__main__":
    main()
