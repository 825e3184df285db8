"""Random posture-like QPs and a NumPy reference solve, shared by the QP tests and
scripts/bench_qp.py (NumPy only; the reference needs the test extra, qpsolvers). The same
problems in ``solve_qp``'s dense form, a slack on every row, are ``posture_general``.

The family mimics the posture generator's QP (paper eqs. 6, 7, 12, 13): n = 25 velocities,
m VFI rows of which the first ``n_soft`` may carry a slack. A soft row violated at q̇ = 0 by
its tightened bound (w < 0) gets s_max = −w, so q̇ = 0 with the slack at its bound is
feasible, as the paper's construction guarantees (§3); the other rows have w ≥ 0 (some hard
rows exactly 0, q̇ = 0 on the boundary) and s_max = 0. Velocity bounds straddle 0 (some exactly 0, a joint
at its limit); the equality is (12) with a random unit quaternion. The task scale spans five
decades, so the optimum's active set ranges from a few constraints to a degenerate vertex.
"""

from __future__ import annotations

import numpy as np


def random_posture_qps(rng, batch, n=25, m=64, n_soft=48, k=6):
    """A dict of ``solve_posture_qp`` arguments (float64 NumPy), each with leading (batch,).

    Keys: J (B, k, n), e (B, k), lam (B,), alpha (B,), W (B, m, n), w (B, m), s_max (B, m),
    qd_min, qd_max (B, n), a_eq (B, 1, n), b_eq (B, 1).
    """
    J = rng.normal(size=(batch, k, n))
    e = rng.normal(size=(batch, k)) * 10.0 ** rng.uniform(-3, 1.5, size=(batch, 1))
    lam = 10.0 ** rng.uniform(-2, 0, size=batch)
    alpha = 10.0 ** rng.uniform(-1, 1, size=batch)
    W = rng.normal(size=(batch, m, n))
    soft = np.arange(m) < n_soft
    # per problem: the share of soft rows violated at q̇ = 0, of hard rows tight at q̇ = 0
    # and of velocity bounds at 0 (so active sets range from a few rows to a vertex)
    share = rng.uniform(size=(batch, 1, 1)) * np.array([[[0.9], [0.4], [0.2]]])
    w_free = rng.uniform(0, 0.5, size=(batch, m))  # q̇ = 0 strictly inside
    violated = rng.uniform(size=(batch, m)) < share[:, 0]
    w_soft = np.where(violated, -rng.uniform(0, 0.1, size=(batch, m)), w_free)
    w_hard = w_free * (rng.uniform(size=(batch, m)) >= share[:, 1])
    w = np.where(soft, w_soft, w_hard)
    s_max = np.where(soft, np.maximum(-w_soft, 0.0), 0.0)
    qd_max = rng.uniform(0.05, 2, size=(batch, n)) * (rng.uniform(size=(batch, n)) >= share[:, 2])
    qd_min = -rng.uniform(0.05, 2, size=(batch, n)) * (rng.uniform(size=(batch, n)) >= share[:, 2])
    r = rng.normal(size=(batch, 4))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    a_eq = np.zeros((batch, 1, n))
    a_eq[:, 0, :4] = r
    return dict(J=J, e=e, lam=lam, alpha=alpha, W=W, w=w, s_max=s_max, qd_min=qd_min,
                qd_max=qd_max, a_eq=a_eq, b_eq=np.zeros((batch, 1)))


def posture_general(p):
    """Posture problems (a batch dict of ``random_posture_qps``) in ``solve_qp``'s form, with a
    slack on every row: x = (q̇, s) ∈ R^(n+m), so N = n + m.

        min ½xᵀPx + qᵀx,  P = blockdiag(2(JᵀJ + λ²I), 2α²I),  q = (2Jᵀe, 0)
        s.t. a_eq q̇ = b_eq,  W q̇ − s ≤ w (C = [W, −I], l = −inf, u = w),
             q̇_min ≤ q̇ ≤ q̇_max,  0 ≤ s ≤ s_max (s_max = 0 on hard rows)

    The slack boxes are exactly the slack each row needs: a soft row violated at q̇ = 0 has
    s_max = −w, so the feasible set touches that bound, and every hard row (and every soft row
    that q̇ = 0 satisfies) has the box [0, 0], of zero width (at least 17 of the 64 rows of
    every problem of the default family). ½xᵀPx + qᵀx is the posture cost (eqs. 6–7) less
    ‖e‖². Returns the tuple
    (P (B, N, N), q (B, N), A (B, 1, N), b (B, 1), C (B, m, N), l, u (B, m), lb, ub (B, N)).
    """
    J, W, s_max = p["J"], p["W"], p["s_max"]
    B, _, n = J.shape
    m = W.shape[1]
    P = np.zeros((B, n + m, n + m))
    P[:, :n, :n] = 2 * (np.einsum("bki,bkj->bij", J, J) + p["lam"][:, None, None] ** 2 * np.eye(n))
    P[:, n:, n:] = 2 * p["alpha"][:, None, None] ** 2 * np.eye(m)
    q = np.concatenate([2 * np.einsum("bki,bk->bi", J, p["e"]), np.zeros((B, m))], axis=1)
    C = np.concatenate([W, -np.broadcast_to(np.eye(m), (B, m, m))], axis=2)
    A = np.concatenate([p["a_eq"], np.zeros((B, p["a_eq"].shape[1], m))], axis=2)
    lb = np.concatenate([p["qd_min"], np.zeros((B, m))], axis=1)
    ub = np.concatenate([p["qd_max"], np.maximum(s_max, 0.0)], axis=1)
    return P, q, A, p["b_eq"], C, np.full((B, m), -np.inf), p["w"], lb, ub


def take(problems, i):
    """Problem i of a batch dict (or a slice of it): each array's leading axis indexed."""
    return {key: v[i] for key, v in problems.items()}


def posture_cost(p, qd, s):
    """‖J q̇ + e‖² + λ²‖q̇‖² + α²‖s‖² of one problem p (eq. 6–7); qd (n,), s (m,)."""
    return float(np.sum((p["J"] @ qd + p["e"]) ** 2) + p["lam"] ** 2 * qd @ qd
                 + p["alpha"] ** 2 * s @ s)


def posture_violation(p, qd, s):
    """Max violation of W q̇ ≤ w + s, 0 ≤ s ≤ s_max, bounds (13), equality (12) of one problem
    p; qd (n,), s (m,)."""
    parts = [p["W"] @ qd - s - p["w"], -s, s - np.maximum(p["s_max"], 0), p["qd_min"] - qd,
             qd - p["qd_max"], np.abs(p["a_eq"] @ qd - p["b_eq"])]
    return float(max(np.max(np.maximum(v, 0), initial=0.0) for v in parts))


def posture_dense(p):
    """One posture problem as (P, q, G, h, A, b, lb, ub) in x = (q̇, s_soft), the hard-row
    slacks dropped (qpsolvers form: ½xᵀPx + qᵀx, Gx ≤ h, Ax = b, lb ≤ x ≤ ub); also E with
    s = E x[n:]. With k soft rows, N = n + k: P (N, N), q (N,), G (m, N), h (m,), A (p, N),
    b (p,), lb, ub (N,), E (m, k)."""
    J, W, s_max = p["J"], p["W"], p["s_max"]
    n, m = J.shape[1], W.shape[0]
    soft = np.flatnonzero(s_max > 0)
    E = np.zeros((m, soft.size))
    E[soft, np.arange(soft.size)] = 1
    N = n + soft.size
    P = np.zeros((N, N))
    P[:n, :n] = 2 * (J.T @ J + p["lam"] ** 2 * np.eye(n))
    P[n:, n:] = 2 * p["alpha"] ** 2 * np.eye(soft.size)
    q = np.concatenate([2 * J.T @ p["e"], np.zeros(soft.size)])
    G = np.concatenate([W, -E], axis=1)
    A = np.concatenate([p["a_eq"], np.zeros((p["a_eq"].shape[0], soft.size))], axis=1)
    lb = np.concatenate([p["qd_min"], np.zeros(soft.size)])
    ub = np.concatenate([p["qd_max"], s_max[soft]])
    return P, q, G, p["w"], A, p["b_eq"], lb, ub, E


def reference_posture(p, feas_tol=1e-10):
    """Reference optimum of one posture problem: (q̇ (n,), s (m,), cost, solver name).

    Tries quadprog (dual active set, exact), then DAQP and Clarabel at tight tolerances,
    keeping the cheapest solution that violates nothing by more than feas_tol. Raises if
    none qualifies (a reference failure must not pass silently)."""
    import qpsolvers

    P, q, G, h, A, b, lb, ub, E = posture_dense(p)
    n = p["J"].shape[1]
    best = None
    for solver, opts in [
        ("quadprog", {}),
        ("daqp", dict(primal_tol=1e-12, dual_tol=1e-12)),
        ("clarabel", dict(tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)),
    ]:
        x = qpsolvers.solve_qp(P, q, G, h, A, b, lb, ub, solver=solver, **opts)
        if x is None:
            continue
        qd, s = x[:n], E @ x[n:]
        cost = posture_cost(p, qd, s)
        if posture_violation(p, qd, s) <= feas_tol and (best is None or cost < best[2]):
            best = (qd, s, cost, solver)
        if best is not None and solver == "quadprog":
            break
    if best is None:
        raise RuntimeError("no reference solver solved the problem")
    return best
