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
import jax
import jax.numpy as jnp
from jaxtyping import Array, Complex, Float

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
