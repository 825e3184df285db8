"""Backend ``"ipm"``: the interior-point method (``vfi_jax.qp.ipm``) in XLA operations.

Any structure (``kkt.Dense`` or ``kkt.Posture``), any batch: vmapped by the API, each
operation of an iteration is one kernel over the batch. With ``settings.compact`` the
iterations run in ``vfi_jax.batching.while_loop``: vmapped, the unfinished lanes are
gathered into smaller batches as the others finish (same results; docs/qp.md,
"Compaction"). With ``settings.restart`` a problem stopped by the cap is solved once more
with the robust steps.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from vfi_jax import batching
from vfi_jax.qp.ipm import IPM, IPMState, select
from vfi_jax.qp.kkt import Problem, Solution, Status
from vfi_jax.qp.settings import IPMSettings


def _loop(ipm: IPM, state: IPMState, compact: bool) -> IPMState:
    if compact:
        return batching.while_loop(IPM.active, IPM.step, ipm, state)
    return jax.lax.while_loop(ipm.active, ipm.step, state)


def solve(kkt, problem: Problem, settings: IPMSettings) -> Solution:
    """Solve one problem (shapes of ``kkt.Problem``; x0 None starts cold) with resolved
    ``settings``: tol, max_iter, compact, restart.

    With ``restart`` a problem stopped by the cap (``MAX_ITER``; also one whose shifted
    retries ran into it, which ``IPM.finish`` reports ``NUMERICAL_ERROR``) is solved once more,
    warm from its last iterate, by the robust steps (``IPM.refined`` and ``IPM.centred``) for
    up to max_iter more iterations; its iterations count both runs. The others are
    untouched, bit for bit (docs/qp.md, "The restart")."""
    ipm = IPM.create(kkt, problem, settings)
    state = _loop(ipm, ipm.start(problem.x0), settings.compact)
    if settings.restart:
        again = state.residuals.status == Status.MAX_ITER
        robust = ipm.robust_copy()
        warm = robust.start(state.iterate.x)
        warm = dataclasses.replace(warm, iterations=jnp.int32(0), done=warm.done | ~again)
        warm = _loop(robust, warm, settings.compact)
        warm = dataclasses.replace(warm, iterations=state.iterations + warm.iterations, done=state.done)
        state = select(again, warm, state)
    return ipm.finish(state)
