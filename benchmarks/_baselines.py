"""Shared code of the benchmarks: baselines, reference solutions, error measures.

Baselines, all on the paper's situation-1 model (free mother, tension-only
tethers, Coriolis, stable gravity form of docs/model.md §1) in the internal L0 unit
(lengths / L0, time tau = Omega t), same tolerances and the same integral step-size rule
as the project's loop (`ltsf_jax.solvers.loop`: RMS norm, safety 0.9, factor in [0.2, 10],
initial step 1/50 of a tether period):

(a) `diffrax_vmap`: plain ``jax.vmap`` over ``diffrax.diffeqsolve`` (Tsit5 or another
    diffrax solver, ``PIDController``, ``SaveAt(t1=True)``) with the project's RHS
    ``ltsf_jax.full_vector_field``;
(b) `numba_tsit5`: an ``njit(parallel=True)`` adaptive Tsit5 loop, ``prange`` over
    initial conditions, with its own scalar RHS (`_rhs`) and the same per-step diagnostics
    as the project's loop (minimum distances, unwrapped angle, sign changes of the spin
    rate, slack time, Jacobi drift), so its output can be classified;
(c) `scipy_solve`: ``scipy.integrate.solve_ivp`` (RK45 or DOP853) per initial condition,
    with the numba RHS as its ``fun`` (the most favourable RHS for scipy; its cost is the
    per-step Python overhead).

Reference: `reference_final` integrates with diffrax ``Dopri8`` at rtol 1e-12 (a
different, 8th-order pair), the common error measure is the final angle
``alpha(T) = atan2(x1 - x0, z1 - z0)`` (the only end quantity the project's diagnostics
loop returns: ``alpha0 + total_rotation``).
"""

from __future__ import annotations

import functools
import math
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import ltsf_jax as lj  # noqa: E402
from ltsf_jax.solvers.budget import default_max_steps  # noqa: E402

PARAMS = lj.FormationParams()
RHO, KAPPA = float(PARAMS.rho), float(PARAMS.kappa)
DT0 = 0.02 * 2.0 * math.pi / math.sqrt(KAPPA)  # the project's initial step
TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------------------
# initial conditions
# --------------------------------------------------------------------------------------
def sample_points(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``n`` domain-map points: theta0 uniform in (-1.5, 1.5), omega_ratio in [-6, 6].

    The first ``k`` points are the same for every ``n >= k`` (reference lanes).
    """
    u = np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 2))
    return 1.5 * u[:, 0], 6.0 * u[:, 1]


@functools.lru_cache(maxsize=None)
def _initializer(prestretch: bool):
    model = lj.make_model(RHO, KAPPA, 1)
    return jax.jit(jax.vmap(lambda t, w: lj.initial_full(model, t, w, prestretch)))


def initial_states(theta0, omega_ratio, prestretch: bool = False) -> np.ndarray:
    """Full states ``(n, 2, 3, 3)`` from the project's `initial_full` (docs/model.md §4)."""
    f = _initializer(bool(prestretch))
    return np.asarray(f(jnp.asarray(theta0, float), jnp.asarray(omega_ratio, float)))


def final_angle(y: np.ndarray) -> np.ndarray:
    """Angle of S1 about S0 in the x-z plane, ``atan2(a, b)``, from states ``(..., 2, 3, 3)``."""
    rel = y[..., 0, 1, :] - y[..., 0, 0, :]
    return np.arctan2(rel[..., 0], rel[..., 2])


def angle_error(a, b) -> np.ndarray:
    """``|a - b|`` wrapped into [0, pi]."""
    d = np.asarray(a) - np.asarray(b)
    return np.abs(d - TWO_PI * np.round(d / TWO_PI))


# --------------------------------------------------------------------------------------
# (a) plain vmapped diffrax
# --------------------------------------------------------------------------------------
def _field(t, y, model):
    return lj.full_vector_field(t, y, model)


def make_diffrax_solve(solver=None, max_steps: int = 20480, dt0: float | None = DT0):
    """A jitted ``(y0 (n,2,3,3), tau1, rtol, atol) -> (y1, num_accepted, num_steps, result)``.

    ``rtol``/``atol`` are traced (one compile serves a tolerance sweep).
    """
    solver = diffrax.Tsit5() if solver is None else solver
    model = lj.make_model(RHO, KAPPA, 1)
    term = diffrax.ODETerm(_field)

    def one(y0, tau1, rtol, atol):
        sol = diffrax.diffeqsolve(
            term, solver, t0=0.0, t1=tau1, dt0=dt0, y0=y0, args=model,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            max_steps=max_steps, throw=False,
        )
        return sol.ys[-1], sol.stats["num_accepted_steps"], sol.stats["num_steps"], sol.result._value

    return jax.jit(jax.vmap(one, in_axes=(0, None, None, None)))


def diffrax_vmap(y0: np.ndarray, orbits: float, rtol: float, atol: float, chunk_size: int = 256, solve=None):
    """Baseline (a) in chunks of ``chunk_size`` (last one padded); returns a dict of numpy arrays."""
    solve = make_diffrax_solve(max_steps=default_max_steps(orbits)) if solve is None else solve
    n = y0.shape[0]
    chunk_size = min(chunk_size, n)
    n_chunks = math.ceil(n / chunk_size)
    yp = np.concatenate([y0, np.repeat(y0[-1:], n_chunks * chunk_size - n, axis=0)])
    tau1 = jnp.asarray(TWO_PI * orbits)
    outs = []
    for k in range(n_chunks):
        sl = slice(k * chunk_size, (k + 1) * chunk_size)
        outs.append(jax.device_get(solve(jnp.asarray(yp[sl]), tau1, jnp.asarray(rtol), jnp.asarray(atol))))
    y1, acc, steps, res = (np.concatenate([o[i] for o in outs])[:n] for i in range(4))
    return {"y1": y1, "num_steps": acc, "num_tries": steps, "status": res}


# --------------------------------------------------------------------------------------
# (b) numba adaptive Tsit5
# --------------------------------------------------------------------------------------
_TAB = diffrax.Tsit5.tableau
_C = np.array(_TAB.c, dtype=np.float64)  # stages 2..7
_A = np.zeros((6, 6))
for _i, _row in enumerate(_TAB.a_lower):
    _A[_i, : len(_row)] = np.asarray(_row)
_B = np.array(_TAB.b_sol, dtype=np.float64)  # 7 weights (last = 0, FSAL)
_E = np.array(_TAB.b_error, dtype=np.float64)
_SAFETY, _FMIN, _FMAX, _ORDER = 0.9, 0.2, 10.0, 5.0


@numba.njit(cache=True, fastmath=False, inline="always")
def _tidal_s(x, y, z, rho):
    s = (x * x + y * y + z * z - 2.0 * rho * z) / (rho * rho)
    return s


@numba.njit(cache=True, inline="always")
def _rhs(y, out, rho, kappa):
    """Situation 1, free mother, no control: ``y`` flat (18,) = [r0, r1, r2, v0, v1, v2]."""
    for i in range(3):
        x, yy, z = y[3 * i], y[3 * i + 1], y[3 * i + 2]
        vx, vy, vz = y[9 + 3 * i], y[9 + 3 * i + 1], y[9 + 3 * i + 2]
        s = _tidal_s(x, yy, z, rho)
        w = math.sqrt(1.0 + s)
        c = 1.0 / ((1.0 + s) * w)
        f = s * (3.0 + 3.0 * s + s * s) / (1.0 + (1.0 + s) * w)
        fs = f * c
        out[3 * i] = vx
        out[3 * i + 1] = vy
        out[3 * i + 2] = vz
        out[9 + 3 * i] = x * fs + 2.0 * vz
        out[9 + 3 * i + 1] = -yy * c
        out[9 + 3 * i + 2] = (z - rho) * fs - 2.0 * vx
    for k in (1, 2):
        sx = y[3 * k] - y[0]
        sy = y[3 * k + 1] - y[1]
        sz = y[3 * k + 2] - y[2]
        d = math.sqrt(sx * sx + sy * sy + sz * sz)
        e = d - 1.0
        if e > 0.0:
            g = kappa * e / d
            out[9 + 3 * k] -= g * sx
            out[9 + 3 * k + 1] -= g * sy
            out[9 + 3 * k + 2] -= g * sz
            out[9] += g * sx
            out[10] += g * sy
            out[11] += g * sz


@numba.njit(cache=True)
def rhs_flat(y, rho, kappa):
    """Allocating wrapper of `_rhs` (for scipy)."""
    out = np.empty(18)
    _rhs(y, out, rho, kappa)
    return out


@numba.njit(cache=True, inline="always")
def _jacobi(y, rho, kappa):
    J = 0.0
    for i in range(3):
        x, yy, z = y[3 * i], y[3 * i + 1], y[3 * i + 2]
        J += 0.5 * (y[9 + 3 * i] ** 2 + y[10 + 3 * i] ** 2 + y[11 + 3 * i] ** 2)
        s = _tidal_s(x, yy, z, rho)
        w = math.sqrt(1.0 + s)
        rs = s * rho
        J += 0.5 * yy * yy - rs * rs * (2.0 + w) / (2.0 * w * (1.0 + w) ** 2)
    for k in (1, 2):
        sx, sy, sz = y[3 * k] - y[0], y[3 * k + 1] - y[1], y[3 * k + 2] - y[2]
        e = math.sqrt(sx * sx + sy * sy + sz * sz) - 1.0
        if e > 0.0:
            J += 0.5 * kappa * e * e
    return J


@numba.njit(cache=True, inline="always")
def _observe(y):
    a, b = y[3] - y[0], y[5] - y[2]
    da, db = y[12] - y[9], y[14] - y[11]
    alpha = math.atan2(a, b)
    omega = (b * da - a * db) / (a * a + b * b)
    d1 = math.sqrt(a * a + (y[4] - y[1]) ** 2 + b * b)
    d2 = math.sqrt((y[6] - y[0]) ** 2 + (y[7] - y[1]) ** 2 + (y[8] - y[2]) ** 2)
    return alpha, omega, d1, d2


# per-run fold of the diagnostics, shared by (b) and (b'): ``st`` = [min d01, min d02,
# max |alpha|, total rotation, sign changes, slack fraction, Jacobi drift, accepted steps,
# alpha0, Jacobi integral at 0, previous alpha, previous sign of the spin rate]
_FOLD = 12


@numba.njit(cache=True, inline="always")
def _fold_start(st, y, rho, kappa):
    alpha0, omega0, d1, d2 = _observe(y)
    st[0], st[1], st[2], st[3], st[4], st[5], st[6], st[7] = d1, d2, abs(alpha0), 0.0, 0.0, 0.0, 0.0, 0.0
    st[8], st[9], st[10] = alpha0, _jacobi(y, rho, kappa), alpha0
    st[11] = 1.0 if omega0 > 0 else (-1.0 if omega0 < 0 else 0.0)


@numba.njit(cache=True, inline="always")
def _fold(st, y1, dt, tau1, rho, kappa):
    """Fold the accepted state ``y1`` (flat (18,)) after a step ``dt`` into ``st``."""
    alpha1, omega1, e1, e2 = _observe(y1)
    da = alpha1 - st[10]
    da -= 2.0 * math.pi * round(da / (2.0 * math.pi))
    st[3] += da
    ang = st[8] + st[3]
    st[0] = min(st[0], e1)
    st[1] = min(st[1], e2)
    st[2] = max(st[2], abs(ang))
    sg = 1.0 if omega1 > 0 else (-1.0 if omega1 < 0 else 0.0)
    if sg != 0.0 and st[11] != 0.0 and sg != st[11]:
        st[4] += 1.0
    if sg != 0.0:
        st[11] = sg
    if e1 < 1.0 or e2 < 1.0:
        st[5] += dt / tau1
    st[6] = max(st[6], abs(_jacobi(y1, rho, kappa) - st[9]))
    st[7] += 1.0
    st[10] = alpha1


@numba.njit(cache=True, inline="always")
def _fold_out(st, diag, tau, tau1, alive, tries):
    for i in range(8):
        diag[i] = st[i]
    diag[8] = 0.0 if tau >= tau1 else (1.0 if alive else 2.0)
    diag[9] = tries


@numba.njit(cache=True, inline="always")
def _controller(err, dt, tau1):
    """The project's step-size rule: ``(accept, next dt, alive)`` from the error ratio."""
    finite = math.isfinite(err)
    if err > 0.0:
        factor = _SAFETY * err ** (-1.0 / _ORDER)
    else:
        factor = _FMAX
    factor = min(max(factor, _FMIN), _FMAX) if finite else _FMIN
    return finite and err <= 1.0, dt * factor, dt * factor > 1e-12 * tau1


@numba.njit(cache=True)
def _tsit5_one(y0, tau1, rtol, atol, max_steps, rho, kappa, dt0, yout, diag):
    """Adaptive Tsit5 with the project's controller and diagnostics; writes ``yout``, ``diag``.

    ``diag`` = [min d01, min d02, max |alpha|, total rotation, sign changes, slack
    fraction, Jacobi drift, accepted steps, status (0 ok, 1 max steps, 2 underflow), tries].
    """
    n = 18
    y = y0.copy()
    k = np.empty((7, n))
    yi = np.empty(n)
    y1 = np.empty(n)
    st = np.empty(_FOLD)
    _rhs(y, k[0], rho, kappa)
    _fold_start(st, y, rho, kappa)
    tau, dt, tries, alive = 0.0, dt0, 0, True
    while alive and tau < tau1 and tries < max_steps:
        dt = min(dt, tau1 - tau)
        for s in range(6):
            for j in range(n):
                acc = 0.0
                for m in range(s + 1):
                    acc += _A[s, m] * k[m, j]
                yi[j] = y[j] + dt * acc
            _rhs(yi, k[s + 1], rho, kappa)
        # stage 7 is at the solution (b_sol = a_lower[5], FSAL): yi holds y1
        err2 = 0.0
        finite = True
        for j in range(n):
            y1[j] = yi[j]
            e = 0.0
            for m in range(7):
                e += _E[m] * k[m, j]
            e *= dt
            sc = atol + rtol * max(abs(y[j]), abs(y1[j]))
            r = e / sc
            err2 += r * r
            if not math.isfinite(y1[j]):
                finite = False
        err = math.sqrt(err2 / n) if finite else math.nan
        accept, dt_next, alive = _controller(err, dt, tau1)
        if accept:
            _fold(st, y1, dt, tau1, rho, kappa)
            tau += dt
            for j in range(n):
                y[j] = y1[j]
                k[0, j] = k[6, j]
        dt = dt_next
        tries += 1
    for j in range(n):
        yout[j] = y[j]
    _fold_out(st, diag, tau, tau1, alive, tries)


@numba.njit(cache=True, parallel=True)
def _tsit5_batch(y0s, tau1, rtol, atol, max_steps, rho, kappa, dt0, yout, diag):
    for i in numba.prange(y0s.shape[0]):
        _tsit5_one(y0s[i], tau1, rtol, atol, max_steps, rho, kappa, dt0, yout[i], diag[i])


NUMBA_DIAG = ("min_distance_01", "min_distance_02", "max_abs_angle", "total_rotation", "spin_sign_changes",
              "slack_fraction", "jacobi_drift", "num_steps", "status", "num_tries")


def numba_tsit5(y0: np.ndarray, orbits: float, rtol: float, atol: float, max_steps: int | None = None) -> dict:
    """Baseline (b) over ``y0`` (n, 2, 3, 3) on all numba threads; dict of numpy arrays."""
    n = y0.shape[0]
    flat = np.ascontiguousarray(y0.reshape(n, 18), dtype=np.float64)
    yout = np.empty_like(flat)
    diag = np.empty((n, len(NUMBA_DIAG)))
    ms = default_max_steps(orbits) if max_steps is None else int(max_steps)
    if n == 1:  # one trajectory: skip the thread pool's launch cost (~7 ms CPU here)
        _tsit5_one(flat[0], TWO_PI * orbits, rtol, atol, ms, RHO, KAPPA, DT0, yout[0], diag[0])
    else:
        _tsit5_batch(flat, TWO_PI * orbits, rtol, atol, ms, RHO, KAPPA, DT0, yout, diag)
    return _numba_out(yout, diag)


def _numba_out(yout: np.ndarray, diag: np.ndarray) -> dict:
    out = {name: diag[:, i] for i, name in enumerate(NUMBA_DIAG)}
    for name in ("spin_sign_changes", "num_steps", "status", "num_tries"):
        out[name] = out[name].astype(np.int64)
    out["y1"] = yout.reshape(-1, 2, 3, 3)
    return out


# --------------------------------------------------------------------------------------
# (b') numba adaptive Tsit5, SIMD across lanes
# --------------------------------------------------------------------------------------
LANES = 16  # runs stepped together in one block (measured best of 8, 16, 64 on this CPU)
_PLANE = 12  # in-plane state per lane: x, z of S0, S1, S2, then their x', z'


@numba.njit(cache=True, inline="always", error_model="numpy")
def _gravity_fs(x, z, rho):
    """`_rhs`'s gravity + centrifugal factor ``f c`` at ``y = 0``."""
    s = _tidal_s(x, 0.0, z, rho)
    w = math.sqrt(1.0 + s)
    c = 1.0 / ((1.0 + s) * w)
    return s * (3.0 + 3.0 * s + s * s) / (1.0 + (1.0 + s) * w) * c


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rhs_plane(x0, z0, x1, z1, x2, z2, vx0, vz0, vx1, vz1, vx2, vz2, rho, kappa):
    """`_rhs` on the 12 in-plane components (situation 1 keeps y = 0 exactly), as scalars,
    branch-free (the tension law as ``max(d - 1, 0)``) so that a loop over lanes vectorizes."""
    f0, f1, f2 = _gravity_fs(x0, z0, rho), _gravity_fs(x1, z1, rho), _gravity_fs(x2, z2, rho)
    sx1, sz1, sx2, sz2 = x1 - x0, z1 - z0, x2 - x0, z2 - z0
    d1, d2 = math.sqrt(sx1 * sx1 + sz1 * sz1), math.sqrt(sx2 * sx2 + sz2 * sz2)
    g1, g2 = kappa * max(d1 - 1.0, 0.0) / d1, kappa * max(d2 - 1.0, 0.0) / d2
    return (vx0, vz0, vx1, vz1, vx2, vz2,
            ((x0 * f0 + 2.0 * vz0) + g1 * sx1) + g2 * sx2, (((z0 - rho) * f0 - 2.0 * vx0) + g1 * sz1) + g2 * sz2,
            (x1 * f1 + 2.0 * vz1) - g1 * sx1, ((z1 - rho) * f1 - 2.0 * vx1) - g1 * sz1,
            (x2 * f2 + 2.0 * vz2) - g2 * sx2, ((z2 - rho) * f2 - 2.0 * vx2) - g2 * sz2)


def _lane_step_source() -> str:
    """Source of ``_lane_step``: one Tsit5 step of every lane, each lane's step written out
    as straight-line code (stages, solution, error norm) so that its intermediates stay in
    registers and the loop over lanes compiles to vector instructions. The sums keep the
    order of `_tsit5_one`, so both take the same steps."""
    n = _PLANE
    ks = lambda m: ", ".join(f"k{m}_{c}" for c in range(n))
    lines = ["def _lane_step(Y, K0, Y1, K6, ERR, DT, rho, kappa, rtol, atol):", "    for j in range(LANES):",
             "        dt = DT[j]"]
    lines += [f"        y{c} = Y[{c}, j]; k0_{c} = K0[{c}, j]" for c in range(n)]
    for st in range(6):
        for c in range(n):
            terms = " + ".join(f"{float(_A[st, m])!r} * k{m}_{c}" for m in range(st + 1))
            lines.append(f"        s{c} = y{c} + dt * ({terms})")
        lines.append(f"        {ks(st + 1)} = _rhs_plane({', '.join(f's{c}' for c in range(n))}, rho, kappa)")
    lines.append("        err2 = 0.0")
    for c in range(n):
        terms = " + ".join(f"{float(_E[m])!r} * k{m}_{c}" for m in range(7))
        lines += [f"        r = dt * ({terms}) / (atol + rtol * max(abs(y{c}), abs(s{c})))",
                  "        err2 += r * r", f"        Y1[{c}, j] = s{c}; K6[{c}, j] = k6_{c}"]
    lines.append("        ERR[j] = err2")
    return "\n".join(lines)


_ns = {"LANES": LANES, "_rhs_plane": _rhs_plane, "max": max, "abs": abs}
exec(_lane_step_source(), _ns)  # generated source: not cacheable, compiled once per process (~s)
_lane_step = numba.njit(inline="always", error_model="numpy")(_ns["_lane_step"])
_PLANE_INDEX = np.array([0, 2, 3, 5, 6, 8, 9, 11, 12, 14, 15, 17])  # flat (18,) index of each in-plane component


@numba.njit(error_model="numpy")
def _lane_block(y0s, runs, tau1, rtol, atol, max_steps, rho, kappa, dt0, yout, diag):
    """Runs ``runs`` (rows of ``y0s`` (n, 18)) on `LANES` lanes: a lane whose run ends
    writes it out and takes the next one (the queue of `ltsf_jax.solvers.loop.run_queue`)."""
    Y, Y1 = np.zeros((_PLANE, LANES)), np.zeros((_PLANE, LANES))
    K0, K6 = np.zeros((_PLANE, LANES)), np.zeros((_PLANE, LANES))
    ERR, DT = np.zeros(LANES), np.full(LANES, dt0)
    run, tau, dt, tries = np.full(LANES, -1), np.zeros(LANES), np.zeros(LANES), np.zeros(LANES, np.int64)
    alive = np.zeros(LANES, np.bool_)
    st = np.zeros((LANES, _FOLD))
    flat = np.zeros(18)
    nxt, busy = 0, 0
    while True:
        for j in range(LANES):
            if run[j] >= 0 and not (alive[j] and tau[j] < tau1 and tries[j] < max_steps):
                for c in range(_PLANE):
                    yout[run[j], _PLANE_INDEX[c]] = Y[c, j]
                _fold_out(st[j], diag[run[j]], tau[j], tau1, alive[j], tries[j])
                run[j], busy = -1, busy - 1
            if run[j] < 0 and nxt < runs.size:
                run[j], nxt, busy = runs[nxt], nxt + 1, busy + 1
                y = y0s[run[j]]
                yout[run[j]] = y  # out-of-plane components stay as they start (zero)
                for c in range(_PLANE):
                    Y[c, j] = y[_PLANE_INDEX[c]]
                k = _rhs_plane(Y[0, j], Y[1, j], Y[2, j], Y[3, j], Y[4, j], Y[5, j], Y[6, j], Y[7, j], Y[8, j],
                               Y[9, j], Y[10, j], Y[11, j], rho, kappa)
                for c in range(_PLANE):
                    K0[c, j] = k[c]
                _fold_start(st[j], y, rho, kappa)
                tau[j], dt[j], tries[j], alive[j] = 0.0, dt0, 0, True
        if busy == 0:
            return
        for j in range(LANES):
            DT[j] = min(dt[j], tau1 - tau[j]) if run[j] >= 0 else dt0  # idle lanes step their last state
        _lane_step(Y, K0, Y1, K6, ERR, DT, rho, kappa, rtol, atol)
        for j in range(LANES):
            if run[j] < 0:
                continue
            finite = True
            for c in range(_PLANE):
                finite &= math.isfinite(Y1[c, j])
            err = math.sqrt(ERR[j] / 18.0) if finite else math.nan  # the 18-state norm (y = 0 exactly)
            accept, dt[j], alive[j] = _controller(err, DT[j], tau1)
            if accept:
                for c in range(_PLANE):
                    flat[_PLANE_INDEX[c]] = Y1[c, j]
                _fold(st[j], flat, DT[j], tau1, rho, kappa)
                tau[j] += DT[j]
                for c in range(_PLANE):
                    Y[c, j], K0[c, j] = Y1[c, j], K6[c, j]
            tries[j] += 1


@numba.njit(parallel=True, error_model="numpy")
def _lane_batch(y0s, order, blocks, tau1, rtol, atol, max_steps, rho, kappa, dt0, yout, diag):
    for b in numba.prange(blocks):
        _lane_block(y0s, order[b::blocks], tau1, rtol, atol, max_steps, rho, kappa, dt0, yout, diag)


def lane_blocks(n: int, runs_per_lane: int = 8) -> int:
    """Blocks of `numba_lanes` for ``n`` runs: ~``runs_per_lane`` runs per lane, at least one per thread."""
    return min(n, max(numba.get_num_threads(), n // (LANES * runs_per_lane)))


def numba_lanes(y0: np.ndarray, orbits: float, rtol: float, atol: float, max_steps: int | None = None,
                runs_per_lane: int = 8) -> dict:
    """Baseline (b'): `numba_tsit5`'s steps and diagnostics, `LANES` runs per SIMD block.

    Situation 1 in-plane starts only. Runs go longest first (largest initial relative
    speed, i.e. ``|omega0|``), dealt round-robin to ``n / (LANES runs_per_lane)`` blocks
    spread over the numba threads (`lane_blocks`). Same output as `numba_tsit5`.
    """
    n = y0.shape[0]
    flat = np.ascontiguousarray(y0.reshape(n, 18), dtype=np.float64)
    if np.any(flat[:, 1::3] != 0.0):
        raise ValueError("numba_lanes integrates in-plane (y = 0) situation-1 starts only")
    order = np.argsort(-np.hypot(flat[:, 12] - flat[:, 9], flat[:, 14] - flat[:, 11]), kind="stable")
    yout, diag = np.zeros_like(flat), np.zeros((n, len(NUMBA_DIAG)))
    ms = default_max_steps(orbits) if max_steps is None else int(max_steps)
    _lane_batch(flat, order, lane_blocks(n, runs_per_lane), TWO_PI * orbits, rtol, atol, ms, RHO, KAPPA, DT0, yout, diag)
    return _numba_out(yout, diag)


def numba_classes(out: dict, collapse_threshold: float = 0.95) -> np.ndarray:
    """Motion codes of the numba diagnostics, via the project's `classify`."""
    fields = {k: jnp.asarray(out[k]) for k in ("min_distance_01", "min_distance_02", "max_abs_angle", "total_rotation",
                                                 "spin_sign_changes", "slack_fraction", "jacobi_drift", "num_steps", "status")}
    fields["angle_min"] = fields["angle_max"] = jnp.zeros_like(fields["total_rotation"])  # unused by classify
    fields["num_rejected_steps"] = jnp.asarray(out["num_tries"] - out["num_steps"])
    return np.asarray(lj.classify(lj.Diagnostics(**fields), collapse_threshold))


def numba_warmup(lanes: bool = False):
    """Compile (or load from cache) the numba kernels (``lanes``: also `numba_lanes`'s,
    compiled afresh in every process); returns the seconds it took."""
    t = time.perf_counter()
    y0 = initial_states(np.array([0.1, 0.2]), np.array([-1.0, 1.0]))
    if lanes:
        numba_lanes(y0, 0.01, 1e-6, 1e-7)
    numba_tsit5(y0, 0.01, 1e-6, 1e-7)
    numba_tsit5(y0[:1], 0.01, 1e-6, 1e-7)
    rhs_flat(y0[0].reshape(18), RHO, KAPPA)
    return time.perf_counter() - t


# --------------------------------------------------------------------------------------
# (c) scipy
# --------------------------------------------------------------------------------------
def python_rhs(y, rho, kappa):
    """`_rhs` interpreted (numba's ``py_func``; only its gravity helper stays compiled):
    the right-hand side as a Python user hands it to scipy."""
    out = np.empty(18)
    _rhs.py_func(y, out, rho, kappa)
    return out


def scipy_solve(y0: np.ndarray, orbits: float, rtol: float, atol: float, method: str = "RK45", rhs=None) -> dict:
    """Baseline (c): ``solve_ivp`` per initial condition (final state only); ``rhs``:
    the right-hand side ``(y, rho, kappa) -> dy`` (default the compiled `rhs_flat`)."""
    rhs = rhs_flat if rhs is None else rhs

    def fun(t, y):
        return rhs(y, RHO, KAPPA)

    y1 = np.empty_like(y0)
    nfev = np.empty(y0.shape[0], dtype=np.int64)
    steps = np.empty(y0.shape[0], dtype=np.int64)
    for i in range(y0.shape[0]):
        sol = solve_ivp(fun, (0.0, TWO_PI * orbits), y0[i].reshape(18), method=method, rtol=rtol, atol=atol,
                        first_step=DT0)
        y1[i] = sol.y[:, -1].reshape(2, 3, 3)
        nfev[i] = sol.nfev
        steps[i] = sol.t.size - 1
    return {"y1": y1, "nfev": nfev, "num_steps": steps}


# --------------------------------------------------------------------------------------
# reference
# --------------------------------------------------------------------------------------
_REF_SOLVE = {}


def reference_final(y0: np.ndarray, orbits: float, rtol: float = 1e-12) -> np.ndarray:
    """Final states by diffrax Dopri8 at ``rtol`` (``atol = rtol / 10``), vmapped."""
    key = orbits
    if key not in _REF_SOLVE:
        _REF_SOLVE[key] = make_diffrax_solve(diffrax.Dopri8(), max_steps=default_max_steps(orbits) * 4)
    out = diffrax_vmap(y0, orbits, rtol, rtol / 10, chunk_size=max(1, y0.shape[0]), solve=_REF_SOLVE[key])
    if np.any(out["status"] != 0):
        raise RuntimeError("reference solve failed")
    return out["y1"]


# --------------------------------------------------------------------------------------
# machine
# --------------------------------------------------------------------------------------
def matmul_peak_gflops(n: int = 2048, repeats: int = 3) -> float:
    """float64 GFLOP/s of a large numpy (BLAS) matmul on all cores: the 'FLOP limit' used."""
    a = np.random.default_rng(0).random((n, n))
    a @ a
    best = min(_timeit(lambda: a @ a) for _ in range(repeats))
    return 2.0 * n**3 / best / 1e9


def _timeit(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def cost_flops(fn, *args) -> float:
    """XLA's flop count of ``jax.jit(fn)(*args)`` as written (cost_analysis of the lowered,
    unoptimized HLO; transcendentals excluded).

    Not the compiled module's count: that one also counts what XLA's fusion recomputes
    inside every kernel that reads a cheap expression (for the right-hand side, 187
    flops against 126 as written; before the gravity's one-division form the two were
    136 and 135).
    """
    ca = jax.jit(fn).lower(*args).cost_analysis()
    if isinstance(ca, (list, tuple)):
        ca = ca[0]
    return float(ca.get("flops", float("nan")))


def max_rss_mb() -> float:
    """This process's peak resident set, MiB: ``VmHWM`` of ``/proc/self/status``.

    (``getrusage().ru_maxrss`` is not used: on Linux it survives fork + exec, so a worker
    would report its parent's peak.)
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def machine_line() -> str:
    import platform

    cpu = "?"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} logical cores, Python {platform.python_version()}, jax {jax.__version__}, "
            f"diffrax {diffrax.__version__}, numba {numba.__version__} ({numba.config.NUMBA_NUM_THREADS} threads)")
