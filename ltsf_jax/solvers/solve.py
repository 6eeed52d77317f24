"""`SolveConfig`: the solver, tolerances and step budget of a diffrax solve, and the one
call of ``diffrax.diffeqsolve`` that every diffrax solve of the package goes through.

Every such solve (`ltsf_jax.simulate`, the event-ended segments of the Poincaré
analyses, the chaos indicators, the stroboscopic map, the taut-boundary indicator, the
testbed's plant) takes one `SolveConfig`, so the same settings mean the same solve
everywhere: an adaptive step under ``diffrax.PIDController`` from ``dt0=None``, a
failure returned as a result code (``throw=False``), never raised from inside JAX.
"""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
from jaxtyping import Array, PyTree


class SolveConfig(eqx.Module):
    """How one diffrax solve steps (static for ``jit``; float64 arithmetic).

    **Fields:** ``solver`` (a ``diffrax.AbstractSolver`` instance); ``rtol``, ``atol``:
    its step-size control, on the state in the units the caller integrates in;
    ``max_steps``: the step budget of one solve.
    """

    solver: diffrax.AbstractSolver = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)

    def diffeqsolve(
        self,
        field: Callable,
        y0,
        t0,
        t1,
        *,
        saveat: diffrax.SaveAt,
        args=None,
        event: diffrax.Event | None = None,
        dtmin=None,
        adjoint: diffrax.AbstractAdjoint | None = None,
        jump_ts=None,
    ) -> diffrax.Solution:
        """``diffrax.diffeqsolve`` of ``y' = field(t, y, args)`` from ``t0`` to ``t1``.

        ``saveat``, ``args``, ``event`` as in diffrax; ``dtmin``: a floor of the step
        size; ``adjoint``: default ``RecursiveCheckpointAdjoint`` (reverse mode),
        ``diffrax.ForwardMode()`` for ``jax.jvp``/``jax.jacfwd`` through the solve;
        ``jump_ts``: times where the field jumps (an on/off thruster's switches), which the
        steps then land on instead of straddling them.
        """
        controller = diffrax.PIDController(rtol=self.rtol, atol=self.atol, dtmin=dtmin)
        if jump_ts is not None:
            controller = diffrax.ClipStepSizeController(controller, jump_ts=jump_ts)
        return diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            self.solver,
            t0=t0,
            t1=t1,
            dt0=None,
            y0=y0,
            args=args,
            saveat=saveat,
            stepsize_controller=controller,
            event=event,
            max_steps=self.max_steps,
            adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
            throw=False,
        )


def saved(sol: diffrax.Solution) -> tuple[Array, PyTree]:
    """``(sol.ts, sol.ys)`` of a solve of `SolveConfig.diffeqsolve`: every ``SaveAt`` of the
    package saves both (diffrax types them ``Optional``)."""
    assert sol.ts is not None and sol.ys is not None, "the solve saved no times or states"
    return sol.ts, sol.ys
