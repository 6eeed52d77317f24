"""Work-precision: error against wall time for the available integrators.

One pre-stretched situation-1 start without slack (theta0 = 0.3 rad, omega0/Omega = -0.5,
a pendulum-like motion whose tethers stay taut; paper parameters), integrated over one
orbit for a sweep of tolerances (atol = rtol / 10), single trajectory per solve:

- ``diffrax Tsit5 / Dopri5 / Dopri8``: ``diffrax.diffeqsolve`` + ``PIDController``,
  ``SaveAt(t1=True)``, the project's RHS (one compile per solver; tolerances traced);
- ``project tsit5 / dopri5 / dopri8``: the project's diagnostics loop
  (``ltsf_jax.solvers.loop.run_diagnostics`` with ``LoopSettings(solver=...)``; one compile per
  tolerance, since the settings are static);
- ``project blanes_moan4``: the same loop with the fixed-step symplectic splitting
  (``--steps`` steps per orbit; tolerances unused);
- ``numba Tsit5``: baseline (b) of ``_baselines.py`` on one trajectory (serial call);
- ``scipy DOP853 / RK45``: ``solve_ivp`` with the numba RHS (fewer tolerances; slow).

Reference: diffrax Dopri8 at rtol 1e-13, checked against scipy DOP853 at rtol 1e-13.
Error: final angle ``alpha(T)`` (every method; for the project's loop
``alpha(T) = alpha0 + total_rotation``) and max-norm final-state error in units of
L0 / Omega L0 (the project's loop: `Diagnostics.final_position`, ``.final_velocity``). Times: median of
``--repeats`` calls after a warm-up call, wall and process CPU.

Usage::

    python benchmarks/work_precision.py            # a few minutes
    python benchmarks/work_precision.py --smoke    # seconds
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _baselines as B  # noqa: E402  (enables float64)
import diffrax  # noqa: E402
import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.solvers.loop import run_diagnostics  # noqa: E402
from ltsf_jax.solvers.record import LoopSettings  # noqa: E402

THETA0, OMEGA = 0.3, -0.5


@eqx.filter_jit
def _project(model, y0, tau1, settings):
    return run_diagnostics(model, y0, tau1, settings)


def _final(diag):
    """The loop's final state as a ``(2, 3, 3)`` array (positions, velocities)."""
    return np.stack([np.asarray(diag.final_position), np.asarray(diag.final_velocity)])


def _time(fn, repeats):
    fn()  # warm-up (compile)
    walls, cpus, out = [], [], None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    return out, statistics.median(walls), statistics.median(cpus)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rtols", default="1e-5,1e-6,1e-7,1e-8,1e-9,1e-10")
    ap.add_argument("--scipy-rtols", default="1e-6,1e-8")
    ap.add_argument("--steps", default="256,512,1024,2048,4096", help="steps per orbit of the splitting")
    ap.add_argument("--orbits", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.rtols, args.scipy_rtols, args.steps, args.orbits, args.repeats = "1e-6", "1e-6", "512", 0.05, 1
    rtols = [float(r) for r in args.rtols.split(",")]
    scipy_rtols = [float(r) for r in args.scipy_rtols.split(",") if r]
    orbits = args.orbits
    tau1 = 2 * math.pi * orbits
    print(f"# work-precision — {time.strftime('%Y-%m-%d %H:%M')}\n")
    print(f"machine: {B.machine_line()}")
    print(f"load average at start: {os.getloadavg()}")
    print(f"start: situation 1, pre-stretched, theta0={THETA0}, omega0/Omega={OMEGA}, orbits={orbits}, atol=rtol/10\n")

    y0 = B.initial_states([THETA0], [OMEGA], prestretch=True)
    ref = B.reference_final(y0, orbits, 1e-13)[0]
    sc_ref = B.scipy_solve(y0, orbits, 1e-13, 1e-14, method="DOP853")["y1"][0]
    alpha_ref = float(B.final_angle(ref))
    print(f"reference: diffrax Dopri8 rtol 1e-13; vs scipy DOP853 rtol 1e-13: final state {np.abs(ref - sc_ref).max():.1e}, "
          f"final angle {float(B.angle_error(B.final_angle(sc_ref), alpha_ref)):.1e}\n")

    rows = []  # (method, setting, wall, cpu, steps, angle err, state err)

    def add(method, rtol, out, wall, cpu, steps, alpha, y1=None):
        setting = rtol if isinstance(rtol, str) else f"rtol {rtol:.0e}"
        rows.append((method, setting, wall, cpu, int(steps), float(B.angle_error(alpha, alpha_ref)),
                     float(np.abs(y1 - ref).max()) if y1 is not None else float("nan")))

    from ltsf_jax.solvers.budget import default_max_steps

    ms = default_max_steps(orbits) * 4
    for name, solver in (("Tsit5", diffrax.Tsit5()), ("Dopri5", diffrax.Dopri5()), ("Dopri8", diffrax.Dopri8())):
        solve = B.make_diffrax_solve(solver, max_steps=ms)
        for rtol in rtols:
            out, w, c = _time(lambda: jax.device_get(solve(jnp.asarray(y0), jnp.asarray(tau1), jnp.asarray(rtol),
                                                             jnp.asarray(rtol / 10))), args.repeats)
            add(f"diffrax {name}", rtol, out, w, c, out[1][0], B.final_angle(out[0][0]), out[0][0])

    model = lj.make_model(B.RHO, B.KAPPA, 1)
    for solver in ("tsit5", "dopri5", "dopri8"):
        for rtol in rtols:
            st = LoopSettings(rtol=rtol, atol=rtol / 10, max_steps=ms, solver=solver)
            out, w, c = _time(lambda: jax.device_get(_project(model, jnp.asarray(y0[0]), jnp.asarray(tau1), st)),
                              args.repeats)
            add(f"project {solver}", rtol, out, w, c, out.num_steps, THETA0 + float(out.total_rotation), _final(out))
    for spo in (int(k) for k in args.steps.split(",")):
        st = LoopSettings(solver="blanes_moan4", steps_per_orbit=spo, max_steps=ms)
        out, w, c = _time(lambda: jax.device_get(_project(model, jnp.asarray(y0[0]), jnp.asarray(tau1), st)), args.repeats)
        add("project blanes_moan4", f"{spo} steps / orbit", out, w, c, out.num_steps, THETA0 + float(out.total_rotation), _final(out))

    B.numba_warmup()
    for rtol in rtols:
        out, w, c = _time(lambda: B.numba_tsit5(y0, orbits, rtol, rtol / 10, max_steps=ms), args.repeats)
        add("numba Tsit5", rtol, out, w, c, out["num_steps"][0], B.final_angle(out["y1"][0]), out["y1"][0])

    for method in ("DOP853", "RK45"):
        for rtol in scipy_rtols:
            out, w, c = _time(lambda: B.scipy_solve(y0, orbits, rtol, rtol / 10, method=method), 1)
            add(f"scipy {method}", rtol, out, w, c, out["num_steps"][0], B.final_angle(out["y1"][0]), out["y1"][0])

    print("| method | setting | wall ms / orbit | CPU ms / orbit | steps / orbit | final-angle err [rad] | final-state err |")
    print("|---|---|---|---|---|---|---|")
    for m, r, w, c, s, ea, es in rows:
        es_s = f"{es:.1e}" if math.isfinite(es) else "n/a"
        print(f"| {m} | {r} | {1e3 * w / orbits:.2f} | {1e3 * c / orbits:.2f} | {s / orbits:.0f} | {ea:.1e} | {es_s} |")

    # time at matched accuracy: log-log interpolation of wall time at given final-angle errors
    targets = (1e-9, 1e-11, 1e-12)
    print("\nWall ms / orbit at matched final-angle error (log-log interpolation; '-' outside the measured range):\n")
    print("| method | " + " | ".join(f"err {t:.0e}" for t in targets) + " |")
    print("|---|" + "---|" * len(targets))
    for m in dict.fromkeys(r[0] for r in rows):
        pts = sorted((r[5], r[2]) for r in rows if r[0] == m and r[5] > 0)
        cells = []
        for t in targets:
            val = "-"
            for (e1, w1), (e2, w2) in zip(pts, pts[1:]):
                if e1 <= t <= e2 and e2 > e1:
                    f = (math.log(t) - math.log(e1)) / (math.log(e2) - math.log(e1))
                    val = f"{1e3 * math.exp(math.log(w1) + f * (math.log(w2) - math.log(w1))) / orbits:.2f}"
                    break
            cells.append(val)
        print(f"| {m} | " + " | ".join(cells) + " |")
    print(f"\nload average at end: {os.getloadavg()}")


if __name__ == "__main__":
    main()
