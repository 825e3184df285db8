"""Backend ``"jaxopt_osqp"``: jaxopt's ``BoxOSQP`` (ADMM), a selectable alternative to the
interior point and a benchmark baseline (docs/qp.md).

The same problems, in dense matrices (``kkt.Dense.dense`` / ``kkt.Posture.dense``) on rows
[A; C; I] with bounds [b; l; lb] ≤ · ≤ [b; u; ub]; its own default tolerance and cap
(``IPMSettings.tol_osqp``, ``max_iter_osqp``). jaxopt is imported when a call is traced.
"""

from __future__ import annotations

import jax.numpy as jnp

from vfi_jax.qp.kkt import Problem, Solution, Status
from vfi_jax.qp.settings import IPMSettings


def solve(kkt, problem: Problem, settings: IPMSettings) -> Solution:
    """BoxOSQP on one problem (shapes of ``kkt.Problem``; ``obj0`` unused) with resolved
    ``settings`` (tol, max_iter); OSQP's statuses mapped to ``Status`` (its other outcomes
    are MAX_ITER, a non-finite answer NUMERICAL_ERROR with zeros)."""
    from jaxopt import BoxOSQP  # lazy: jaxopt is optional at import time

    P, C = kkt.dense()
    q, A, b, lo, hi, x0 = problem.q, problem.A, problem.b, problem.lo, problem.hi, problem.x0
    N, p = q.shape[0], b.shape[0]
    M = jnp.concatenate([A, C, jnp.eye(N, dtype=q.dtype)])
    l_box, u_box = jnp.concatenate([b, lo]), jnp.concatenate([b, hi])
    solver = BoxOSQP(tol=settings.tol, maxiter=settings.max_iter, check_primal_dual_infeasability=True, jit=True)
    init = None if x0 is None else solver.init_params(x0, (P, q), M, (l_box, u_box))
    sol, state = solver.run(init, params_obj=(P, q), params_eq=M, params_ineq=(l_box, u_box))
    x, y_all = sol.primal[0], sol.dual_eq
    status = jnp.select(
        [state.status == BoxOSQP.SOLVED, state.status == BoxOSQP.PRIMAL_INFEASIBLE,
         state.status == BoxOSQP.DUAL_INFEASIBLE],
        [Status.SOLVED, Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE],
        Status.MAX_ITER,
    )
    finite = jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(y_all))
    status = jnp.where(finite, status, Status.NUMERICAL_ERROR)
    x, y_all = jnp.where(finite, x, 0), jnp.where(finite, y_all, 0)
    z = y_all[p:]
    return Solution(x=x, y=y_all[:p], z_u=jnp.maximum(z, 0), z_l=jnp.maximum(-z, 0), iterations=state.iter_num,
                    status=status)
