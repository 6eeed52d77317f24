"""Kink-aware sub-steps for the fixed-step splitting: do they buy accuracy on a domain map?

Each switch of the tension law (slack <-> taut, docs/model.md §1 P3-P4) is a kink in the force
that caps a fixed-step method's order. This measures one remedy on the sweep's
unstretched situation-1 starts: every step of ``solver="blanes_moan4"`` taken as two
sub-steps, split at the first predicted switch inside it (the root of the tether strain's
second-order Taylor polynomial in time, from the state and its acceleration), at the
midpoint when none is predicted. Its cost is that of twice the steps, so it is compared
with the plain splitting at the same and at twice that cost, all against diffrax's
Dopri8 at rtol 1e-13 on the same 12-component in-plane model, at a short horizon and at
one orbit. (Not adopted in the library: see `benchmarks/README.md`.)

Usage::

    python benchmarks/kink_substeps.py                 # 64 starts, 0.1 and 1 orbit: ~1 minute
    python benchmarks/kink_substeps.py --smoke         # seconds
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.solvers.backend import OwnBuffer  # noqa: E402
from ltsf_jax.solvers.layouts import splitting_parts  # noqa: E402
from ltsf_jax.solvers.record import LoopSettings  # noqa: E402
from ltsf_jax.solvers.stepper import BLANES_MOAN_6B, splitting_step  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def first_switch(y, g, h, eps: float = 1e-3):
    """Time in ``(eps h, (1 - eps) h)`` of the first predicted tension switch of either
    tether, ``h`` if none: the root of ``s + s' t + s'' t^2 / 2`` for the strain ``s`` of
    S0-S1 and S0-S2 (in-plane layout: positions of S0, S1, S2, then their velocities;
    ``g``: the velocity-free accelerations, Coriolis ``(2 v_z, -2 v_x)`` added here)."""
    acc = [(g[2 * b] + 2.0 * y[7 + 2 * b], g[2 * b + 1] - 2.0 * y[6 + 2 * b]) for b in range(3)]
    best = h
    for b in (1, 2):
        d = [y[2 * b + k] - y[k] for k in range(2)]
        v = [y[6 + 2 * b + k] - y[6 + k] for k in range(2)]
        a = [acc[b][k] - acc[0][k] for k in range(2)]
        r = jnp.sqrt(d[0] ** 2 + d[1] ** 2)
        s0, s1 = r - 1.0, (d[0] * v[0] + d[1] * v[1]) / r
        s2 = (v[0] ** 2 + v[1] ** 2 + d[0] * a[0] + d[1] * a[1] - s1 ** 2) / r
        disc = s1 * s1 - 2.0 * s2 * s0
        q = -0.5 * (s1 + jnp.where(s1 >= 0, 1.0, -1.0) * jnp.sqrt(jnp.maximum(disc, 0.0)))  # stable roots
        for t in (s0 / jnp.where(q != 0, q, jnp.inf), q / jnp.where(s2 != 0, 0.5 * s2, jnp.inf)):
            ok = (disc >= 0) & (t > eps * h) & (t < (1.0 - eps) * h)
            best = jnp.where(ok & (t < best), t, best)
    return best


def make_runner(model, system, tau1: float):
    def step(y, g, dt):
        parts = splitting_parts(system, model, dt, BLANES_MOAN_6B, OwnBuffer(1.0))
        return splitting_step(*parts, 0.0, y, g, dt)

    def run(y0, n: int, kink_aware: bool):
        h = tau1 / n
        y = tuple(y0)
        g = splitting_parts(system, model, h, BLANES_MOAN_6B, OwnBuffer(1.0)).kick_field(0.0, y)

        def body(carry, _):
            y, g, switches = carry
            if not kink_aware:
                return (*step(y, g, h), switches), None
            t = first_switch(y, g, h)
            t_split = jnp.where(t < h, t, 0.5 * h)
            y, g = step(*step(y, g, t_split), h - t_split)
            return (y, g, switches + (t < h)), None

        (y, _, switches), _ = jax.lax.scan(body, (y, g, 0), None, length=n)
        return jnp.stack(y), switches

    return run


def main(argv=None):
    import _baselines as B

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=64, help="starts (domain-map points of sweep_throughput.py)")
    ap.add_argument("--orbits", default="0.1,1", help="horizons")
    ap.add_argument("--steps", type=int, default=1024, help="steps per orbit of the kink-aware splitting")
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.n, args.orbits, args.steps = 4, "0.02", 256
    p = lj.FormationParams()
    model = lj.make_model(p.rho, p.kappa, 1)
    system = LoopSettings(solver="blanes_moan4").layout(model, stacked=False)  # the 12 in-plane components
    if system.coriolis != ((6, 7), (8, 9), (10, 11)):  # `first_switch` reads this layout
        raise SystemExit(f"unexpected state layout of the in-plane loop: Coriolis pairs {system.coriolis}")
    th, om = B.sample_points(args.n)
    y0 = jax.vmap(lambda t, w: jnp.stack(system.state(lj.initial_full(model, t, w))))(jnp.asarray(th), jnp.asarray(om))
    print(f"# kink-aware sub-steps of the splitting — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"machine: {B.machine_line()}")
    print(f"situation 1, {args.n} unstretched domain-map starts; reference: diffrax Dopri8, rtol 1e-13, atol 1e-14\n")
    print("| orbits | method | kick fields per orbit | state error median / p90 | final-angle error median / p90 [rad] "
          "| predicted switches per run |")
    print("|---|---|---|---|---|---|")
    angle = lambda y: np.arctan2(y[:, 2] - y[:, 0], y[:, 3] - y[:, 1])  # S1 about S0 in the x-z plane
    k = args.steps
    for orbits in (float(x) for x in args.orbits.split(",")):
        tau1 = 2.0 * math.pi * orbits
        field = diffrax.ODETerm(lambda t, y, _: jnp.stack(system.field(t, tuple(y), model)))
        solve = lambda y: diffrax.diffeqsolve(field, diffrax.Dopri8(), 0.0, tau1, 1e-3, y, max_steps=10**6,
                                              stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-14)).ys[-1]
        ref = np.asarray(jax.jit(jax.vmap(solve))(y0))
        run = make_runner(model, system, tau1)
        for label, steps, kink_aware in [("plain", k, False), ("plain", 2 * k, False), ("kink-aware", k, True),
                                         ("plain", 4 * k, False), ("kink-aware", 2 * k, True)]:
            n = max(1, round(steps * orbits))
            y, switches = jax.jit(jax.vmap(lambda y: run(y, n, kink_aware)))(y0)
            y = np.asarray(y)
            e = np.max(np.abs(y - ref), axis=1)
            ea = np.abs(angle(y) - angle(ref))
            fields = 6 * steps * (2 if kink_aware else 1)
            print(f"| {orbits:g} | {label}, {steps} steps / orbit | {fields} | {np.median(e):.1e} / {np.quantile(e, 0.9):.1e} | "
                  f"{np.median(ea):.1e} / {np.quantile(ea, 0.9):.1e} | {np.mean(switches):.0f} |")


if __name__ == "__main__":
    main()
