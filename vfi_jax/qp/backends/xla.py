"""Backend ``"ipm"``: the interior-point method (``vfi_jax.qp.ipm``) in XLA operations.

Any structure (``kkt.Dense``, ``kkt.Separable`` or ``kkt.Posture``), any batch: vmapped by the
API, each operation of an iteration is one kernel over the batch (or one batched library call). With
``settings.compact`` the unfinished lanes of a vmapped batch are gathered into smaller
batches as the others finish; with ``settings.restart`` a problem stopped by the cap is
solved once more with the robust steps (``ipm.solve``).
"""

from __future__ import annotations

from vfi_jax.qp import ipm
from vfi_jax.qp.kkt import Problem, Solution
from vfi_jax.qp.settings import IPMSettings


def solve(kkt, problem: Problem, settings: IPMSettings) -> Solution:
    """``ipm.solve``: one problem (shapes of ``kkt.Problem``) with resolved ``settings``
    (tol, max_iter, compact, restart)."""
    return ipm.solve(kkt, problem, settings)
