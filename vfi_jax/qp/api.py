"""The QP solver's public entry points, ``solve_qp`` and ``solve_posture_qp``, and their results.

Both are pure, jit-compiled and vmappable, with optional leading batch axes (the method,
its statuses and stopping test: ``vfi_jax.qp``). Each sanitises its input (bad input is
reported by status, never raised), builds one problem's Newton structure (``kkt.Dense``,
``kkt.Separable`` or ``kkt.Posture``) and ``kkt.Problem``, runs the chosen backend (``vfi_jax.qp.backends``) on
it, and vectorises that over the batch: split over the devices, in vmapped chunks.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax.devices import spread
from vfi_jax.qp import backends, cholesky
from vfi_jax.qp.backends import Backend
from vfi_jax.qp.kkt import Dense, Posture, Problem, Separable, Status, all_finite
from vfi_jax.qp.settings import IPMSettings

__all__ = ["Backend", "PostureQPResult", "QPResult", "Status", "default_tolerance", "solve_posture_qp", "solve_qp"]

DEFAULT_SETTINGS = IPMSettings()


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
    """Stopping tolerance used when ``tol=None``: 1e-9 for float64, 1e-4 for float32
    (``IPMSettings.tol_float64``, ``tol_float32``)."""
    return DEFAULT_SETTINGS.default_tolerance(dtype)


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


def _solve_rows(kkt, q, A, b, lo, hi, x0, ok, infeasible, backend, settings, obj0=0.0, fixed=False):
    """Run a backend on a sanitised single problem and assemble the outputs.

    kkt: the problem's structure; q (N,), A (p, N), b (p,), lo, hi (m + N,), x0 (N,) or None:
    the rows form of ``kkt.Problem``; ok: input valid; infeasible: some lower bound exceeds
    its upper bound; fixed: rows with lo = hi are solved as equalities (``Problem.fixed``; False:
    none are). Lanes that are not (ok & ~infeasible) are solved on a trivial stand-in
    problem and reported by status, with x = 0. Returns (x, y, signed z, status, iterations,
    primal residual, dual residual, objective).
    """
    run = ok & ~infeasible
    q_s = jnp.where(run, q, 0)
    b_s = jnp.where(run, b, 0)
    lo_s = jnp.where(run, lo, -jnp.inf)
    hi_s = jnp.where(run, hi, jnp.inf)
    x0_s = None if x0 is None else jnp.where(run, x0, 0)
    A_s = jnp.where(run, A, 0)
    problem = Problem(q=q_s, A=A_s, b=b_s, lo=lo_s, hi=hi_s, x0=x0_s, obj0=jnp.where(run, obj0, 0),
                      fixed=(lo_s == hi_s) if fixed else None)
    sol = backends.get(backend).solve(kkt, problem, settings)
    x = jnp.where(run, sol.x, 0)
    y = jnp.where(run, sol.y, 0)
    zu, zl = jnp.where(run, sol.z_u, 0), jnp.where(run, sol.z_l, 0)
    pres, dres, obj = _rows_residual(kkt, q_s, A_s, b_s, lo_s, hi_s, x, y, zu, zl)
    status = jnp.where(
        ~ok, Status.NON_FINITE_INPUT, jnp.where(infeasible, Status.PRIMAL_INFEASIBLE, sol.status)
    ).astype(jnp.int32)
    it = jnp.where(run, sol.iterations, 0).astype(jnp.int32)
    zero = lambda v: jnp.where(run, v, 0)  # noqa: E731
    return x, y, zu - zl, status, it, zero(pres), zero(dres), zero(obj)


def _full_precision():
    """Every product of the solver at the inputs' full precision. On NVIDIA GPUs JAX's
    default for float32 matmuls is TF32 (10-bit mantissa): measured on an H100, it left
    10.6 % of float32 problems SOLVED at B = 1,024 against 87.7 % at full precision
    (docs/qp.md). float64 is unaffected; on the CPU this changes nothing."""
    return jax.default_matmul_precision("highest")


def _options(dtype, tol, max_iter, backend, chunk, linalg, compact, restart, refine=False):
    """Resolve the defaults of tol, max_iter, chunk and linalg (see ``solve_qp``): the call's
    ``IPMSettings`` (with ``refine``), chunk and linalg."""
    settings = IPMSettings(tol=tol, max_iter=max_iter, compact=compact, restart=restart, refine=refine)
    settings = settings.resolved(dtype, backend)
    if chunk == "auto":
        chunk = settings.cpu_chunk if jax.default_backend() == "cpu" else None
    if linalg == "auto":
        linalg = "lapack"
    elif linalg not in cholesky.METHODS:
        raise ValueError(f"unknown linalg {linalg!r}; use 'auto' or one of {', '.join(cholesky.METHODS)}")
    return settings, chunk, linalg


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


@jax.jit
def _patterns(P, A, C):
    """The nonzero patterns over the batch: P (N, N), A's columns (N,), C (m, N), bool."""
    lead = lambda a, k: tuple(range(a.ndim - k))  # noqa: E731
    return (jnp.any(P != 0, axis=lead(P, 2)), jnp.any(A != 0, axis=lead(A, 1)), jnp.any(C != 0, axis=lead(C, 2)))


Split = tuple[tuple[int, ...], tuple[int, ...]]


def separable_columns(P, A, C) -> Split | None:
    """The separable tail of a batch of problems (``kkt.Separable``): the columns j whose P
    entries off the diagonal and A entries are zero, and whose C column has one nonzero, in
    a row no other chosen column uses — in every problem of the batch. Returns (columns,
    their rows), or None where there are none or the inputs are traced (inside a caller's
    jit or vmap the pattern is unknown, and the dense structure is used). P (*B, N, N),
    A (*B, p, N), C (*B, m, N)."""
    if any(isinstance(a, jax.core.Tracer) for a in (P, A, C)):
        return None
    Pnz, Anz, Cnz = (np.asarray(a) for a in jax.device_get(_patterns(P, A, C)))
    off = Pnz & ~np.eye(Pnz.shape[0], dtype=bool)
    candidates = np.flatnonzero(~off.any(0) & ~off.any(1) & ~Anz & (Cnz.sum(0) == 1))
    cols, rows = [], []
    for j in candidates[: Pnz.shape[0] - 1]:  # at least one dense column stays
        r = int(np.flatnonzero(Cnz[:, j])[0])
        if r not in rows:
            cols.append(int(j))
            rows.append(r)
    return (tuple(cols), tuple(rows)) if cols else None


def solve_qp(
    P, q, A, b, C, l, u, lb, ub, x0=None, *, tol=None, max_iter=None, backend: Backend = "ipm",
    chunk="auto", linalg="auto", compact=True, restart=False, devices="auto", refine=True, structure="auto",
) -> QPResult:
    """Solve min ½xᵀPx + qᵀx s.t. Ax = b, l ≤ Cx ≤ u, lb ≤ x ≤ ub (see module docstring).

    Args:
      P: (*B, n, n) symmetric PSD. q: (*B, n). A: (*B, p, n), b: (*B, p) (p may be 0).
      C: (*B, m, n), l, u: (*B, m) (m may be 0). lb, ub: (*B, n). l, u, lb, ub may be ±inf.
      x0: optional (*B, n) warm start (e.g. the previous solution); None starts cold.
      tol: stopping tolerance (default ``default_tolerance(dtype)`` for "ipm", 1e-3 for
        "jaxopt_osqp"). max_iter: iteration cap (default 50 for "ipm", 4000 for OSQP).
      backend: a name of ``vfi_jax.qp.backends``: "ipm" (the interior-point method in XLA
        operations, ``backends.xla``), "pallas" (the same method as one fused kernel per
        problem, ``backends.pallas``; ``solve_posture_qp`` only), "cuda" (the same method as
        one CUDA kernel, a warp per problem, ``backends.cuda``; ``solve_posture_qp`` on a GPU
        only) or "jaxopt_osqp" (BoxOSQP, ``backends.jaxopt_osqp``).
      devices: the flattened batch is split over this many of the default backend's
        devices, all of them for "auto" (on a CPU, one device per core: ``vfi_jax.devices``;
        measured, docs/qp.md, "Devices"); 1 keeps it on one.
      chunk: each device's share is solved in vmapped chunks of this size, one after the
        other (each stops at its own slowest problem and stays in cache); None vmaps the
        whole share at once. "auto": 16 on CPU, None on GPU (measured, docs/qp.md).
      linalg: how the Newton matrix is factored and solved, a ``vfi_jax.qp.cholesky`` method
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
      refine: one round of iterative refinement in every step (default; docs/qp.md, "Why 13
        of 3,072 failed": without it some converged problems spoil). False: the plain step,
        for callers that measured they need no more (the support polygons' LPs: 1.5× faster).
      structure: "auto" (default): on concrete inputs, variables that enter one inequality
        row each with a diagonal cost and no equality (slacks) are eliminated in every
        Newton step (``separable_columns``, ``kkt.Separable``; docs/qp.md, "The generic
        path"), so the factorisation is of the other variables only; traced inputs, or
        "dense", factor the whole (N, N) matrix. The answer is the same to round-off. The
        check is a call of its own and a copy of the patterns to the host: on the 2-core VM a
        single 8-variable QP without slacks took 0.39 ms with it and 0.21 ms with "dense"
        (a single posture QP in this form 2.0 ms against 5.0), so many small calls without
        slacks are faster with "dense".

    The batch axes *B of all arguments broadcast together. The dtype is that of the
    inputs (float64 or float32). Returns a ``QPResult``. Compiled (``jax.jit``) for each
    shape, option and structure; callable inside a caller's jit or vmap.
    """
    if structure not in ("auto", "dense"):
        raise ValueError(f"unknown structure {structure!r}; use 'auto' or 'dense'")
    split = separable_columns(P, A, C) if structure == "auto" else None
    return _solve_qp(P, q, A, b, C, l, u, lb, ub, x0, tol=tol, max_iter=max_iter, backend=backend, chunk=chunk,
                     linalg=linalg, compact=compact, restart=restart, devices=devices, refine=refine, split=split)


@jax.jit(static_argnames=("tol", "max_iter", "backend", "chunk", "linalg", "compact", "restart", "devices", "refine",
                          "split"))
def _solve_qp(P, q, A, b, C, l, u, lb, ub, x0, *, tol, max_iter, backend, chunk, linalg, compact, restart, devices,
              refine, split: Split | None) -> QPResult:
    """``solve_qp`` with its structure resolved: ``split`` = (columns, rows) of a separable
    tail (``separable_columns``), or None for the dense structure."""
    dtype = jnp.result_type(P, q, A, b, C, l, u, lb, ub)
    cast = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    P, q, A, b, C, l, u, lb, ub = map(cast, (P, q, A, b, C, l, u, lb, ub))
    x0 = None if x0 is None else cast(x0)
    # the dense path refines every step: its active rows' multipliers carry the rounding of
    # the Newton step times z/t (docs/qp.md, "Why 13 of 3,072 failed"); a solve costs little
    # beside the factorisation of an (n, n) K formed from m rows
    settings, chunk, linalg = _options(dtype, tol, max_iter, backend, chunk, linalg, compact, restart, refine=refine)

    def one(P, q, A, b, C, l, u, lb, ub, x0):
        lo, hi = jnp.concatenate([l, lb]), jnp.concatenate([u, ub])
        ok = all_finite(P, q, A, b, C) & _valid_bounds(lo, hi)
        if x0 is not None:
            ok = ok & all_finite(x0)
        infeasible = jnp.any(lo > hi)
        n, m = q.shape[0], l.shape[0]
        P_s, C_s = jnp.where(ok, P, jnp.eye(n, dtype=dtype)), jnp.where(ok, C, 0)
        if split is None:
            kkt = Dense(P_s, C_s, linalg, settings.rel_reg)
            x, y, zc, status, it, pres, dres, obj = _solve_rows(kkt, q, A, b, lo, hi, x0, ok, infeasible, backend,
                                                                settings, fixed=True)
            return QPResult(x, status, it, pres, dres, obj, y, zc[:m], zc[m:])
        # the separable columns last, their rows first (kkt.Separable's order), and back
        cols, rows = map(np.array, split)
        rest, other = np.setdiff1d(np.arange(n), cols), np.setdiff1d(np.arange(m), rows)
        perm, rperm = np.concatenate([rest, cols]), np.concatenate([rows, other])
        kkt = Separable(P_s[rest][:, rest], C_s[rperm][:, rest], jnp.diagonal(P_s)[cols], C_s[rows, cols], linalg,
                        settings.rel_reg)
        lo_p = jnp.concatenate([l[rperm], lb[perm]])
        hi_p = jnp.concatenate([u[rperm], ub[perm]])
        x0_p = None if x0 is None else x0[perm]
        x, y, zc, status, it, pres, dres, obj = _solve_rows(kkt, q[perm], A[:, perm], b, lo_p, hi_p, x0_p, ok,
                                                            infeasible, backend, settings, fixed=True)
        inv, rinv = np.argsort(perm), np.argsort(rperm)
        return QPResult(x[inv], status, it, pres, dres, obj, y, zc[:m][rinv], zc[m:][inv])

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
    settings, chunk, linalg = _options(dtype, tol, max_iter, backend, chunk, linalg, compact, restart)

    def one(J, e, lam, alpha, W, w, s_max, qd_min, qd_max, a_eq, b_eq, x0):
        n, m = J.shape[-1], W.shape[0]
        ok = (
            all_finite(J, e, lam, alpha, W, a_eq, b_eq)
            & _valid_bounds(qd_min, qd_max)
            & _valid_bounds(jnp.zeros_like(w), w)
            & ~jnp.any(jnp.isnan(s_max))
        )
        if x0 is not None:
            ok = ok & all_finite(x0)
        soft = (s_max > 0).astype(dtype)
        J_s, W_s = jnp.where(ok, J, 0), jnp.where(ok, W, 0)
        lam_s, alpha_s = jnp.where(ok, lam, 1), jnp.where(ok, alpha, 1)
        # the QP in x = (q̇, s) is half the cost (7) less ½‖e‖²:
        # P = blockdiag(JᵀJ + λ²I, α²I), q = (Jᵀe, 0)
        H = J_s.T @ J_s + lam_s**2 * jnp.eye(n, dtype=dtype)
        p_s = jnp.where(soft > 0, alpha_s**2, 1)
        kkt = Posture(H, p_s, W_s, soft, linalg)
        q = jnp.concatenate([J_s.T @ jnp.where(ok, e, 0), jnp.zeros((m,), dtype)])
        A = jnp.concatenate([a_eq, jnp.zeros((a_eq.shape[0], m), dtype)], axis=1)
        s_lo = jnp.where(soft > 0, 0, -jnp.inf)
        s_hi = jnp.where(soft > 0, s_max, jnp.inf)
        lo = jnp.concatenate([jnp.full((m,), -jnp.inf, dtype), qd_min, s_lo])
        hi = jnp.concatenate([w, qd_max, s_hi])
        infeasible = jnp.any(qd_min > qd_max)
        if x0 is not None:
            x0 = x0 * jnp.concatenate([jnp.ones((n,), dtype), soft])  # hard slacks are 0
        x, _, _, status, it, pres, dres, obj = _solve_rows(
            kkt, q, A, b_eq, lo, hi, x0, ok, infeasible, backend, settings, 0.5 * jnp.where(ok, e @ e, 0)
        )
        x = jnp.concatenate([x[:n], x[n:] * soft])  # hard-row slacks are exactly 0
        cost = 2 * obj + jnp.where(ok & ~infeasible, e @ e, 0)
        return PostureQPResult(x[:n], x[n:], status, it, pres, dres, cost)

    with _full_precision():
        return _vectorise(one, args + (x0,), (2, 1, 0, 0, 2, 1, 1, 1, 1, 2, 1, 1), chunk, devices)
