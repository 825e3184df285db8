"""Batched dense QP solver: a primal-dual interior-point method (Mehrotra predictor-corrector).

Two entry points, both pure, jit-compiled and vmappable, with optional leading batch axes:

``solve_qp(P, q, A, b, C, l, u, lb, ub)``
    the general problem ::

        min_x  ½ xᵀ P x + qᵀ x   s.t.  A x = b,  l ≤ C x ≤ u,  lb ≤ x ≤ ub

    P (n, n) symmetric positive semidefinite, q (n,), A (p, n), b (p,), C (m, n),
    l, u (m,), lb, ub (n,). Any of l, u, lb, ub may hold ±inf (that side is absent).

``solve_posture_qp(J, e, lam, alpha, W, w, s_max, qd_min, qd_max, a_eq, b_eq)``
    the posture generator's QP, eqs. (6), (7), (12), (13) of the paper ::

        min_{q̇, s}  ‖J q̇ + e‖² + λ² ‖q̇‖² + α² ‖s‖²
        s.t.        W q̇ ≤ w + s,   0 ≤ s ≤ s_max,   q̇_min ≤ q̇ ≤ q̇_max,   a_eq q̇ = b_eq

    with one slack per VFI row. Rows with ``s_max ≤ 0`` are hard (their slack is fixed
    at 0 and eliminated); a padded row ``0 · q̇ ≤ large`` with ``s_max = 0`` changes
    nothing. Each interior-point iteration eliminates the slacks analytically, so the
    linear algebra is one n × n Cholesky (n = 25 for Corin) whatever the number of rows.
    The drift-correction QP (19) is the same call with no rows and infinite bounds.

Method (see ``docs/qp.md`` for the measurements behind it): an infeasible-start primal-dual
interior-point method on ``G x + t = h, t ≥ 0`` with Mehrotra's predictor-corrector and one
Cholesky of the reduced Newton matrix ``P + Gᵀ (Z/T) G + AᵀA/δ`` per iteration (the
equalities are regularised, δ = ε^⅝). Infeasibility is detected by certificates on the
iterates (a normalised dual ray for primal infeasibility, a normalised primal ray for dual
infeasibility), checked only while the matching residual is not converging. A batch is
split over the local devices (``devices``; on a CPU one per core, ``vfi_jax.devices``),
and on CPU each device's share is solved in vmapped chunks of 16 (``chunk``); in any
vmapped batch (batch axes, chunks, a caller's vmap) the unfinished problems are gathered
into smaller batches as the others finish (``compact``, ``vfi_jax.batching``). Optionally
(``restart``) a problem stopped by the iteration cap is solved once more, warm from its last
iterate, with iterative refinement and a Gondzio corrector in every step. The Newton matrix
is factored by ``vfi_jax.qp.cholesky`` (``linalg``: LAPACK-style calls by default, or
unrolled code; docs/qp.md has the measurements). The method's constants are
``IPMSettings`` (``settings``).

Failure is data: nothing raises inside jit. Non-finite input (NaN anywhere, ±inf outside
the bound vectors, a lower bound of +inf or an upper bound of −inf) gives
``Status.NON_FINITE_INPUT`` with x, residuals and objective 0; a lower bound above its upper
bound gives ``Status.PRIMAL_INFEASIBLE`` at once (likewise zeros); a Newton step that turns
non-finite is discarded — in float64 it is repeated with the Newton matrix's diagonal raised
by a relative shift (10 ε, then 100× more per failure, up to √ε) — and when that does not
help, or at once in float32, the last finite iterate is returned with ``Status.NUMERICAL_ERROR``.
Outputs are always finite.

Stopping test at tolerance tol: primal residual ≤ tol (absolute), dual residual ≤ tol times
the largest of ‖q‖∞, ‖Px‖∞, ‖Aᵀy‖∞, ‖Cᵀz‖∞, ‖z_x‖∞, and complementarity tᵀz ≤ tol·|objective|
(the posture objective includes ‖e‖², so this is relative to the paper's cost); scales are
floored at machine ε, so tiny problems stay accurate. Defaults: 1e-9 in float64 (measured:
violation ≤ 1e-9, objective gap ≤ 1e-9 relative), 1e-4 in float32 (measured on SOLVED lanes:
violation ≤ 1e-4, gap ≤ 1e-3; 13–15 % of the benchmark family's float32 solves end
NUMERICAL_ERROR, three seeds of 300).

Backends (``backends``, a registry by name; ``backend="ipm"`` is the XLA path,
``backends.xla``): ``backend="pallas"`` (``solve_posture_qp`` only, without ``restart``) runs
the same method as one fused Pallas kernel per problem (``backends.pallas``),
``backend="cuda"`` as one CUDA kernel with one warp per problem (``backends.cuda``, built with
nvcc on first use; GPU only). ``backend="jaxopt_osqp"`` solves the same problems with
jaxopt's ``BoxOSQP`` (ADMM, imported lazily; ``backends.jaxopt_osqp``), a selectable
alternative and a benchmark baseline.

Modules: ``api`` (the entry points and results), ``settings`` (``IPMSettings``), ``kkt``
(the rows form, ``Status``, the Newton structures), ``ipm`` (the method's state and steps),
``backends``, ``cholesky``, ``problems`` (random posture-like QPs and a reference solve, for
tests and benchmarks).
"""

from vfi_jax.qp.api import (
    Backend,
    PostureQPResult,
    QPResult,
    Status,
    default_tolerance,
    solve_posture_qp,
    solve_qp,
)

__all__ = ["Backend", "PostureQPResult", "QPResult", "Status", "default_tolerance", "solve_posture_qp", "solve_qp"]
