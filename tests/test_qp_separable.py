"""The separable tail of the generic path (``kkt.Separable``, ``api.separable_columns``; issue 38,
item 2): the structure found, the Newton step against a dense NumPy solve of the whole system,
and the solutions against the dense structure and Clarabel."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import qpsolvers

import vfi_jax  # noqa: F401  (float64)
from vfi_jax import qp
from vfi_jax.qp import Status
from vfi_jax.qp.api import separable_columns
from vfi_jax.qp.kkt import Dense, Separable
from vfi_jax.qp.problems import posture_general, random_posture_qps


def slack_problem(rng, n=5, m=6, k=4):
    """x = (v (n), s (k)): rows C v + c·s on the first k rows, the rest plain; a diagonal slack cost."""
    F = rng.normal(size=(n, n))
    P = np.zeros((n + k, n + k))
    P[:n, :n] = F.T @ F + 0.1 * np.eye(n)
    P[n:, n:] = np.diag(rng.uniform(0.1, 2, k))
    C = np.zeros((m, n + k))
    C[:, :n] = rng.normal(size=(m, n))
    C[np.arange(k), n + np.arange(k)] = rng.choice([-1.0, 1.0], k) * rng.uniform(0.5, 2, k)
    return P, C


def test_the_slacks_of_the_posture_family_are_found():
    P, _, A, _, C, *_ = posture_general(random_posture_qps(np.random.default_rng(0), 8))
    cols, rows = separable_columns(P, A, C)
    n, m = 25, C.shape[1]
    assert cols == tuple(range(n, n + m)) and rows == tuple(range(m))


def test_columns_that_couple_are_not_separable():
    """A column is left dense where any problem of the batch couples it: through P, A, or a
    second row; of two columns on one row the first keeps it."""
    rng = np.random.default_rng(1)
    P, C = slack_problem(rng)  # 5 dense columns; slacks 5..8 on rows 0..3
    A = np.zeros((1, 9))
    A[0, :5] = 1.0
    pair = lambda a, b: np.stack([a, b])  # noqa: E731
    assert separable_columns(pair(P, P), pair(A, A), pair(C, C)) == ((5, 6, 7, 8), (0, 1, 2, 3))
    P2 = P.copy()
    P2[5, 0] = P2[0, 5] = 0.1
    assert separable_columns(pair(P, P2), pair(A, A), pair(C, C)) == ((6, 7, 8), (1, 2, 3))
    A2 = A.copy()
    A2[0, 6] = 1.0
    assert separable_columns(pair(P, P), pair(A, A2), pair(C, C)) == ((5, 7, 8), (0, 2, 3))
    C2 = C.copy()
    C2[1, 7] = 0.5
    assert separable_columns(pair(P, P), pair(A, A), pair(C, C2)) == ((5, 6, 8), (0, 1, 3))
    C3 = C.copy()
    C3[:, 6] = 0
    C3[0, 6] = 2.0
    assert separable_columns(P, A, C3) == ((5, 7, 8), (0, 2, 3))


def test_traced_inputs_use_the_dense_structure():
    P, _, A, _, C, *_ = posture_general(random_posture_qps(np.random.default_rng(0), 2))
    seen = []
    jax.jit(lambda P, A, C: seen.append(separable_columns(P, A, C)) or 0)(P, A, C)
    assert seen == [None]


@pytest.mark.parametrize("shift", [0.0, 1e-6])
def test_the_newton_step_is_the_dense_one(shift):
    """Separable.factor against a NumPy solve of the whole (n + k) system K dx = r − C_fullᵀw,
    K = P + Cᵀdiag(d_c)C + ApᵀAp + diag(d_x + reg), its diagonal scaled by 1 + rel_reg + shift;
    weights from 1e-8 to 1e10 (an active row, a fixed row's 1/δ)."""
    rng = np.random.default_rng(2)
    n, m, k = 5, 6, 4
    P, C = slack_problem(rng, n, m, k)
    Ap = np.zeros((2, n + k))
    Ap[:, :n] = rng.normal(size=(2, n)) * 1e4
    d_c = 10.0 ** rng.uniform(-8, 10, m)
    d_x = 10.0 ** rng.uniform(-8, 10, n + k)
    reg, rel_reg = 1e-12, 1e-13
    r, w = rng.normal(size=n + k), rng.normal(size=m)
    K = P + C.T @ np.diag(d_c) @ C + Ap.T @ Ap + np.diag(d_x + reg)
    K = K + np.diag((rel_reg + shift) * np.diag(K))
    want = np.linalg.solve(K, r - C.T @ w)
    sep = Separable(jnp.asarray(P[:n, :n]), jnp.asarray(C[:, :n]), jnp.asarray(np.diag(P)[n:]),
                    jnp.asarray(C[np.arange(k), n + np.arange(k)]), rel_reg=rel_reg)
    dx, Cdx = sep.factor(jnp.asarray(d_c), jnp.asarray(d_x), reg, jnp.asarray(Ap), shift)(jnp.asarray(r),
                                                                                           jnp.asarray(w))
    scale = np.abs(want).max()
    assert np.abs(np.asarray(dx) - want).max() <= 1e-8 * scale
    assert np.abs(np.asarray(Cdx) - C @ want).max() <= 1e-8 * np.abs(C @ want).max()
    # and the products agree with the dense structure's
    dense = Dense(jnp.asarray(P), jnp.asarray(C))
    x, z = jnp.asarray(rng.normal(size=n + k)), jnp.asarray(rng.normal(size=m))
    for a, b in [(sep.Px(x), dense.Px(x)), (sep.Cx(x), dense.Cx(x)), (sep.CTz(z), dense.CTz(z))]:
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-12)
    for a, b in zip(sep.dense(), (P, C)):
        np.testing.assert_array_equal(np.asarray(a), b)


def clarabel_x(P, q, A, b, C, l, u, lb, ub):
    return qpsolvers.solve_qp(P, q, C, u, A, b, lb, ub, solver="clarabel",
                              tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)


def test_solutions_match_the_dense_structure_and_clarabel():
    """64 problems of the posture family in the generic form, with the slacks and rows in a
    shuffled order (the structure puts them in its own and back): every one SOLVED through
    both structures, at the same iterates to round-off (the same method on the same Newton
    systems), and at Clarabel's optimum without violating anything; the multipliers, moved
    back to the shuffled order, make the dual residual vanish. (Not x against Clarabel's: a
    slack of cost ~0.02 whose row is slack may sit 1e-3 off its optimum within the stopping
    test's complementarity, at an objective 1e-10 off; both structures do the same.)"""
    rng = np.random.default_rng(3)
    P, q, A, b, C, l, u, lb, ub = posture_general(random_posture_qps(np.random.default_rng(4), 64))
    perm, rperm = rng.permutation(P.shape[-1]), rng.permutation(C.shape[1])
    P, q, A, C = P[:, perm][:, :, perm], q[:, perm], A[:, :, perm], C[:, rperm][:, :, perm]
    l, u, lb, ub = l[:, rperm], u[:, rperm], lb[:, perm], ub[:, perm]
    args = (P, q, A, b, C, l, u, lb, ub)
    assert len(separable_columns(P, A, C)[0]) == C.shape[1]
    auto = jax.tree_util.tree_map(np.asarray, qp.solve_qp(*map(jnp.asarray, args)))
    dense = jax.tree_util.tree_map(np.asarray, qp.solve_qp(*map(jnp.asarray, args), structure="dense"))
    assert np.all(auto.status == Status.SOLVED) and np.all(dense.status == Status.SOLVED)
    assert np.abs(auto.x - dense.x).max() <= 1e-8
    np.testing.assert_array_equal(auto.iterations, dense.iterations)
    for i in range(0, 64, 4):
        one = [a[i] for a in args]
        ref = clarabel_x(*one)
        f_ref = 0.5 * ref @ one[0] @ ref + one[1] @ ref
        assert abs(auto.objective[i] - f_ref) <= 1e-7 * max(abs(f_ref), 1e-3)
        Cx = C[i] @ auto.x[i]
        assert max(np.abs(A[i] @ auto.x[i] - b[i]).max(), np.maximum(Cx - u[i], 0).max(),
                   np.maximum(lb[i] - auto.x[i], 0).max(), np.maximum(auto.x[i] - ub[i], 0).max()) <= 1e-8
        r_d = P[i] @ auto.x[i] + q[i] + A[i].T @ auto.y[i] + C[i].T @ auto.z_c[i] + auto.z_x[i]
        assert np.abs(r_d).max() <= 1e-7 * max(1.0, np.abs(q[i]).max())


def test_unknown_structure_is_refused():
    P, q, A, b, C, l, u, lb, ub = posture_general(random_posture_qps(np.random.default_rng(0), 1))
    with pytest.raises(ValueError, match="structure"):
        qp.solve_qp(P, q, A, b, C, l, u, lb, ub, structure="sparse")
