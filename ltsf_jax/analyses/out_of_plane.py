"""Out-of-plane stability of in-plane motions (docs/model.md §6.2).

In situation 1 the orbit plane is invariant: a motion started in it stays in it without
control. Whether it stays there when perturbed is read from the line model of
`ltsf_jax.physics.dynamics.line_vector_field` (S0 held, S2 mirroring S1, the line free to
leave the plane). Along an in-plane orbit its Jacobian is block diagonal: the out-of-plane
coordinates ``(n, n')`` (``n`` = ``y`` in situation 1) enter the in-plane accelerations
only quadratically, and the out-of-plane field vanishes on the plane. The out-of-plane
block of the monodromy matrix over one return to the section, ``M (2, 2)``, is therefore
the out-of-plane block of the Poincaré map's Jacobian (the return-time correction of
`ltsf_jax.analyses.poincare` acts on in-plane rows only), and its eigenvalues are the
out-of-plane multipliers. The block obeys a Hill equation ``n'' + q(tau) n = 0``, so
``det M = 1``: the pair is ``lambda, 1/lambda``, real (unstable where ``|lambda| > 1``) or
on the unit circle (elliptic).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Complex, Float

from ..core.validation import check_array_finite, check_positive, require_float64
from ..physics.dynamics import Model, line_vector_field, reduced_to_line
from ..physics.initial import normal_axis
from ..physics.situations import get_situation
from ..solvers.solve import SolveConfig, saved
from .section import embed_section_point

INVARIANT_PLANE_SITUATIONS = (1,)
"""Situations whose plane an uncontrolled motion keeps: only the orbit plane (situation 1).
In situations 2 and 3 the Coriolis acceleration of an in-plane velocity points out of the
plane, and only the suppression of docs/model.md §3 holds the motion there."""


def require_invariant_plane(situation, entry: str) -> None:
    """Refuse an out-of-plane analysis in a situation whose plane is not invariant."""
    sit = get_situation(situation)
    if sit.number not in INVARIANT_PLANE_SITUATIONS:
        raise ValueError(
            f"{entry}: out-of-plane multipliers need an invariant plane, situation 1 only "
            f"(got situation {sit.number}, whose plane only the suppression keeps; docs/model.md §6.2)"
        )


def out_of_plane_monodromy(
    model: Model, x: Float[Array, 3], tau: Float[Array, ""], config: SolveConfig
) -> Float[Array, "2 2"]:
    """The out-of-plane block ``M`` of the line model's monodromy matrix (one sample).

    Integrates the line model (`ltsf_jax.physics.dynamics.line_vector_field`) from the
    in-plane section point ``x = (a', b, b')`` (internal L0 unit) over ``[0, tau]`` together
    with its variational equations ``T' = Df(s) T`` for the two out-of-plane directions
    (``T(0)`` the unit perturbations of ``n`` and ``n'``), under error control on both.
    Returns ``M[i, j] = d(n, n')_i(tau) / d(n, n')_j(0)``; NaN where ``tau`` is not finite or
    the solve failed.
    """
    k = normal_axis(model.situation).index(1.0)
    s0 = reduced_to_line(embed_section_point(x), model.situation)
    T0 = jnp.zeros((6, 2)).at[k, 0].set(1.0).at[3 + k, 1].set(1.0)

    def field(t, y, args):
        s, T = y
        f, tangent = jax.linearize(lambda u: line_vector_field(t, u, args), s)
        return f, jax.vmap(tangent, in_axes=1, out_axes=1)(T)

    finite = jnp.isfinite(tau)
    sol = config.diffeqsolve(
        field, (s0, T0), 0.0, jnp.where(finite, tau, 0.0), args=model, saveat=diffrax.SaveAt(t1=True)
    )
    T = saved(sol)[1][1][-1]
    good = finite & (sol.result == diffrax.RESULTS.successful)
    return jnp.where(good, T[jnp.array([k, 3 + k]), :], jnp.nan)


def out_of_plane_multipliers(M: Float[Array, "... 2 2"]) -> Complex[Array, "... 2"]:
    """Eigenvalues of ``M`` by decreasing modulus (complex)."""
    lam = jnp.linalg.eigvals(M)
    return jnp.take_along_axis(lam, jnp.argsort(-jnp.abs(lam), axis=-1), axis=-1)


def complete_elliptic_k(m: Float[Array, "*batch"]) -> Float[Array, "*batch"]:
    """``K(m) = int_0^{pi/2} dphi / sqrt(1 - m sin^2 phi)`` for ``0 <= m < 1``, by the
    arithmetic-geometric mean: ``K = pi / (2 AGM(1, sqrt(1 - m)))``."""
    a, b = jnp.ones_like(m), jnp.sqrt(1.0 - m)
    for _ in range(8):  # quadratic convergence: 8 steps reach float64 round-off for m < 1 - 1e-12
        a, b = (a + b) / 2.0, jnp.sqrt(a * b)
    return jnp.pi / (2.0 * a)


def rigid_line_period(omega_ratio: Float[Array, "*batch"]) -> Float[Array, "*batch"]:
    """Return time (units of ``1/Omega``) of the rigid line's in-plane motion
    ``alpha'' = -3 sin(alpha) cos(alpha)`` from ``alpha = 0`` at ``alpha' = w`` to the
    next ``alpha = 0`` (mod 2 pi) crossed the same way (docs/model.md §6.2): a
    libration's period ``4 K(w^2/3)/sqrt(3)`` for ``|w| < sqrt(3)``, a revolution's
    ``4 K(3/w^2)/|w|`` above."""
    w2 = jnp.square(omega_ratio)
    libration = w2 < 3.0
    m = jnp.where(libration, w2 / 3.0, 3.0 / jnp.where(libration, 1.0, w2))
    return 4.0 * complete_elliptic_k(m) / jnp.where(libration, jnp.sqrt(3.0), jnp.abs(omega_ratio))


def rigid_line_monodromy(omega_ratio: Float[Array, ""], config: SolveConfig) -> Float[Array, "2 2"]:
    """Out-of-plane monodromy of the rigid line in Hill's field (docs/model.md §6.2, one sample).

    The line S2-S0-S1 of fixed length, in-plane angle ``alpha`` from ``alpha = 0`` at
    ``alpha' = w = omega0/Omega``, tilt ``psi`` out of the orbit plane; linearised in
    ``psi``: ``psi'' + [(alpha' - 1)^2 + 3 cos^2(alpha)] psi = 0`` (units of ``Omega``),
    integrated over `rigid_line_period`. ``M[i, j] = d(psi, psi')_i / d(psi, psi')_j(0)``.
    """

    def field(t, y, args):
        a, da, P = y
        q = jnp.square(da - 1.0) + 3.0 * jnp.square(jnp.cos(a))
        return da, -3.0 * jnp.sin(a) * jnp.cos(a), jnp.stack([P[1], -q * P[0]])

    y0 = (jnp.zeros(()), jnp.asarray(omega_ratio, float), jnp.eye(2))
    T = rigid_line_period(omega_ratio)
    finite = jnp.isfinite(T)
    sol = config.diffeqsolve(field, y0, 0.0, jnp.where(finite, T, 0.0), saveat=diffrax.SaveAt(t1=True))
    return jnp.where(finite & (sol.result == diffrax.RESULTS.successful), saved(sol)[1][2][-1], jnp.nan)


@eqx.filter_jit
def _rigid_line_impl(w, config):
    M = jax.vmap(lambda x: rigid_line_monodromy(x, config))(w)
    return M, out_of_plane_multipliers(M)


def rigid_line_multipliers(
    omega_ratios: Float[ArrayLike, " n"], *, rtol: float = 1e-11
) -> tuple[Float[Array, "n 2 2"], Complex[Array, "n 2"]]:
    """The rigid line's out-of-plane monodromy ``M`` and multipliers (decreasing modulus) at
    ``theta0 = 0`` for each ``omega0/Omega`` (`rigid_line_monodromy`; Dopri8 at ``rtol``):
    the limit the elastic formation's `PeriodicOrbit.out_of_plane_multipliers` approach as
    ``EA`` grows and ``L0/r_O`` shrinks. Near the separatrix ``|omega0/Omega| = sqrt(3)``
    the period grows like ``-log(|w^2 - 3|)``; on it (infinite period) the result is NaN.
    """
    require_float64("rigid_line_multipliers")
    w = check_array_finite("omega_ratios", omega_ratios)
    rtol = check_positive("rtol", rtol)
    config = SolveConfig(diffrax.Dopri8(), rtol, rtol * 1e-2, 100_000)
    return _rigid_line_impl(jnp.atleast_1d(w), config)
