"""The generic path (``qp.solve_qp``) on degenerate QPs, against Clarabel (issue 38, item 1).

Each hypothesis example draws two small problems (n = 8, m = 8, p = 2) of each degenerate
kind from a seed, solved with LAPACK's factorisation in one batch per structure (the kinds
with slacks through the separable one, ``kkt.Separable``; the others through the dense one)
and with the other factorisations in one dense batch:

- ``zero_margin``: rows tight at the unconstrained minimiser (active, multiplier 0);
- ``pinned_slacks``: the posture shape in small, slacks on every row whose boxes are exactly
  the slack each row needs ([0, 0] where it needs none) and hard rows tight at 0;
- ``parallel_rows``: rows nearly parallel (1e-7 apart), both sides near active;
- ``rank_deficient``: two equality rows, the second a multiple of the first (consistent);
- ``infeasible_*``: a row and its negation that exclude each other (with and without
  slacks), and an equality outside the box; these must end ``PRIMAL_INFEASIBLE``.

Solved problems must be SOLVED, violate nothing by more than 1e-8 and reach Clarabel's
objective within 1e-7 · max(|f*|, 1e-3) + 1e-9, for every factorisation (``cholesky.METHODS``).
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vfi_jax  # noqa: F401  (float64)
from vfi_jax import qp
from vfi_jax.qp import Status, cholesky
from vfi_jax.qp.api import separable_columns
from vfi_jax.qp.problems import posture_general, random_posture_qps

VIOL, GAP = 1e-8, 1e-7
N, M, P_EQ = 8, 8, 2


def _base(rng):
    """A strictly convex cost, an equality through a feasible point x_f, generous boxes."""
    F = rng.normal(size=(N, N))
    x_f = rng.normal(size=N)
    A = rng.normal(size=(P_EQ, N))
    return F.T @ F + 0.1 * np.eye(N), rng.normal(size=N), A, A @ x_f, x_f


def zero_margin(rng):
    P, _, A, _, _ = _base(rng)
    x_min = rng.normal(size=N)
    q = -P @ x_min  # x_min minimises the cost and is feasible: every tight row has multiplier 0
    C = rng.normal(size=(M, N))
    u = C @ x_min + np.where(np.arange(M) < M // 2, 0.0, rng.uniform(0.1, 1, M))
    lb, ub = x_min - np.where(np.arange(N) % 3 == 0, 0.0, 1.0), x_min + 1.0  # some boxes tight too
    return P, q, A, A @ x_min, C, np.full(M, -np.inf), u, lb, ub


def pinned_slacks(rng):
    """x = (v (4), s (4)); rows W v − s ≤ w (4 soft) and W2 v ≤ 0 (4 hard, tight at v = 0)."""
    k = N // 2
    W, W2 = rng.normal(size=(k, k)), rng.normal(size=(M - k, k))
    w = np.where(rng.uniform(size=k) < 0.5, -rng.uniform(0, 0.1, k), rng.uniform(0, 0.5, k))
    F = rng.normal(size=(3, k))
    P = np.zeros((N, N))
    P[:k, :k] = 2 * (F.T @ F + 0.01 * np.eye(k))
    P[k:, k:] = 2 * 10.0 ** rng.uniform(-1, 1) * np.eye(k)
    q = np.concatenate([2 * F.T @ rng.normal(size=3), np.zeros(k)])
    C = np.block([[W, -np.eye(k)], [W2, np.zeros((M - k, k))]])
    u = np.concatenate([w, np.zeros(M - k)])
    lb = np.concatenate([-rng.uniform(0.05, 1, k), np.zeros(k)])
    ub = np.concatenate([rng.uniform(0.05, 1, k), np.maximum(-w, 0)])  # exactly the slack needed
    a = np.zeros((P_EQ, N))
    a[0, :k] = rng.normal(size=k)
    a[1, 0] = 1.0
    return P, q, a, np.zeros(P_EQ), C, np.full(M, -np.inf), u, lb, ub


def parallel_rows(rng):
    P, q, A, b, x_f = _base(rng)
    C = rng.normal(size=(M, N))
    C[1::2] = C[::2] + 1e-7 * rng.normal(size=(M // 2, N))
    Cx = C @ x_f
    l, u = Cx - rng.uniform(0, 0.1, M), Cx + rng.uniform(0, 0.1, M)
    return P, 10 * q, A, b, C, l, u, x_f - 1, x_f + 1


def rank_deficient(rng):
    P, q, A, b, x_f = _base(rng)
    A[1] = -3.0 * A[0]
    C = rng.normal(size=(M, N))
    return P, q, A, A @ x_f, C, C @ x_f - 0.5, C @ x_f + 0.5, x_f - 1, x_f + 1


def infeasible_rows(rng):
    P, q, A, b, x_f = _base(rng)
    C = rng.normal(size=(M, N))
    C[1] = -C[0]
    l, u = np.full(M, -np.inf), C @ x_f + 1.0
    u[0], u[1] = C[0] @ x_f - 0.5, -(C[0] @ x_f) - 0.5  # C0 x ≤ c − ½ and C0 x ≥ c + ½
    return P, q, A, b, C, l, u, x_f - 1, x_f + 1


def infeasible_equality(rng):
    P, q, A, b, x_f = _base(rng)
    A[1] = 0.0
    A[1, 0] = 1.0
    b[1] = x_f[0] + 5.0  # x_0 = x_f0 + 5 outside the box x_f ± 1
    C = rng.normal(size=(M, N))
    return P, q, A, b, C, np.full(M, -np.inf), C @ x_f + 1.0, x_f - 1, x_f + 1


def infeasible_slacks(rng):
    """pinned_slacks with two hard rows that contradict: W2₀ v ≤ −½ and −W2₀ v ≤ −½."""
    P, q, a, b, C, l, u, lb, ub = pinned_slacks(rng)
    k = N // 2
    C[k + 1] = -C[k]
    u[k], u[k + 1] = -0.5, -0.5
    return P, q, a, b, C, l, u, lb, ub


SOLVABLE = (zero_margin, pinned_slacks, parallel_rows, rank_deficient)
INFEASIBLE = (infeasible_rows, infeasible_equality, infeasible_slacks)


def clarabel(P, q, A, b, C, l, u, lb, ub):
    """Clarabel's x (None if it finds none) at tolerances 1e-12; both sides of C as rows."""
    fu, fl = np.isfinite(u), np.isfinite(l)
    G, h = np.concatenate([C[fu], -C[fl]]), np.concatenate([u[fu], -l[fl]])
    return qpsolvers.solve_qp(P, q, G, h, A, b, lb, ub, solver="clarabel",
                              tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)


def violation(P, q, A, b, C, l, u, lb, ub, x):
    Cx = C @ x
    return float(max(np.max(np.abs(A @ x - b)), np.max(np.maximum(Cx - u, 0)), np.max(np.maximum(l - Cx, 0)),
                     np.max(np.maximum(x - ub, 0)), np.max(np.maximum(lb - x, 0))))


def check_batch(problems, linalg, structure="auto"):
    """Solve ``problems`` with ``linalg`` and ``structure`` and check each against Clarabel.
    With "auto" the problems of one structure (``separable_columns``) are one batch, so the
    kinds with slacks (pinned_slacks, infeasible_slacks, the posture family) go through the
    separable structure and the others through the dense one; with "dense" all are one batch."""
    groups: dict = {}
    for kind, pr in problems:
        key = separable_columns(pr[0], pr[2], pr[4]) if structure == "auto" else None
        groups.setdefault(key, []).append((kind, pr))
    for group in groups.values():
        check_solved(group, linalg, structure)


def check_solved(problems, linalg, structure):
    args = [np.stack(a) for a in zip(*(pr for _, pr in problems))]
    r = qp.solve_qp(*args, linalg=linalg, structure=structure)
    status, x, obj = np.asarray(r.status), np.asarray(r.x), np.asarray(r.objective)
    for i, (kind, pr) in enumerate(problems):
        ref = clarabel(*pr)
        if kind in INFEASIBLE:
            assert ref is None, kind.__name__  # the reference agrees there is no solution
            assert status[i] == Status.PRIMAL_INFEASIBLE, (kind.__name__, Status(int(status[i])).name)
            continue
        assert ref is not None, kind.__name__
        f_ref = 0.5 * ref @ pr[0] @ ref + pr[1] @ ref
        assert status[i] == Status.SOLVED, (kind.__name__, Status(int(status[i])).name)
        assert violation(*pr, x[i]) <= VIOL, kind.__name__
        assert abs(obj[i] - f_ref) <= GAP * max(abs(f_ref), 1e-3) + 1e-9, (kind.__name__, obj[i], f_ref)


# "scalar" compiles for ~20 s on the 2-core VM, so it is in the slow tier
@pytest.mark.parametrize("linalg", [pytest.param(m, marks=pytest.mark.slow) if m == "scalar" else m
                                    for m in cholesky.METHODS])
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_degenerate_qps_match_clarabel(linalg, seed):
    """With LAPACK's factorisation each structure gets its batch; the others factor the
    dense structure only (the separable one factors an n × n matrix by the same code)."""
    rng = np.random.default_rng(seed)
    check_batch([(kind, kind(rng)) for kind in SOLVABLE + INFEASIBLE for _ in range(2)], linalg,
                "auto" if linalg == "lapack" else "dense")


@pytest.mark.parametrize("structure", ["auto", "dense"])
def test_fixed_slack_boxes_of_the_posture_family(structure):
    """The 13 problems of 3 × 1,024 (scripts/qp_robustness.py, seeds 0–2) that ended MAX_ITER
    through the dense path before rows with lo = hi were solved as equalities and the dense
    path's steps refined (docs/qp.md, "Why 13 of 3,072 failed"): all SOLVED, to Clarabel's
    objective, through the separable structure and the dense one."""
    picks = {0: [393, 413, 533, 815, 928, 984], 1: [30], 2: [26, 383, 425, 467, 701, 705]}
    problems = []
    for seed, index in picks.items():
        general = posture_general(random_posture_qps(np.random.default_rng(seed), 1024))
        problems += [(posture_general, tuple(a[i] for a in general)) for i in index]
    check_batch(problems, "lapack", structure)
