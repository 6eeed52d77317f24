"""Smooth indicators whose zero level is a regime boundary (docs/model.md §7.1), differentiable
through the solve.

Both are soft minima over the samples ``y(t_k)`` of a diffrax solve of the full model,
``softmin_T(x) = -T log(sum_k exp(-x_k/T))``, a lower bound of ``min(x)`` within
``T log n`` (``T`` in the unit of ``x``). Being a lower bound, its zero lies slightly on
the regular side of the true one, where the tethers are still taut and the flow smooth:

- **tension margin** ``m(t)``: the radial acceleration each tether must supply to keep
  its length, ``omega^2 d + u . (a(r_i) - a(r_0) + Coriolis(v_i - v_0))`` (units
  ``Omega^2 L0``; ``u`` the tether direction, ``a`` the tidal acceleration, ``omega`` the
  tether's spin rate), over both tethers: negative once a tether must push, i.e. goes slack;
- **angle margin** ``pi/2 - |alpha(t)|`` (rad): the swing going over the top;
- **spin margin** ``sign(omega0) alpha'(t)`` (units ``Omega``): the spin reversing.

``"pendulum"`` is the soft minimum of the tension and angle margins, ``"spinning"`` that of
the tension and spin margins. Each is positive on its regular side (pendulum-like,
spinning) and its zero is where the smooth, taut motion ends: the **taut boundary**. The
class boundary of docs/model.md §7 (collapse below 0.95 L0) lies at or just beyond it,
because brief slack that does not collapse still counts as regular, and that slack
dynamics is not smooth (grazing). `ltsf_jax.analyses.critical.critical_omega` accepts the
taut boundary as the critical value only where the classes change within a stated width
of it.

**Smoothness.** From an unstretched start the tether grazes slack on every radial
oscillation and the flow is not differentiable there; the indicators start from the
pre-stretched start, where the tethers stay taut on the regular side and ``jax.jvp``
equals central differences (tested). Inside the irregular zone neither indicator is
smooth; the critical-value searches work from the regular side with a bracketed Newton
iteration.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..core.validation import check_choice, check_int, check_positive
from ..physics.dynamics import Model, angle_and_rate, frame_components, in_plane
from ..physics.initial import initial_full
from ..solvers.integrate import solve
from ..solvers.options import RunOptions
from ..solvers.record import LOOP_DEFAULTS, RunRecord, resolved_field
from ..solvers.solve import SolveConfig, saved

BOUNDARIES = ("pendulum", "spinning")


def softmin(x: Float[Array, " n"], temperature: float) -> Float[Array, ""]:
    """``-T log(sum(exp(-x/T)))``: a smooth minimum, ``min(x) - T log n <= . <= min(x)``."""
    return -temperature * jax.nn.logsumexp(-x / temperature)


def tension_margin(ts: Float[Array, " n"], ys: Float[Array, "n 2 3 3"], model: Model) -> Float[Array, "n 2"]:
    """Radial acceleration each tether must give its sub-satellite to keep both lengths
    (units ``Omega^2 L0``), per sample at times ``ts``: the centripetal demand of its spin
    plus the outward relative pull of gravity and the frame
    (`ltsf_jax.physics.dynamics.frame_components`), ``R_i = omega_i^2 d_i + u_i . (a_i - a_0)``.

    Equal bodies: ``R_i`` itself (the mother held, or free with the two tethers' reactions
    on it cancelling, as they do for the symmetric motion of docs/model.md §4). Unequal
    bodies with a free mother (§9.2): the tensions ``T`` that hold both lengths against the
    mother's recoil, from the coupled balance
    ``T_i (1/mu_i + 1/mu_0) + T_j (u_i . u_j)/mu_0 = R_i`` (per unit mass of S1), returned
    as ``T_i/mu_i``, the acceleration of S_i (``R_i`` again with the mother held).
    """
    r, v = ys[:, 0], ys[:, 1]
    rel_r = r[:, 1:, :] - r[:, :1, :]
    rel_v = v[:, 1:, :] - v[:, :1, :]
    d = jnp.linalg.norm(rel_r, axis=-1)
    u = rel_r / d[..., None]
    spin2 = jnp.sum(jnp.cross(rel_r, rel_v) ** 2, axis=-1) / d**4  # squared spin rate of each tether
    a = jnp.stack(
        frame_components(
            ts[:, None], tuple(r[..., k] for k in range(3)), tuple(v[..., k] for k in range(3)), model
        ),
        -1,
    )
    rel_a = a[:, 1:, :] - a[:, :1, :]
    demand = spin2 * d + jnp.sum(u * rel_a, axis=-1)
    if model.bodies is None or model.mother_held:
        return demand
    inv = 1.0 / model.bodies.mass
    c = jnp.sum(u[:, 0] * u[:, 1], axis=-1)
    a11, a22, a12 = inv[1] + inv[0], inv[2] + inv[0], c * inv[0]
    det = a11 * a22 - a12 * a12  # >= inv1 inv2 + inv0 (inv1 + inv2) > 0
    T1 = (a22 * demand[:, 0] - a12 * demand[:, 1]) / det
    T2 = (a11 * demand[:, 1] - a12 * demand[:, 0]) / det
    return jnp.stack([T1 * inv[1], T2 * inv[2]], axis=-1)


def indicator(
    model: Model, theta0, omega_ratio, boundary: str, tau1, settings: IndicatorSettings
) -> Float[Array, ""]:
    """The smooth indicator ``g`` of ``boundary`` (see module docstring), not yet linearised.

    Differentiable in ``omega_ratio``, ``theta0`` and ``model.rho``, ``model.kappa``
    (forward mode: ``jax.jvp``); from the pre-stretched start; ``settings``: resolved
    `IndicatorSettings` (`IndicatorSettings.for_run`).
    """
    y0 = initial_full(model, theta0, omega_ratio, True, settings.tilt0, settings.tilt_rate0)
    n_save = resolved_field(settings.n_save, "n_save")
    sol = solve(model, y0, tau1, n_save, settings.config(), reduced=False, adjoint=diffrax.ForwardMode())
    check_choice("boundary", boundary, BOUNDARIES)
    ts, ys = saved(sol)
    ys = ys if model.environment is None else ys[0]  # the bodies, not O's orbit (docs/model.md §13)
    alpha, rate = angle_and_rate(in_plane(ys, model.situation))
    if boundary == "pendulum":
        other = 0.5 * math.pi - jnp.abs(jnp.unwrap(alpha))
    else:
        other = jnp.sign(omega_ratio) * rate
    g = softmin(jnp.concatenate([tension_margin(ts, ys, model).ravel(), other]), settings.temperature)
    return jnp.where(sol.result == diffrax.RESULTS.successful, g, jnp.nan)


def indicator_jvp(
    model: Model,
    theta0,
    omega_ratio,
    tangent: Float[Array, 3],
    boundary: str,
    tau1,
    settings: IndicatorSettings,
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """``(g, dg)`` with ``dg`` the derivative along ``tangent = (d omega_ratio, d rho, d kappa)``.

    ``settings``: `IndicatorSettings` (``None`` fields: `IndicatorSettings.for_run` of the
    batched loop's defaults). Numbers become arrays before the jitted call, so a new
    ``omega_ratio`` does not compile again.
    """
    as_array = lambda v: jnp.asarray(v, dtype=float)
    settings = settings if settings.resolved else settings.for_run(None)
    return _indicator_jvp(
        model, as_array(theta0), as_array(omega_ratio), as_array(tangent), boundary, as_array(tau1), settings
    )


def omega_indicator(model: Model, theta0, sign: int, boundary: str, tau1, settings: IndicatorSettings):
    """``x -> (g, dg/dx)`` as floats at ``|omega0/Omega| = x`` for the sign ``sign`` of
    ``omega0``: the function the Newton searches of `ltsf_jax.analyses.taut` and
    `ltsf_jax.analyses.sensitivity` iterate on (`indicator_jvp` along ``omega_ratio``)."""
    along_omega = jnp.array([1.0, 0.0, 0.0])

    def f(x):
        g, dg = indicator_jvp(model, theta0, sign * x, along_omega, boundary, tau1, settings)
        return float(g), float(dg) * sign

    return f


@eqx.filter_jit
def _indicator_jvp(model, theta0, omega_ratio, tangent, boundary, tau1, settings):
    def g(w, rho, kappa):
        lane = eqx.tree_at(lambda m: (m.rho, m.kappa), model, (rho, kappa))
        return indicator(lane, theta0, w, boundary, tau1, settings)

    return jax.jvp(g, (omega_ratio, model.rho, model.kappa), tuple(tangent))


class IndicatorSettings(eqx.Module):
    """Static settings of the indicator solve (diffrax Tsit5, tolerances on the L0-unit state).

    ``n_save`` samples over the horizon (about 400 per orbit resolve the slow margins;
    ``None``: that many for the run's horizon); ``temperature`` of the soft minimum, in
    the margins' units (``Omega^2 L0``, rad, ``Omega``); ``rtol``, ``atol``: ``None``
    takes a tenth of the run's (`for_run`): at the run's own, ``g`` carries noise of
    ~1e-5 from the adaptive step selection (situation 2, ``theta0 = 0.2``, 2 orbits),
    enough to stall Newton near its root; at a tenth it is below 1e-6. ``tilt0``,
    ``tilt_rate0``: the start's tilt out of the plane, the runs' (`for_run`).
    """

    n_save: int | None = eqx.field(static=True, default=None)
    temperature: float = eqx.field(static=True, default=2e-3)
    rtol: float | None = eqx.field(static=True, default=None)
    atol: float | None = eqx.field(static=True, default=None)
    max_steps: int = eqx.field(static=True, default=400000)
    tilt0: float = eqx.field(static=True, default=0.0)
    tilt_rate0: float = eqx.field(static=True, default=0.0)

    def __check_init__(self):
        check_positive("temperature", self.temperature)
        if self.n_save is not None:
            check_int("n_save", self.n_save, 2)
        for name in ("rtol", "atol"):
            if getattr(self, name) is not None:
                check_positive(name, getattr(self, name))
        check_int("max_steps", self.max_steps)

    @property
    def resolved(self) -> bool:
        """Every setting is set (`for_run`)."""
        return None not in (self.n_save, self.rtol, self.atol)

    def for_run(self, record: RunRecord | None) -> IndicatorSettings:
        """These settings with every ``None`` resolved for the runs of ``record`` (a
        `ltsf_jax.solvers.record.RunRecord`; ``None``: the batched loop's defaults over 10
        orbits): ``n_save`` 400 per orbit of its horizon, tolerances a tenth of its own."""
        o = RunOptions().with_defaults(**LOOP_DEFAULTS) if record is None else record.options
        return IndicatorSettings(
            n_save=int(400 * o.orbits) + 1 if self.n_save is None else self.n_save,
            temperature=self.temperature,
            rtol=resolved_field(o.rtol, "rtol") / 10 if self.rtol is None else self.rtol,
            atol=resolved_field(o.atol, "atol") / 10 if self.atol is None else self.atol,
            max_steps=self.max_steps,
            tilt0=float(o.tilt0_rad),
            tilt_rate0=float(o.tilt_rate0),
        )

    def config(self) -> SolveConfig:
        """The indicator solve's `SolveConfig` (Tsit5), of resolved settings."""
        rtol, atol = resolved_field(self.rtol, "rtol"), resolved_field(self.atol, "atol")
        return SolveConfig(diffrax.Tsit5(), float(rtol), float(atol), int(self.max_steps))
