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
into smaller batches as the others finish (``compact``, ``vfi_jax.batching``). Optionally (``restart``) a problem
stopped by the iteration cap is solved once more, warm from its last iterate, with
iterative refinement and a Gondzio corrector in every step. The Newton matrix is factored by
``vfi_jax.cholesky`` (``linalg``: LAPACK-style calls by default, or unrolled code;
docs/qp.md has the measurements).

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

``backend="pallas"`` (``solve_posture_qp`` only, without ``restart``) runs the same method
as one fused Pallas kernel per problem (``vfi_jax.qp_kernel``), ``backend="cuda"`` as one
CUDA kernel with one warp per problem (``vfi_jax.qp_cuda``, built with nvcc on first use; GPU
only). ``backend="jaxopt_osqp"``
solves the same problems with jaxopt's ``BoxOSQP`` (ADMM, imported lazily), a selectable
alternative and a benchmark baseline.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from typing import Literal

import jax
import jax.numpy as jnp

from vfi_jax import batching, cholesky, qp_kernel
from vfi_jax.devices import spread

Backend = Literal["ipm", "pallas", "cuda", "jaxopt_osqp"]

_STEP_FRACTION = 0.99  # fraction of the step to the boundary of t, z > 0
_CPU_CHUNK = 16  # chunk="auto" on CPU
_THETA_COLD = 1.0  # cold start: slacks ≥ 1, multipliers 1/t
_THETA_WARM = 0.1  # warm start from x0: slacks ≥ 0.1, multipliers 0.01/t
_REL_REG = 3e-15  # relative diagonal regularisation of the dense Newton matrix
_FIRST_SHIFT_EPS = 10.0  # first dynamic shift after a non-finite step: 10 ε (relative)
_MAX_SHIFT_SQRT_EPS = 1.0  # give up (NUMERICAL_ERROR) once the shift would exceed √ε (float64)


class Status(enum.IntEnum):
    """Outcome of a QP solve (``QPResult.status``, an int32 array)."""

    SOLVED = 0
    MAX_ITER = 1  # iteration limit reached before the tolerances were met
    PRIMAL_INFEASIBLE = 2  # no x satisfies the constraints (certificate found)
    DUAL_INFEASIBLE = 3  # the objective is unbounded below on the feasible set
    NON_FINITE_INPUT = 4  # NaN input, ±inf outside l/u/lb/ub, or a bound of the wrong sign
    NUMERICAL_ERROR = 5  # an iterate became non-finite; the last finite one is returned


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class QPResult:
    """Result of ``solve_qp``; every field carries the leading batch axes ``(*B, ...)``.

    x: (*B, n) solution (the last iterate unless ``status == SOLVED``; zeros, as are the
        residuals and objective, for ``NON_FINITE_INPUT`` and for inconsistent bounds).
    status: (*B,) int32, a ``Status`` value.
    iterations: (*B,) int32, interior-point (or ADMM) iterations taken.
    primal_residual: (*B,) max constraint violation of ``x``,
        max(|Ax − b|, (Cx − u)₊, (l − Cx)₊, (x − ub)₊, (lb − x)₊), infinity norm.
    dual_residual: (*B,) ‖P x + q + Aᵀ y + Cᵀ z_c + z_x‖∞.
    objective: (*B,) ½ xᵀ P x + qᵀ x.
    y: (*B, p) equality multipliers.
    z_c: (*B, m) multipliers of l ≤ Cx ≤ u, signed: > 0 where the upper side is active,
        < 0 where the lower side is.
    z_x: (*B, n) multipliers of lb ≤ x ≤ ub, signed likewise.
    """

    x: jax.Array
    status: jax.Array
    iterations: jax.Array
    primal_residual: jax.Array
    dual_residual: jax.Array
    objective: jax.Array
    y: jax.Array
    z_c: jax.Array
    z_x: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PostureQPResult:
    """Result of ``solve_posture_qp``; fields carry the leading batch axes ``(*B, ...)``.

    qd: (*B, n) the configuration velocity q̇ (the control input u's first part, eq. 6).
    s: (*B, m) the slacks (0 on hard rows).
    status, iterations, primal_residual, dual_residual: as in ``QPResult``; the residuals
        are those of the QP in (q̇, s) (rows W q̇ − s ≤ w, bounds 0 ≤ s ≤ s_max, (13), (12)).
    objective: (*B,) ‖J q̇ + e‖² + λ²‖q̇‖² + α²‖s‖², the cost of eqs. (6)–(7).
    """

    qd: jax.Array
    s: jax.Array
    status: jax.Array
    iterations: jax.Array
    primal_residual: jax.Array
    dual_residual: jax.Array
    objective: jax.Array


def default_tolerance(dtype) -> float:
    """Stopping tolerance used when ``tol=None``: 1e-9 for float64, 1e-4 for float32."""
    return 1e-9 if jnp.dtype(dtype) == jnp.float64 else 1e-4


# ----------------------------------------------------------------------------------
# Newton-matrix structures. Each gives, for one (unbatched) problem in x ∈ R^N with
# rows g(x) = [C x; x] ∈ R^(m+N), the products with P, C, Cᵀ and a factorisation of
# K = P + Cᵀ diag(d_c) C + diag(d_x) + δ I (K ⪰ δ I).
# ----------------------------------------------------------------------------------


@functools.partial(jax.tree_util.register_dataclass, data_fields=["P", "C"], meta_fields=["method"])
@dataclasses.dataclass(frozen=True)
class _Dense:
    """Dense P (N, N) and C (m, N); K is formed and Cholesky-factored directly
    (``cholesky.factor`` with ``method``)."""

    P: jax.Array
    C: jax.Array
    method: cholesky.Method = "lapack"

    def Px(self, x):
        return self.P @ x

    def Cx(self, x):
        return self.C @ x

    def CTz(self, z):
        return self.C.T @ z

    def factor(self, d_c, d_x, reg, Ap, shift=0.0):
        """Factor K = P + Cᵀ diag(d_c) C + diag(d_x + reg) + ApᵀAp, its diagonal scaled by
        1 + ``_REL_REG`` + shift; return solve(r, w) = (dx, C dx) with K dx = r − Cᵀ w."""
        K = self.P + (self.C.T * d_c) @ self.C + Ap.T @ Ap + jnp.diag(d_x + reg)
        # a relative diagonal shift keeps the factorisation finite when the weights span
        # ~1e20 (LPs near a degenerate vertex: without it the last Newton step of the
        # support-polygon LPs turned NaN — every one of 32 — with a shift of 1e-15 to 1e-12 all solve)
        K = K + jnp.diag((_REL_REG + shift) * jnp.diag(K))
        solve_k = cholesky.factor(K, self.method)

        def solve(r, w):
            dx = solve_k(r - self.C.T @ w)
            return dx, self.C @ dx

        return solve


@functools.partial(jax.tree_util.register_dataclass, data_fields=["H", "p_s", "W", "soft"],
                   meta_fields=["method"])
@dataclasses.dataclass(frozen=True)
class _Posture:
    """x = (q̇ (n), s (m)); P = blockdiag(H, diag(p_s)); C = [W, −diag(soft)].

    Hard rows (soft = 0) keep s = 0: p_s = 1 there, no bounds and no coupling. The slack
    block of K is diagonal, σ = p_s + soft·d_c + d_s, so it is eliminated (Schur complement):
    K_red = H + diag(d_q + δ) + Wᵀ diag(d_c (p_s + d_s) / σ) W + ApᵀAp   (n × n),
    and each solve costs one n × n triangular pair and one product with W and Wᵀ each.
    """

    H: jax.Array
    p_s: jax.Array
    W: jax.Array
    soft: jax.Array
    method: cholesky.Method = "lapack"

    @property
    def n(self):
        return self.H.shape[-1]

    def Px(self, x):
        return jnp.concatenate([self.H @ x[: self.n], self.p_s * x[self.n :]])

    def Cx(self, x):
        return self.W @ x[: self.n] - self.soft * x[self.n :]

    def CTz(self, z):
        return jnp.concatenate([self.W.T @ z, -self.soft * z])

    def factor(self, d_c, d_x, reg, Ap, shift=0.0):
        """As ``_Dense.factor`` (the relative shift only when ``shift`` > 0); Ap must vanish
        on the slack columns (eq. 12 acts on q̇)."""
        n = self.n
        Ap = Ap[:, :n]
        d_q, d_s = d_x[:n], d_x[n:] + reg
        sigma = self.p_s + self.soft * d_c + d_s
        omega = d_c * (self.p_s + d_s) / sigma  # = d_c − (soft·d_c)²/σ without cancellation
        K = self.H + (self.W.T * omega) @ self.W + Ap.T @ Ap + jnp.diag(d_q + reg)
        K = K + jnp.diag(shift * jnp.diag(K))
        solve_k = cholesky.factor(K, self.method)
        couple = self.soft * d_c / sigma

        def solve(r, w):
            r_s = r[n:] + self.soft * w
            dq = solve_k(r[:n] + self.W.T @ (couple * r_s - w))
            Wdq = self.W @ dq
            ds = r_s / sigma + couple * Wdq
            return jnp.concatenate([dq, ds]), Wdq - self.soft * ds

        return solve


# ----------------------------------------------------------------------------------
# The interior-point core (one problem; vmapped by the entry points)
# ----------------------------------------------------------------------------------


@jax.tree_util.register_pytree_node_class
class _IPM:
    """Mehrotra predictor-corrector on rows g(x) = [Cx; x] with lo ≤ g ≤ hi, A x = b.

    kkt: a Newton-matrix structure (``_Dense`` or ``_Posture``) for one problem in R^N.
    lo/hi (m + N,) with ±inf marking absent sides; obj0 a constant added to the objective
    for the relative complementarity test.

    Each side of each row has a slack and a multiplier: g + t_u = hi, g − t_l = lo,
    t, z > 0 (absent sides are masked: t = 1, z = 0). The equalities are regularised,
    [K Aᵀ; A −δI], so dy = (A dx − r)/δ and a single n × n Cholesky of K + AᵀA/δ solves
    the Newton system (an inexact Newton step: the residuals are exact, so the iterates
    still converge to the solution of the unregularised problem).

    The iteration state is a carry (state, res, it, done, shift, saved): the iterate
    (x, y, z_u, z_l, t_u, t_l), its residuals and status, the iterations taken, whether
    the status is final, the dynamic diagonal shift, and (iterate, flag) the iterate
    before the first non-finite step, if there was one. An ``_IPM`` is a pytree (its
    arrays, computed once, are leaves), so the loop takes it as its operand.

    ``robust`` (static; the restart of ``_ipm``): each step adds one round of iterative
    refinement (``refined``) and one Gondzio corrector (``centred``), two more solves with
    the same factorisation.
    """

    _ARRAYS = ("kkt", "q", "A", "b", "obj0", "up", "dn", "hi0", "lo0", "n_act", "q_scale")
    _STATIC = ("tol", "max_iter", "dtype", "m", "eps", "reg", "delta", "max_shift", "tol_inf", "robust")

    def __init__(self, kkt, q, A, b, lo, hi, obj0, tol, max_iter, robust=False):
        self.kkt, self.q, self.A, self.b, self.obj0 = kkt, q, A, b, jnp.asarray(obj0, q.dtype)
        self.tol, self.max_iter, self.robust = tol, max_iter, robust
        dtype = self.dtype = q.dtype
        self.m = lo.shape[0] - q.shape[0]
        eps = self.eps = jnp.finfo(dtype).eps
        self.reg = eps**0.75  # primal regularisation of K
        self.delta = eps**0.625  # equality regularisation δ (1e-10 in float64)
        # retries of a non-finite step (``step``): float64 only — in float32 they turned
        # 13–15 % NUMERICAL_ERROR lanes into 8–11 % MAX_ITER ones that ran all iterations
        self.max_shift = _MAX_SHIFT_SQRT_EPS * float(eps) ** 0.5 if dtype == jnp.float64 else 0.0
        self.up, self.dn = jnp.isfinite(hi), jnp.isfinite(lo)
        self.hi0, self.lo0 = jnp.where(self.up, hi, 0), jnp.where(self.dn, lo, 0)
        self.n_act = jnp.maximum(jnp.sum(self.up) + jnp.sum(self.dn), 1)
        self.tol_inf = min(1e3 * tol, 1e-3)  # certificate tolerance (rays are normalised by ∞-norm)
        # scales floored at eps, not 1: tiny problems stay accurate
        self.q_scale = jnp.maximum(eps, _inf_norm(q))

    def tree_flatten(self):
        return tuple(getattr(self, k) for k in self._ARRAYS), tuple(getattr(self, k) for k in self._STATIC)

    @classmethod
    def tree_unflatten(cls, static, arrays):
        ipm = object.__new__(cls)
        ipm.__dict__.update(zip(cls._ARRAYS, arrays), **dict(zip(cls._STATIC, static)))
        return ipm

    def robust_copy(self):
        """This problem with the robust steps (``refined`` and ``centred`` in ``step``)."""
        ipm = object.__new__(type(self))
        ipm.__dict__.update(self.__dict__, robust=True)
        return ipm

    def g(self, x):
        return jnp.concatenate([self.kkt.Cx(x), x])

    def factor(self, d, shift=0.0):
        """[K Aᵀ; A −δI] [dx; dy] = [r1 − Gᵀw; r2] by (K + AᵀA/δ) dx = r1 − Gᵀw + Aᵀr2/δ and
        dy = (A dx − r2)/δ; returns solve(r1, w, r2) = (dx, dy, G-rows of dx)."""
        m, A, delta = self.m, self.A, self.delta
        solve_k = self.kkt.factor(d[:m], d[m:], self.reg, A / jnp.sqrt(delta), shift)

        def solve(r1, w, r2):
            dx, Cdx = solve_k(r1 - w[m:] + A.T @ r2 / delta, w[:m])
            return dx, (A @ dx - r2) / delta, jnp.concatenate([Cdx, dx])

        return solve

    def residuals(self, state):
        """Residuals and convergence / infeasibility tests of an iterate (a dict)."""
        kkt, q, A, b, m, tol, tol_inf = self.kkt, self.q, self.A, self.b, self.m, self.tol, self.tol_inf
        up, dn, hi0, lo0 = self.up, self.dn, self.hi0, self.lo0
        x, y, zu, zl, tu, tl = state
        gx, Px = self.g(x), kkt.Px(x)
        zc = zu - zl
        ATy, CTz = A.T @ y, kkt.CTz(zc[:m])
        ray = ATy + CTz + zc[m:]  # Aᵀy + Gᵀz
        r_d = Px + q + ray
        Ax = A @ x
        r_e = Ax - b
        r_u = jnp.where(up, gx + tu - hi0, 0)
        r_l = jnp.where(dn, gx - tl - lo0, 0)
        pres = jnp.maximum(_inf_norm(r_e), jnp.maximum(_inf_norm(r_u), _inf_norm(r_l)))
        dres = _inf_norm(r_d)
        gap = jnp.sum(tu * zu) + jnp.sum(tl * zl)
        obj = 0.5 * x @ Px + q @ x + self.obj0
        # dual residual relative to the size of its terms (as OSQP does)
        d_scale = jnp.maximum(
            jnp.maximum(self.q_scale, _inf_norm(Px)),
            jnp.maximum(_inf_norm(ATy), jnp.maximum(_inf_norm(CTz), _inf_norm(zc[m:]))),
        )
        d_ok = dres <= tol * d_scale
        converged = (pres <= tol) & d_ok & (gap <= tol * jnp.maximum(self.eps, jnp.abs(obj)))
        # primal infeasibility: a dual ray, Aᵀy + Gᵀz ≈ 0, z ≥ 0, bᵀy + hᵀz < 0
        z_norm = jnp.maximum(_inf_norm(y), jnp.maximum(jnp.max(zu), jnp.max(zl)))
        support = b @ y + hi0 @ zu - lo0 @ zl
        p_inf = (pres > tol) & (_inf_norm(ray) <= tol_inf * z_norm) & (support < -tol_inf * z_norm)
        # dual infeasibility: a primal ray, Px ≈ 0, Ax ≈ 0, Gx ≤ 0 on the finite sides, qᵀx < 0
        x_norm = _inf_norm(x)
        rise = jnp.maximum(
            jnp.max(jnp.where(up, gx, -jnp.inf), initial=-jnp.inf),
            jnp.max(jnp.where(dn, -gx, -jnp.inf), initial=-jnp.inf),
        )
        d_inf = (
            ~d_ok
            & (_inf_norm(Px) <= tol_inf * x_norm)
            & (_inf_norm(Ax) <= tol_inf * x_norm)
            & (rise <= tol_inf * x_norm)
            & (q @ x < -tol_inf * x_norm)
        )
        status = jnp.where(
            converged,
            Status.SOLVED,
            jnp.where(p_inf, Status.PRIMAL_INFEASIBLE, jnp.where(d_inf, Status.DUAL_INFEASIBLE, Status.MAX_ITER)),
        ).astype(jnp.int32)
        return dict(r_d=r_d, r_e=r_e, r_u=r_u, r_l=r_l, gap=gap, status=status)

    def newton(self, state, res, solve, rc_u, rc_l):
        """Newton step for residuals res and complementarity targets rc (Z dt + T dz = rc)."""
        up, dn = self.up, self.dn
        x, y, zu, zl, tu, tl = state
        r_d, r_e, r_u, r_l = res["r_d"], res["r_e"], res["r_u"], res["r_l"]
        w = jnp.where(up, (rc_u + zu * r_u) / tu, 0) - jnp.where(dn, (rc_l - zl * r_l) / tl, 0)
        dx, dy, dg = solve(-r_d, w, -r_e)
        dtu = jnp.where(up, -r_u - dg, 0)
        dtl = jnp.where(dn, r_l + dg, 0)
        dzu = jnp.where(up, (rc_u - zu * dtu) / tu, 0)
        dzl = jnp.where(dn, (rc_l - zl * dtl) / tl, 0)
        step = (dx, dy, dzu, dzl, dtu, dtl)
        return step, self.max_step(state, step)

    def max_step(self, state, step):
        """Largest α keeping t, z ≥ 0 along a step (inf if nothing binds)."""
        up, dn = self.up, self.dn
        _, _, zu, zl, tu, tl = state
        _, _, dzu, dzl, dtu, dtl = step
        return jnp.minimum(
            jnp.minimum(_max_step(tu, dtu, up), _max_step(tl, dtl, dn)),
            jnp.minimum(_max_step(zu, dzu, up), _max_step(zl, dzl, dn)),
        )

    def refined(self, state, res, solve, step):
        """The step plus one round of iterative refinement on the dual equation
        P dx + Aᵀdy + Gᵀdz = −r_d (its other equations hold exactly by construction):
        the multipliers of active rows, dz = (r_c − z dt)/t, carry the rounding of G dx
        times z/t ≈ 1e14 (docs/qp.md, "The slow tail")."""
        m = self.m
        dx, dy, dzu, dzl, _, _ = step
        dzc = dzu - dzl
        r = self.kkt.Px(dx) + self.A.T @ dy + self.kkt.CTz(dzc[:m]) + dzc[m:] + res["r_d"]
        zero_g, zero_e = jnp.zeros_like(res["r_u"]), jnp.zeros_like(res["r_e"])
        res1 = dict(r_d=r, r_e=zero_e, r_u=zero_g, r_l=zero_g)
        fix, _ = self.newton(state, res1, solve, zero_g, zero_g)
        step = tuple(v + dv for v, dv in zip(step, fix))
        return step, self.max_step(state, step)

    def centred(self, state, solve, step, a_max, target):
        """The step plus one Gondzio multiple-centrality corrector (Gondzio 1996): aim at
        α̃ = min(1, 1.5α + 0.2) and pull the complementarity products of the trial point
        into [0.1, 10]·σμ; kept only if it lengthens the step by 1 %."""
        up, dn = self.up, self.dn
        _, _, zu, zl, tu, tl = state
        _, _, dzu, dzl, dtu, dtl = step
        a_try = jnp.minimum(1.0, 1.5 * jnp.minimum(1.0, a_max) + 0.2)
        lo, hi = 0.1 * target, 10.0 * target

        def pull(t, dt, z, dz, mask):
            v = (t + a_try * dt) * (z + a_try * dz)
            push = jnp.where(v < lo, lo - v, jnp.where(v > hi, jnp.maximum(hi - v, -hi), 0.0))
            return jnp.where(mask, push, 0.0)

        zero_g, zero_e = jnp.zeros_like(tu), jnp.zeros_like(self.b)
        res0 = dict(r_d=jnp.zeros_like(self.q), r_e=zero_e, r_u=zero_g, r_l=zero_g)
        fix, _ = self.newton(state, res0, solve, pull(tu, dtu, zu, dzu, up), pull(tl, dtl, zl, dzl, dn))
        new = tuple(v + dv for v, dv in zip(step, fix))
        a_new = self.max_step(state, new)
        keep = jnp.minimum(1.0, a_new) >= 1.01 * jnp.minimum(1.0, a_max)
        return _select(keep, new, step), jnp.where(keep, a_new, a_max)

    def start(self, x0):
        """The first carry: x minimises ½xᵀ(P + GᵀG)x + qᵀx on Ax = b (x0 None: cold) or is
        x0 (warm); slacks at least θ, multipliers θ²/t."""
        up, dn, dtype = self.up, self.dn, self.dtype
        if x0 is None:
            solve = self.factor(up.astype(dtype) + dn.astype(dtype))
            x, _, _ = solve(-self.q, jnp.zeros(up.shape, dtype), self.b)
            theta = _THETA_COLD
        else:
            x = x0
            theta = _THETA_WARM
        gx = self.g(x)
        tu = jnp.where(up, jnp.maximum(self.hi0 - gx, theta), 1)
        tl = jnp.where(dn, jnp.maximum(gx - self.lo0, theta), 1)
        zu = jnp.where(up, theta**2 / tu, 0)
        zl = jnp.where(dn, theta**2 / tl, 0)
        state = (x, jnp.zeros(self.b.shape, dtype), zu, zl, tu, tl)
        res = self.residuals(state)
        saved = (state, jnp.zeros((), bool))
        return state, res, jnp.int32(0), res["status"] != Status.MAX_ITER, jnp.zeros((), dtype), saved

    def active(self, carry):
        _, _, it, done, _, _ = carry
        return (~done) & (it < self.max_iter)

    def step(self, carry):
        """One iteration (of an ``active`` carry)."""
        state, res, it, _, shift, saved = carry
        up, dn, eps = self.up, self.dn, self.eps
        x, y, zu, zl, tu, tl = state
        solve = self.factor(jnp.where(up, zu / tu, 0) + jnp.where(dn, zl / tl, 0), shift)
        mu = res["gap"] / self.n_act
        # predictor (affine scaling), then Mehrotra's centring σ = (μ_aff / μ)³
        (_, _, dzu, dzl, dtu, dtl), a_aff = self.newton(state, res, solve, -tu * zu, -tl * zl)
        a_aff = jnp.minimum(1.0, a_aff)
        mu_aff = (
            jnp.sum((tu + a_aff * dtu) * (zu + a_aff * dzu))
            + jnp.sum((tl + a_aff * dtl) * (zl + a_aff * dzl))
        ) / self.n_act
        sigma = jnp.clip(mu_aff / jnp.maximum(mu, jnp.finfo(self.dtype).tiny), 0, 1) ** 3
        # corrector: centring plus the second-order term of the complementarity
        rc_u = jnp.where(up, -tu * zu + sigma * mu - dtu * dzu, 0)
        rc_l = jnp.where(dn, -tl * zl + sigma * mu - dtl * dzl, 0)
        step, a_max = self.newton(state, res, solve, rc_u, rc_l)
        if self.robust:  # the restart's steps (``_ipm``)
            step, a_max = self.refined(state, res, solve, step)
            step, a_max = self.centred(state, solve, step, a_max, sigma * mu)
        alpha = jnp.minimum(1.0, _STEP_FRACTION * a_max)
        new = tuple(v + alpha * dv for v, dv in zip(state, step))
        new_res = self.residuals(new)
        # a non-finite step (NaN or inf anywhere makes a sum non-finite) is discarded and
        # the iteration repeated with the Newton matrix's diagonal raised by a relative
        # shift, 100× larger at each failure (dynamic regularisation: the residuals stay
        # exact, so only the step is inexact); past max_shift the lane gives up. A retry
        # counts as an iteration. After a finite step the shift falls 100× (to 0 below its
        # first value): a shift kept on slows convergence (measured: a relative shift of
        # 2e-11 in every step stalls a 6-variable QP at MAX_ITER that solves in 9 without).
        # The retries are speculative: the iterate before the first failure is kept
        # (``saved``) and returned by ``finish`` unless they end with a final status.
        finite = jnp.isfinite(sum(jnp.sum(v) for v in new) + jnp.sum(new_res["r_d"]))
        saved = _select(~finite & ~saved[1], (state, jnp.ones((), bool)), saved)
        first = _FIRST_SHIFT_EPS * eps
        new_shift = jnp.where(finite, jnp.where(shift > first, shift / 100.0, 0.0),
                              jnp.maximum(100.0 * shift, first))
        status = jnp.where(finite, new_res["status"],
                           jnp.where(new_shift > self.max_shift, Status.NUMERICAL_ERROR, res["status"]))
        new_state = _select(finite, new, state)
        new_res = _select(finite, new_res, res)
        new_res["status"] = status.astype(jnp.int32)
        return new_state, new_res, it + 1, status != Status.MAX_ITER, new_shift, saved

    def finish(self, carry):
        """(x, y, z_u, z_l, iterations, status). A lane whose shifted retries (``step``)
        ended at the iteration cap or gave up returns the iterate before its first
        non-finite step, with ``NUMERICAL_ERROR`` — what it would have returned without
        retries; a start that is already non-finite (its factorisation broke) returns zeros."""
        state, res, it, _, _, (saved_state, failed) = carry
        unfinished = (res["status"] == Status.MAX_ITER) | (res["status"] == Status.NUMERICAL_ERROR)
        revert = failed & unfinished
        (x, y, zu, zl, _, _) = _select(revert, saved_state, state)
        finite = _all_finite(x, y, zu, zl)
        status = jnp.where(finite & ~revert, res["status"], Status.NUMERICAL_ERROR).astype(jnp.int32)
        x, y, zu, zl = (jnp.where(finite, v, 0) for v in (x, y, zu, zl))
        return x, y, zu, zl, it, status


def _inf_norm(v):
    return jnp.max(jnp.abs(v), initial=0.0)


def _max_step(v, dv, mask):
    """Largest α with v + α dv ≥ 0 on mask (inf if none binds)."""
    ratio = jnp.where(mask & (dv < 0), -v / jnp.where(dv < 0, dv, -1), jnp.inf)
    return jnp.min(ratio, initial=jnp.inf)


def _select(pred, new, old):
    return jax.tree_util.tree_map(lambda u, v: jnp.where(pred, u, v), new, old)


def _ipm(kkt, q, A, b, lo, hi, x0, tol, max_iter, obj0, compact=True, restart=False):
    """Solve one problem with ``_IPM`` (arguments as there; x0 None starts cold). Returns
    (x, y, z_u, z_l, iterations, status). With ``compact`` the iterations run in
    ``vfi_jax.batching.while_loop``: vmapped, the unfinished lanes are gathered into
    smaller batches as the others finish (same results; docs/qp.md, "Compaction").

    With ``restart`` a problem stopped by the cap (``MAX_ITER``; also one whose shifted
    retries ran into it, which ``finish`` reports ``NUMERICAL_ERROR``) is solved once more, warm
    from its last iterate, by the robust steps (``_IPM.refined`` and ``_IPM.centred``) for
    up to max_iter more iterations; its iterations count both runs. The others are
    untouched, bit for bit (docs/qp.md, "The restart")."""

    def loop(ipm, carry):
        if compact:
            return batching.while_loop(_IPM.active, _IPM.step, ipm, carry)
        return jax.lax.while_loop(ipm.active, ipm.step, carry)

    ipm = _IPM(kkt, q, A, b, lo, hi, obj0, tol, max_iter)
    carry = loop(ipm, ipm.start(x0))
    if restart:
        again = carry[1]["status"] == Status.MAX_ITER
        robust = ipm.robust_copy()
        state, res, _, done, shift, saved = robust.start(carry[0][0])
        state, res, it, _, shift, saved = loop(robust, (state, res, jnp.int32(0), done | ~again, shift, saved))
        carry = _select(again, (state, res, carry[2] + it, carry[3], shift, saved), carry)
    return ipm.finish(carry)


def _rows_residual(kkt, q, A, b, lo, hi, x, y, zu, zl):
    """(primal violation, dual residual, ½xᵀPx + qᵀx) of x and its multipliers."""
    m = lo.shape[0] - q.shape[0]
    gx = jnp.concatenate([kkt.Cx(x), x])
    viol = jnp.concatenate(
        [jnp.abs(A @ x - b), jnp.maximum(gx - hi, 0), jnp.maximum(lo - gx, 0)]
    )
    zc = zu - zl
    r_d = kkt.Px(x) + q + A.T @ y + kkt.CTz(zc[:m]) + zc[m:]
    obj = 0.5 * x @ kkt.Px(x) + q @ x
    return jnp.max(viol, initial=0.0), jnp.max(jnp.abs(r_d), initial=0.0), obj


def _valid_bounds(lo, hi):
    """No NaN, lower never +inf, upper never −inf."""
    return ~jnp.any(jnp.isnan(lo) | jnp.isnan(hi) | (lo == jnp.inf) | (hi == -jnp.inf))


def _all_finite(*arrays):
    return jnp.all(jnp.array([jnp.all(jnp.isfinite(a)) for a in arrays]))


def _solve_rows(kkt, q, A, b, lo, hi, x0, ok, infeasible, tol, max_iter, backend, compact, restart, dense,
                obj0=0.0):
    """Run a backend on a sanitised single problem and assemble the outputs.

    ok: input valid; infeasible: some lower bound exceeds its upper bound. Lanes that
    are not (ok & ~infeasible) are solved on a trivial stand-in problem and reported by
    status, with x = 0.
    """
    run = ok & ~infeasible
    q_s = jnp.where(run, q, 0)
    b_s = jnp.where(run, b, 0)
    lo_s = jnp.where(run, lo, -jnp.inf)
    hi_s = jnp.where(run, hi, jnp.inf)
    x0_s = None if x0 is None else jnp.where(run, x0, 0)
    A_s = jnp.where(run, A, 0)
    if backend == "ipm":
        x, y, zu, zl, it, status = _ipm(
            kkt, q_s, A_s, b_s, lo_s, hi_s, x0_s, tol, max_iter, jnp.where(run, obj0, 0), compact, restart
        )
    elif backend == "pallas":
        if not isinstance(kkt, _Posture) or restart:
            raise ValueError("backend 'pallas' solves solve_posture_qp's problems, without restart")
        x, y, zu, zl, it, status = qp_kernel.solve(
            kkt, q_s, A_s, b_s, lo_s, hi_s, x0_s, tol, max_iter, jnp.where(run, obj0, 0)
        )
    elif backend == "cuda":
        if not isinstance(kkt, _Posture) or restart:
            raise ValueError("backend 'cuda' solves solve_posture_qp's problems, without restart")
        from vfi_jax import qp_cuda  # lazy: builds its library with nvcc on first use

        x, y, zu, zl, it, status = qp_cuda.solve(
            kkt, q_s, A_s, b_s, lo_s, hi_s, x0_s, tol, max_iter, jnp.where(run, obj0, 0)
        )
    elif backend == "jaxopt_osqp":
        x, y, zu, zl, it, status = _box_osqp(
            dense(), q_s, A_s, b_s, lo_s, hi_s, x0_s, tol, max_iter
        )
    else:
        raise ValueError(f"unknown QP backend {backend!r}; use 'ipm', 'pallas', 'cuda' or 'jaxopt_osqp'")
    x = jnp.where(run, x, 0)
    y = jnp.where(run, y, 0)
    zu, zl = jnp.where(run, zu, 0), jnp.where(run, zl, 0)
    pres, dres, obj = _rows_residual(kkt, q_s, A_s, b_s, lo_s, hi_s, x, y, zu, zl)
    status = jnp.where(
        ~ok, Status.NON_FINITE_INPUT, jnp.where(infeasible, Status.PRIMAL_INFEASIBLE, status)
    ).astype(jnp.int32)
    it = jnp.where(run, it, 0).astype(jnp.int32)
    zero = lambda v: jnp.where(run, v, 0)  # noqa: E731
    return x, y, zu - zl, status, it, zero(pres), zero(dres), zero(obj)


def _box_osqp(dense, q, A, b, lo, hi, x0, tol, max_iter):
    """jaxopt BoxOSQP on rows [A; C; I] with bounds [b; l; lb] ≤ · ≤ [b; u; ub]."""
    from jaxopt import BoxOSQP  # lazy: jaxopt is optional at import time

    P, C = dense
    N, p = q.shape[0], b.shape[0]
    M = jnp.concatenate([A, C, jnp.eye(N, dtype=q.dtype)])
    l_box, u_box = jnp.concatenate([b, lo]), jnp.concatenate([b, hi])
    solver = BoxOSQP(tol=tol, maxiter=max_iter, check_primal_dual_infeasability=True, jit=True)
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
    return x, y_all[:p], jnp.maximum(z, 0), jnp.maximum(-z, 0), state.iter_num, status


def _full_precision():
    """Every product of the solver at the inputs' full precision. On NVIDIA GPUs JAX's
    default for float32 matmuls is TF32 (10-bit mantissa): measured on an H100, it left
    10.6 % of float32 problems SOLVED at B = 1,024 against 87.7 % at full precision
    (docs/qp.md). float64 is unaffected; on the CPU this changes nothing."""
    return jax.default_matmul_precision("highest")


def _options(dtype, tol, max_iter, backend, chunk, linalg):
    """Resolve the defaults of tol, max_iter, chunk and linalg (see ``solve_qp``)."""
    if chunk == "auto":
        chunk = _CPU_CHUNK if jax.default_backend() == "cpu" else None
    if linalg == "auto":
        linalg = "lapack"
    elif linalg not in cholesky.METHODS:
        raise ValueError(f"unknown linalg {linalg!r}; use 'auto' or one of {', '.join(cholesky.METHODS)}")
    if tol is None:
        tol = 1e-3 if backend == "jaxopt_osqp" else default_tolerance(dtype)
    if max_iter is None:
        max_iter = 4000 if backend == "jaxopt_osqp" else 50
    return tol, max_iter, chunk, linalg


def _vectorise(fn, args, core_ndims, chunk, devices):
    """Apply single-problem fn over the broadcast leading axes of args.

    args: tuple of arrays (or None, passed through); core_ndims: their unbatched ranks.
    devices: the flattened batch is split over this many devices (``vfi_jax.devices``).
    chunk: if set, each device's share runs as a sequence of vmapped chunks of this
    size (``lax.map(batch_size=chunk)``): each chunk stops at its own slowest problem.
    """
    batch = jnp.broadcast_shapes(
        *[a.shape[: a.ndim - k] for a, k in zip(args, core_ndims) if a is not None]
    )
    if not batch:
        return fn(*args)
    size = math.prod(batch)
    flat = tuple(
        None if a is None else jnp.broadcast_to(a, batch + a.shape[a.ndim - k :]).reshape(
            (size,) + a.shape[a.ndim - k :]
        )
        for a, k in zip(args, core_ndims)
    )

    def run(*share):
        lanes = next(a.shape[0] for a in share if a is not None)
        if chunk is None or lanes <= chunk:
            return jax.vmap(fn)(*share)
        return jax.lax.map(lambda a: fn(*a), share, batch_size=chunk)

    out = spread(run, flat, tuple(a is not None for a in flat), devices)
    return jax.tree_util.tree_map(lambda o: o.reshape(batch + o.shape[1:]), out)


@jax.jit(static_argnames=("tol", "max_iter", "backend", "chunk", "linalg", "compact", "restart", "devices"))
def solve_qp(
    P, q, A, b, C, l, u, lb, ub, x0=None, *, tol=None, max_iter=None, backend: Backend = "ipm",
    chunk="auto", linalg="auto", compact=True, restart=False, devices="auto",
) -> QPResult:
    """Solve min ½xᵀPx + qᵀx s.t. Ax = b, l ≤ Cx ≤ u, lb ≤ x ≤ ub (see module docstring).

    Args:
      P: (*B, n, n) symmetric PSD. q: (*B, n). A: (*B, p, n), b: (*B, p) (p may be 0).
      C: (*B, m, n), l, u: (*B, m) (m may be 0). lb, ub: (*B, n). l, u, lb, ub may be ±inf.
      x0: optional (*B, n) warm start (e.g. the previous solution); None starts cold.
      tol: stopping tolerance (default ``default_tolerance(dtype)`` for "ipm", 1e-3 for
        "jaxopt_osqp"). max_iter: iteration cap (default 50 for "ipm", 4000 for OSQP).
      backend: "ipm" (this module's interior-point method), "pallas" (the same method as
        one fused kernel per problem, ``vfi_jax.qp_kernel``; ``solve_posture_qp`` only), "cuda"
        (the same method as one CUDA kernel, a warp per problem, ``vfi_jax.qp_cuda``;
        ``solve_posture_qp`` on a GPU only) or "jaxopt_osqp" (BoxOSQP).
      devices: the flattened batch is split over this many of the default backend's
        devices, all of them for "auto" (on a CPU, one device per core: ``vfi_jax.devices``;
        measured, docs/qp.md, "Devices"); 1 keeps it on one.
      chunk: each device's share is solved in vmapped chunks of this size, one after the
        other (each stops at its own slowest problem and stays in cache); None vmaps the
        whole share at once. "auto": 16 on CPU, None on GPU (measured, docs/qp.md).
      linalg: how the Newton matrix is factored and solved, a ``vfi_jax.cholesky`` method
        ("lapack", "columns", "scalar") or "auto" (measured, docs/qp.md).
      compact: in a batch (leading axes, or under ``jax.vmap``), gather the unfinished
        problems into smaller batches as the others finish, instead of stepping every
        problem until the slowest is done (same results; docs/qp.md, "Compaction").
        "ipm" backend only.
      restart: a problem stopped by max_iter is solved once more, warm from its last
        iterate, with iterative refinement and a Gondzio corrector in each step, for up to
        max_iter more iterations (its ``iterations`` count both runs; the other problems
        are untouched). Off by default: XLA on the CPU (jaxlib 0.9.2) crashed compiling
        it for one vmap of 1,024 (docs/qp.md, "The restart"). "ipm" backend only.

    The batch axes *B of all arguments broadcast together. The dtype is that of the
    inputs (float64 or float32). Returns a ``QPResult``.
    """
    dtype = jnp.result_type(P, q, A, b, C, l, u, lb, ub)
    cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    P, q, A, b, C, l, u, lb, ub = map(cast, (P, q, A, b, C, l, u, lb, ub))
    x0 = None if x0 is None else cast(x0)
    tol, max_iter, chunk, linalg = _options(dtype, tol, max_iter, backend, chunk, linalg)

    def one(P, q, A, b, C, l, u, lb, ub, x0):
        lo, hi = jnp.concatenate([l, lb]), jnp.concatenate([u, ub])
        ok = _all_finite(P, q, A, b, C) & _valid_bounds(lo, hi)
        if x0 is not None:
            ok = ok & _all_finite(x0)
        infeasible = jnp.any(lo > hi)
        n = q.shape[0]
        eye = jnp.eye(n, dtype=dtype)
        P_s, C_s = jnp.where(ok, P, eye), jnp.where(ok, C, 0)
        kkt = _Dense(P_s, C_s, linalg)
        x, y, zc, status, it, pres, dres, obj = _solve_rows(
            kkt, q, A, b, lo, hi, x0, ok, infeasible, tol, max_iter, backend, compact, restart,
            lambda: (P_s, C_s),
        )
        m = l.shape[0]
        return QPResult(x, status, it, pres, dres, obj, y, zc[:m], zc[m:])

    with _full_precision():
        return _vectorise(one, (P, q, A, b, C, l, u, lb, ub, x0), (2, 1, 2, 1, 2, 1, 1, 1, 1, 1), chunk, devices)


@jax.jit(static_argnames=("tol", "max_iter", "backend", "chunk", "linalg", "compact", "restart", "devices"))
def solve_posture_qp(
    J, e, lam, alpha, W, w, s_max, qd_min, qd_max, a_eq, b_eq, x0=None, *,
    tol=None, max_iter=None, backend: Backend = "ipm", chunk="auto", linalg="auto", compact=True,
    restart=False, devices="auto",
) -> PostureQPResult:
    """Solve the posture QP (6) with costs (7), VFI rows with slacks, bounds (13), equality (12).

        min ‖J q̇ + e‖² + λ²‖q̇‖² + α²‖s‖²
        s.t. W q̇ ≤ w + s,  0 ≤ s ≤ s_max,  q̇_min ≤ q̇ ≤ q̇_max,  a_eq q̇ = b_eq.

    Args:
      J: (*B, k, n) task Jacobian; e: (*B, k) the scaled task error (η_o · task value), so
        the task term is ‖J q̇ + e‖² (Ψ of §4). lam, alpha: (*B,) damping λ and slack
        weight α of (7) (α may be 0).
      W: (*B, m, n), w: (*B, m): the VFI rows W q̇ ≤ w + s (eqs. 8–17 in the form
        J_d q̇ ≤ −η_d(d̃ + b_d) + s). s_max: (*B, m), the slack caps of (13); rows with
        s_max ≤ 0 are hard (s = 0). A padded row is W = 0, w = large, s_max = 0.
      qd_min, qd_max: (*B, n) the velocity bounds of (13), ±inf allowed.
      a_eq: (*B, p, n), b_eq: (*B, p): equalities, e.g. (12) as p = 1 with
        a_eq = [vec4(r), 0, …], b_eq = 0.
      x0: optional (*B, n + m) warm start [q̇; s] (e.g. the previous step's solution).
      tol, max_iter, backend, chunk, linalg, compact, restart, devices: as in ``solve_qp``. The
        "jaxopt_osqp" backend solves the same QP in (q̇, s) with dense matrices.

    Returns a ``PostureQPResult``. Units are those of the inputs (q̇ in the units of q per s).
    """
    dtype = jnp.result_type(J, e, lam, alpha, W, w, s_max, qd_min, qd_max, a_eq, b_eq)
    cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    args = tuple(map(cast, (J, e, lam, alpha, W, w, s_max, qd_min, qd_max, a_eq, b_eq)))
    x0 = None if x0 is None else cast(x0)
    tol, max_iter, chunk, linalg = _options(dtype, tol, max_iter, backend, chunk, linalg)

    def one(J, e, lam, alpha, W, w, s_max, qd_min, qd_max, a_eq, b_eq, x0):
        n, m = J.shape[-1], W.shape[0]
        ok = (
            _all_finite(J, e, lam, alpha, W, a_eq, b_eq)
            & _valid_bounds(qd_min, qd_max)
            & _valid_bounds(jnp.zeros_like(w), w)
            & ~jnp.any(jnp.isnan(s_max))
        )
        if x0 is not None:
            ok = ok & _all_finite(x0)
        soft = (s_max > 0).astype(dtype)
        J_s, W_s = jnp.where(ok, J, 0), jnp.where(ok, W, 0)
        lam_s, alpha_s = jnp.where(ok, lam, 1), jnp.where(ok, alpha, 1)
        # the QP in x = (q̇, s) is half the cost (7) less ½‖e‖²:
        # P = blockdiag(JᵀJ + λ²I, α²I), q = (Jᵀe, 0)
        H = J_s.T @ J_s + lam_s**2 * jnp.eye(n, dtype=dtype)
        p_s = jnp.where(soft > 0, alpha_s**2, 1)
        kkt = _Posture(H, p_s, W_s, soft, linalg)
        q = jnp.concatenate([J_s.T @ jnp.where(ok, e, 0), jnp.zeros((m,), dtype)])
        A = jnp.concatenate([a_eq, jnp.zeros((a_eq.shape[0], m), dtype)], axis=1)
        s_lo = jnp.where(soft > 0, 0, -jnp.inf)
        s_hi = jnp.where(soft > 0, s_max, jnp.inf)
        lo = jnp.concatenate([jnp.full((m,), -jnp.inf, dtype), qd_min, s_lo])
        hi = jnp.concatenate([w, qd_max, s_hi])
        infeasible = jnp.any(qd_min > qd_max)
        if x0 is not None:
            x0 = x0 * jnp.concatenate([jnp.ones((n,), dtype), soft])  # hard slacks are 0

        def dense():
            P = jnp.zeros((n + m, n + m), dtype).at[:n, :n].set(H)
            P = P.at[n:, n:].set(jnp.diag(p_s))
            return P, jnp.concatenate([W_s, -jnp.diag(soft)], axis=1)

        x, _, _, status, it, pres, dres, obj = _solve_rows(
            kkt, q, A, b_eq, lo, hi, x0, ok, infeasible, tol, max_iter, backend, compact, restart, dense,
            0.5 * jnp.where(ok, e @ e, 0),
        )
        x = jnp.concatenate([x[:n], x[n:] * soft])  # hard-row slacks are exactly 0
        cost = 2 * obj + jnp.where(ok & ~infeasible, e @ e, 0)
        return PostureQPResult(x[:n], x[n:], status, it, pres, dres, cost)

    with _full_precision():
        return _vectorise(one, args + (x0,), (2, 1, 0, 0, 2, 1, 1, 1, 1, 2, 1, 1), chunk, devices)
