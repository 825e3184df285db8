"""One QP in the rows form every backend solves, its Newton-matrix structures, and what a
solve returns.

The rows form of one (unbatched) problem in x ∈ R^N ::

    min_x  ½ xᵀ P x + qᵀ x + obj0   s.t.  A x = b,  lo ≤ g(x) ≤ hi,  g(x) = [C x; x] ∈ R^(m+N)

with ±inf in lo, hi marking absent sides. ``Problem`` holds its vectors, a structure
(``Dense``, ``Separable`` or ``Posture``) its matrices P and C: the products with P, C, Cᵀ and a
factorisation of the Newton matrix K = P + Cᵀ diag(d_c) C + diag(d_x) + δ I (K ⪰ δ I). A
backend (``vfi_jax.qp.backends``) takes (structure, ``Problem``, ``IPMSettings``) and returns
a ``Solution``, whose ``status`` is a ``Status``.
"""

from __future__ import annotations

import dataclasses
import enum
import functools

import jax
import jax.numpy as jnp

from vfi_jax.qp import cholesky
from vfi_jax.qp.settings import IPMSettings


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
class Problem:
    """The vectors of one rows-form problem (module docstring), as a backend receives them:
    sanitised (finite, consistent bounds; the API reports bad input by status).

    q: (N,) linear cost. A: (p, N), b: (p,) equalities (p may be 0).
    lo, hi: (m + N,) bounds of the rows g(x) = [C x; x], ±inf where a side is absent.
    x0: (N,) warm start, or None (a cold start).
    obj0: () constant of the objective (the relative complementarity test includes it).
    fixed: (m + N,) bool, rows with lo = hi that the interior point solves as equalities
      (``vfi_jax.qp.ipm``: a box of zero width has no interior), or None: every finite side
      is an inequality (the posture QP, whose kernels have no fixed rows).
    """

    q: jax.Array
    A: jax.Array
    b: jax.Array
    lo: jax.Array
    hi: jax.Array
    x0: jax.Array | None
    obj0: jax.Array
    fixed: jax.Array | None = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Solution:
    """A backend's answer for one problem.

    x: (N,) the last iterate (zeros if it is not finite).
    y: (p,) equality multipliers.
    z_u, z_l: (m + N,) multipliers of the upper and lower sides of the rows, ≥ 0 (their
      difference is the signed multiplier of ``QPResult``).
    iterations: () int32, iterations taken (a retried step counts).
    status: () int32, a ``Status`` value.
    """

    x: jax.Array
    y: jax.Array
    z_u: jax.Array
    z_l: jax.Array
    iterations: jax.Array
    status: jax.Array


def all_finite(*arrays) -> jax.Array:
    """() bool: every entry of every array is finite."""
    return jnp.all(jnp.array([jnp.all(jnp.isfinite(a)) for a in arrays]))


@functools.partial(jax.tree_util.register_dataclass, data_fields=["P", "C"], meta_fields=["method", "rel_reg"])
@dataclasses.dataclass(frozen=True)
class Dense:
    """Dense P (N, N) and C (m, N); K is formed and Cholesky-factored directly
    (``cholesky.factor`` with ``method``), its diagonal raised by the relative ``rel_reg``
    (``IPMSettings.rel_reg``)."""

    P: jax.Array
    C: jax.Array
    method: cholesky.Method = "lapack"
    rel_reg: float = IPMSettings.rel_reg

    def Px(self, x):
        """P x: (N,) → (N,)."""
        return self.P @ x

    def Cx(self, x):
        """C x: (N,) → (m,)."""
        return self.C @ x

    def CTz(self, z):
        """Cᵀ z: (m,) → (N,)."""
        return self.C.T @ z

    def dense(self):
        """(P (N, N), C (m, N)) as matrices (for the ``"jaxopt_osqp"`` backend)."""
        return self.P, self.C

    def factor(self, d_c, d_x, reg, Ap, shift=0.0):
        """Factor K = P + Cᵀ diag(d_c) C + diag(d_x + reg) + ApᵀAp, its diagonal scaled by
        1 + ``rel_reg`` + shift; return solve(r, w) = (dx, C dx) with K dx = r − Cᵀ w.

        d_c: (m,), d_x: (N,) weights; reg: () scalar; Ap: (p, N); shift: () relative shift.
        solve takes r (N,) and w (m,)."""
        K = self.P + (self.C.T * d_c) @ self.C + Ap.T @ Ap + jnp.diag(d_x + reg)
        # a relative diagonal shift keeps the factorisation finite when the weights span
        # ~1e20 (LPs near a degenerate vertex: without it the last Newton step of the
        # support-polygon LPs turned NaN — every one of 32 — with a shift of 1e-15 to 1e-12 all solve)
        K = K + jnp.diag((self.rel_reg + shift) * jnp.diag(K))
        solve_k = cholesky.factor(K, self.method)

        def solve(r, w):
            dx = solve_k(r - self.C.T @ w)
            return dx, self.C @ dx

        return solve


@functools.partial(jax.tree_util.register_dataclass, data_fields=["P", "C", "p", "c"],
                   meta_fields=["method", "rel_reg"])
@dataclasses.dataclass(frozen=True)
class Separable:
    """A dense problem with a separable tail: x = (x₁ (n), x₂ (k)) where each x₂ⱼ has a
    diagonal cost pⱼ, no equality and enters one row, row j, with coefficient cⱼ (a slack,
    in the usual case). P_full = blockdiag(P, diag(p)); C_full = [C, [diag(c); 0]] (m × (n + k),
    k ≤ m). ``solve_qp`` finds this structure on concrete inputs (``api.separable_columns``)
    and orders the variables and rows so.

    The x₂ block of K is diagonal, σ = s·(p + c²·d_c[:k] + d_x₂ + reg) with s = 1 + rel_reg +
    shift, so it is eliminated (Schur complement) and the factorisation is n × n:
    K_red = P + Cᵀ diag(ω) C + Ap₁ᵀAp₁ + diag(d_x₁ + reg) + (s − 1)·diag(K₁₁),
    ω = d_c·(σ − c²·d_c)/σ on the first k rows (without cancellation), d_c on the rest. It is
    the Newton system of ``Dense`` on the same problem, to round-off.

    P: (n, n); C: (m, n); p: (k,) ≥ 0; c: (k,).
    """

    P: jax.Array
    C: jax.Array
    p: jax.Array
    c: jax.Array
    method: cholesky.Method = "lapack"
    rel_reg: float = IPMSettings.rel_reg

    @property
    def n(self):
        """The dense variables n (N = n + k)."""
        return self.P.shape[-1]

    def _pad(self, v):
        """(k,) → (m,): v on the first k rows, 0 below."""
        return jnp.concatenate([v, jnp.zeros((self.C.shape[0] - v.shape[0],), v.dtype)])

    def Px(self, x):
        """P x: (n + k,) → (n + k,)."""
        return jnp.concatenate([self.P @ x[: self.n], self.p * x[self.n :]])

    def Cx(self, x):
        """C x: (n + k,) → (m,)."""
        return self.C @ x[: self.n] + self._pad(self.c * x[self.n :])

    def CTz(self, z):
        """Cᵀ z: (m,) → (n + k,)."""
        return jnp.concatenate([self.C.T @ z, self.c * z[: self.c.shape[0]]])

    def dense(self):
        """(P (N, N), C (m, N)) as matrices (for the ``"jaxopt_osqp"`` backend)."""
        n, k, m = self.n, self.c.shape[0], self.C.shape[0]
        P = jnp.zeros((n + k, n + k), self.P.dtype).at[:n, :n].set(self.P).at[n:, n:].set(jnp.diag(self.p))
        C2 = jnp.zeros((m, k), self.C.dtype).at[:k].set(jnp.diag(self.c))
        return P, jnp.concatenate([self.C, C2], axis=1)

    def factor(self, d_c, d_x, reg, Ap, shift=0.0):
        """As ``Dense.factor``; Ap (p, n + k) must vanish on the x₂ columns."""
        n, k = self.n, self.c.shape[0]
        C, c, Ap = self.C, self.c, Ap[:, :n]
        s = 1 + self.rel_reg + shift
        d1, d2 = d_x[:n] + reg, d_x[n:] + reg
        dk = d_c[:k]
        sigma = s * (self.p + c * c * dk + d2)
        omega = d_c.at[:k].set(dk * (s * (self.p + d2) + (s - 1) * c * c * dk) / sigma)
        diag11 = jnp.diag(self.P) + (C * C).T @ d_c + jnp.sum(Ap * Ap, axis=0) + d1
        K = self.P + (C.T * omega) @ C + Ap.T @ Ap + jnp.diag(d1 + (s - 1) * diag11)
        solve_k = cholesky.factor(K, self.method)
        couple = dk * c / sigma  # K₁₂ σ⁻¹ is Cᵀ[:k] diag(couple)

        def solve(r, w):
            r1 = r[:n] - C.T @ w
            r2 = r[n:] - c * w[:k]
            dx1 = solve_k(r1 - C[:k].T @ (couple * r2))
            Cdx1 = C @ dx1
            dx2 = r2 / sigma - couple * Cdx1[:k]
            return jnp.concatenate([dx1, dx2]), Cdx1 + self._pad(c * dx2)

        return solve


@functools.partial(jax.tree_util.register_dataclass, data_fields=["H", "p_s", "W", "soft"],
                   meta_fields=["method"])
@dataclasses.dataclass(frozen=True)
class Posture:
    """x = (q̇ (n), s (m)); P = blockdiag(H, diag(p_s)); C = [W, −diag(soft)].

    H: (n, n) SPD; p_s: (m,) slack costs; W: (m, n) rows; soft: (m,) 1 on soft rows, 0 on
    hard ones. Hard rows (soft = 0) keep s = 0: p_s = 1 there, no bounds and no coupling. The
    slack block of K is diagonal, σ = p_s + soft·d_c + d_s, so it is eliminated (Schur complement):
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
        """The number of velocities n (N = n + m)."""
        return self.H.shape[-1]

    def Px(self, x):
        """P x: (n + m,) → (n + m,)."""
        return jnp.concatenate([self.H @ x[: self.n], self.p_s * x[self.n :]])

    def Cx(self, x):
        """C x = W q̇ − soft·s: (n + m,) → (m,)."""
        return self.W @ x[: self.n] - self.soft * x[self.n :]

    def CTz(self, z):
        """Cᵀ z: (m,) → (n + m,)."""
        return jnp.concatenate([self.W.T @ z, -self.soft * z])

    def dense(self):
        """(P (n + m, n + m), C (m, n + m)) as matrices (for the ``"jaxopt_osqp"`` backend)."""
        n, m, dtype = self.n, self.W.shape[0], self.H.dtype
        P = jnp.zeros((n + m, n + m), dtype).at[:n, :n].set(self.H)
        P = P.at[n:, n:].set(jnp.diag(self.p_s))
        return P, jnp.concatenate([self.W, -jnp.diag(self.soft)], axis=1)

    def factor(self, d_c, d_x, reg, Ap, shift=0.0):
        """As ``Dense.factor`` (the relative shift only when ``shift`` > 0); Ap (p, n + m) must
        vanish on the slack columns (eq. 12 acts on q̇)."""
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
