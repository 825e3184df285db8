"""The batched QP solver (vfi_jax.qp) against reference solvers, plus its status contract.

Oracles: quadprog / DAQP / Clarabel through qpsolvers (``reference_posture`` keeps the best
feasible answer) and scipy's HiGHS for LPs. Tolerances are the issue's: float64 max
constraint violation ≤ 1e-8 and relative objective gap ≤ 1e-7.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

import vfi_jax  # noqa: F401  (float64)
from vfi_jax import qp
from vfi_jax.qp import Status
from vfi_jax.qp.backends import xla
from vfi_jax.qp.kkt import Dense, Problem
from vfi_jax.qp.problems import (
    posture_cost,
    posture_dense,
    posture_general,
    posture_violation,
    random_posture_qps,
    reference_posture,
    take,
)
from vfi_jax.qp.settings import IPMSettings

VIOL, GAP = 1e-8, 1e-7
F32_VIOL, F32_GAP = 2e-4, 2e-3  # float32, SOLVED lanes (docs/qp.md)


def jnp_args(p, dtype=jnp.float64):
    return {k: jnp.asarray(v, dtype) for k, v in p.items()}


def active_count(p, qd, s, tol=1e-7):
    rows = np.abs(p["W"] @ qd - s - p["w"]) < tol
    bounds = (np.abs(qd - p["qd_min"]) < tol) | (np.abs(qd - p["qd_max"]) < tol)
    return int(rows.sum() + bounds.sum())


@pytest.fixture(scope="module")
def family():
    """1,000 posture-like problems, their reference optima and our batched solution."""
    p = random_posture_qps(np.random.default_rng(11), 1000)
    refs = [reference_posture(take(p, i)) for i in range(1000)]
    r = qp.solve_posture_qp(**jnp_args(p))
    return p, refs, jax.tree_util.tree_map(np.asarray, r)


# ----------------------------------------------------------------------------------
# Accuracy against the reference solvers
# ----------------------------------------------------------------------------------


def test_posture_qps_match_reference(family):
    p, refs, r = family
    assert np.all(r.status == Status.SOLVED)
    viol = np.array([posture_violation(take(p, i), r.qd[i], r.s[i]) for i in range(1000)])
    cost = np.array([posture_cost(take(p, i), r.qd[i], r.s[i]) for i in range(1000)])
    f_ref = np.array([ref[2] for ref in refs])
    assert viol.max() <= VIOL
    assert np.max(np.abs(cost - f_ref) / np.abs(f_ref)) <= GAP
    np.testing.assert_allclose(r.objective, cost, rtol=1e-12, atol=1e-14)
    assert np.all(r.primal_residual <= VIOL)
    # the family exercises active sets of every size: from a handful to a degenerate vertex
    sizes = np.array([active_count(take(p, i), ref[0], ref[1]) for i, ref in enumerate(refs)])
    assert sizes.min() <= 10 and sizes.max() >= 60 and len(np.unique(sizes)) >= 30


def test_general_entry_point_on_posture_qps(family):
    """Through the separable structure (the slacks eliminated; the dense one on these problems:
    tests/test_qp_separable.py and test_qp_degenerate.py)."""
    p, refs, _ = family
    k = 200
    args = posture_general(take(p, slice(k)))
    r = jax.tree_util.tree_map(np.asarray, qp.solve_qp(*map(jnp.asarray, args)))
    assert np.all(r.status == Status.SOLVED)
    n = p["J"].shape[-1]
    for i in range(k):
        qd, s = r.x[i, :n], r.x[i, n:]
        assert posture_violation(take(p, i), qd, s) <= VIOL
        # this entry point's objective is ½xᵀPx + qᵀx = cost − ‖e‖², relative to which the gap
        # is measured (the constant ‖e‖² is unknown to it)
        e = p["e"][i]
        obj_ref = refs[i][2] - e @ e
        assert abs(r.objective[i] - obj_ref) <= GAP * abs(obj_ref)


def random_generic_qp(rng, n=8, m=6, p=2, rank=None, lp=False):
    """A feasible generic QP with mixed finite/infinite, one- and two-sided bounds."""
    x_feas = rng.normal(size=n)
    if lp:
        P = np.zeros((n, n))
    else:
        F = rng.normal(size=(rank or n, n))
        P = F.T @ F
    q = rng.normal(size=n)
    A = rng.normal(size=(p, n))
    b = A @ x_feas
    C = rng.normal(size=(m, n))
    Cx = C @ x_feas
    l = Cx - rng.uniform(0, 1, m)
    u = Cx + rng.uniform(0, 1, m)
    l[rng.uniform(size=m) < 0.3] = -np.inf
    u[rng.uniform(size=m) < 0.3] = np.inf
    lb = x_feas - rng.uniform(0.1, 2, n)
    ub = x_feas + rng.uniform(0.1, 2, n)
    if not lp:  # LPs keep every box bound so that they are bounded
        lb[rng.uniform(size=n) < 0.3] = -np.inf
        ub[rng.uniform(size=n) < 0.3] = np.inf
    return P, q, A, b, C, l, u, lb, ub


def generic_violation(P, q, A, b, C, l, u, lb, ub, x):
    Cx = C @ x
    return max(np.max(np.abs(A @ x - b), initial=0), np.max(np.maximum(Cx - u, 0)),
               np.max(np.maximum(l - Cx, 0)), np.max(np.maximum(x - ub, 0)),
               np.max(np.maximum(lb - x, 0)))


def test_generic_qps_match_reference():
    rng = np.random.default_rng(5)
    probs = [random_generic_qp(rng, rank=None if i % 2 else 4) for i in range(120)]
    r = jax.tree_util.tree_map(
        np.asarray, qp.solve_qp(*[jnp.asarray(np.stack(a)) for a in zip(*probs)])
    )
    assert np.all(r.status == Status.SOLVED)
    for i, (P, q, A, b, C, l, u, lb, ub) in enumerate(probs):
        G = np.concatenate([C[np.isfinite(u)], -C[np.isfinite(l)]])
        h = np.concatenate([u[np.isfinite(u)], -l[np.isfinite(l)]])
        x_ref = qpsolvers.solve_qp(P, q, G, h, A, b, lb, ub, solver="clarabel",
                                   tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        f_ref = 0.5 * x_ref @ P @ x_ref + q @ x_ref
        x = r.x[i]
        assert generic_violation(P, q, A, b, C, l, u, lb, ub, x) <= VIOL
        assert abs(r.objective[i] - f_ref) <= GAP * max(abs(f_ref), 1e-3) + 1e-9
        assert r.primal_residual[i] <= VIOL


def test_lps_match_highs():
    rng = np.random.default_rng(6)
    probs = [random_generic_qp(rng, lp=True) for _ in range(60)]
    r = jax.tree_util.tree_map(
        np.asarray, qp.solve_qp(*[jnp.asarray(np.stack(a)) for a in zip(*probs)])
    )
    assert np.all(r.status == Status.SOLVED)
    for i, (P, q, A, b, C, l, u, lb, ub) in enumerate(probs):
        fu, fl = np.isfinite(u), np.isfinite(l)
        ref = linprog(q, A_ub=np.concatenate([C[fu], -C[fl]]), b_ub=np.concatenate([u[fu], -l[fl]]),
                      A_eq=A, b_eq=b, bounds=list(zip(lb, ub)), method="highs")
        assert ref.status == 0
        assert generic_violation(P, q, A, b, C, l, u, lb, ub, r.x[i]) <= VIOL
        assert abs(r.objective[i] - ref.fun) <= GAP * max(abs(ref.fun), 1e-3) + 1e-9


# ----------------------------------------------------------------------------------
# The status contract
# ----------------------------------------------------------------------------------


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), e_scale=st.floats(-4, 3), w_scale=st.floats(-3, 1))
def test_zero_feasible_posture_qps_are_always_solved(seed, e_scale, w_scale):
    rng = np.random.default_rng(seed)
    p = random_posture_qps(rng, 16)
    p["e"] = p["e"] * 10.0**e_scale
    p["w"] = p["w"] * 10.0**w_scale
    p["s_max"] = p["s_max"] * 10.0**w_scale
    r = qp.solve_posture_qp(**jnp_args(p))
    assert np.all(np.asarray(r.status) == Status.SOLVED)
    for i in range(16):
        assert posture_violation(take(p, i), np.asarray(r.qd[i]), np.asarray(r.s[i])) <= VIOL


def test_a_non_finite_newton_step_is_retried_with_a_diagonal_shift():
    """Found by hypothesis: in this batch of 16 (seed 2480, e ×10) lane 10's Newton matrix
    lost positive definiteness at iteration 15 (the batched Cholesky rounds differently
    from the single one) and the lane ended NUMERICAL_ERROR, though alone it converges.
    The solver now repeats such a step with a relative diagonal shift (docs/qp.md). The
    case is a rounding path: the batch on one device, as it was found. Split over two
    devices (8 lanes each, another compiled program) the lane rounds otherwise again and
    ends NUMERICAL_ERROR after 50 iterations (dual residual 5.7e-7; docs/qp.md, "Devices")."""
    rng = np.random.default_rng(2480)
    p = random_posture_qps(rng, 16)
    p["e"] = p["e"] * 10.0
    r = qp.solve_posture_qp(**jnp_args(p), devices=1)
    assert np.all(np.asarray(r.status) == Status.SOLVED)
    single = qp.solve_posture_qp(**jnp_args(take(p, 10)))
    assert abs(float(r.objective[10]) - float(single.objective)) <= 1e-7 * max(1.0, abs(float(single.objective)))
    assert posture_violation(take(p, 10), np.asarray(r.qd[10]), np.asarray(r.s[10])) <= VIOL


@functools.partial(jax.tree_util.register_dataclass, data_fields=["P", "C"],
                   meta_fields=["method", "rel_reg", "threshold"])
@dataclasses.dataclass(frozen=True)
class _FailingUntilShifted(Dense):
    """A dense Newton matrix whose solves return NaN while the dynamic shift is below
    ``threshold`` (a stand-in for a Cholesky that breaks down)."""

    threshold: float = 0.0

    def factor(self, d_c, d_x, reg, Ap, shift=0.0):
        solve = super().factor(d_c, d_x, reg, Ap, shift)

        def broken(r, w):
            dx, Cdx = solve(r, w)
            bad = jnp.where(shift >= self.threshold, 0.0, jnp.nan)
            return dx + bad, Cdx + bad

        return broken


def _small_box_qp(dtype):
    """A 6-variable QP with 4 two-sided rows for the retry tests: P, C (NumPy), the
    remaining ``Problem`` fields (q, A, b, lo, hi) in ``dtype``, and the generator after
    its draws."""
    rng = np.random.default_rng(8)
    n, m = 6, 4
    M = rng.normal(size=(n, n))
    P, q, C = M @ M.T + np.eye(n), rng.normal(size=n), rng.normal(size=(m, n))
    lo, hi = np.r_[np.full(m, -1.0), np.full(n, -np.inf)], np.r_[np.full(m, 1.0), np.full(n, np.inf)]
    return P, C, [jnp.asarray(a, dtype) for a in (q, np.zeros((0, n)), np.zeros(0), lo, hi)], rng


def _ipm(kkt, q, A, b, lo, hi, x0, tol, max_iter, obj0):
    """The XLA backend on one problem: (x, y, z_u, z_l, iterations, status)."""
    r = xla.solve(kkt, Problem(q, A, b, lo, hi, x0, obj0), IPMSettings(tol=tol, max_iter=max_iter))
    return r.x, r.y, r.z_u, r.z_l, r.iterations, r.status


@pytest.mark.parametrize("dtype, threshold, status, retries", [
    (jnp.float64, 1e-14, Status.SOLVED, 2),  # shifts 2.2e-15, then 2.2e-13 ≥ 1e-14
    (jnp.float64, 1e-7, Status.NUMERICAL_ERROR, 4),  # the next shift, 2.2e-7, is past √ε
    (jnp.float32, 1e-30, Status.NUMERICAL_ERROR, 0),  # float32 gives up at once
])
def test_non_finite_steps_are_retried_with_growing_shifts_up_to_sqrt_eps(dtype, threshold, status, retries):
    P, C, args, _ = _small_box_qp(dtype)
    n = P.shape[0]
    clean = _ipm(Dense(jnp.asarray(P, dtype), jnp.asarray(C, dtype)), *args,
                 jnp.zeros(n, dtype), 1e-9 if dtype == jnp.float64 else 1e-4, 50, 0.0)
    kkt = _FailingUntilShifted(jnp.asarray(P, dtype), jnp.asarray(C, dtype), threshold=threshold)
    x, _, _, _, it, st = _ipm(kkt, *args, jnp.zeros(n, dtype), 1e-9 if dtype == jnp.float64 else 1e-4, 50, 0.0)
    assert int(st) == status and bool(jnp.all(jnp.isfinite(x)))
    if status == Status.SOLVED:  # each finite step lowers the shift again, so failures recur
        assert int(clean[5]) == Status.SOLVED and int(it) >= int(clean[4]) + retries
        np.testing.assert_allclose(x, clean[0], atol=1e-8)
    else:
        assert int(it) == retries + 1  # the failures, each one iteration


def test_retries_that_run_out_of_iterations_return_the_iterate_before_the_first_failure():
    """The shifted retries are speculative. On gap_crossing seed 0 they turned placement
    QPs that stopped one step short of convergence (NUMERICAL_ERROR, an iterate the
    posture generator uses) into MAX_ITER runs with worse iterates: all six first calls
    failed TAU_MIN and the plan ended DEAD_END at its start. So a lane whose retries end
    at the cap returns the iterate before its first non-finite step, with
    NUMERICAL_ERROR. Here the stub's first step fails and the retries would need more
    iterations than the cap allows: the result is the starting point."""
    P, C, args, rng = _small_box_qp(jnp.float64)
    n = P.shape[0]
    x0 = jnp.asarray(rng.normal(size=n) * 0.1)
    clean = _ipm(Dense(jnp.asarray(P), jnp.asarray(C)), *args, x0, 1e-9, 50, 0.0)
    assert int(clean[5]) == Status.SOLVED
    kkt = _FailingUntilShifted(jnp.asarray(P), jnp.asarray(C), threshold=1e-14)
    cap = int(clean[4]) + 1  # the retries need clean + 2 or more (the test above)
    x, _, _, _, it, st = _ipm(kkt, *args, x0, 1e-9, cap, 0.0)
    assert int(st) == Status.NUMERICAL_ERROR and int(it) == cap
    np.testing.assert_array_equal(np.asarray(x), np.asarray(x0))  # the warm start: before the first failure
    x, _, _, _, it, st = _ipm(kkt, *args, x0, 1e-9, 50, 0.0)  # with room, the retries' solution
    assert int(st) == Status.SOLVED
    np.testing.assert_allclose(x, clean[0], atol=1e-8)


def test_padded_rows_change_nothing():
    p = random_posture_qps(np.random.default_rng(3), 8)
    pad = 16
    padded = dict(p)
    padded["W"] = np.concatenate([p["W"], np.zeros((8, pad, 25))], axis=1)
    padded["w"] = np.concatenate([p["w"], np.full((8, pad), 1e6)], axis=1)
    padded["s_max"] = np.concatenate([p["s_max"], np.zeros((8, pad))], axis=1)
    r0 = qp.solve_posture_qp(**jnp_args(p))
    r1 = qp.solve_posture_qp(**jnp_args(padded))
    assert np.all(np.asarray(r1.status) == Status.SOLVED)
    np.testing.assert_allclose(r1.qd, r0.qd, atol=1e-7)
    np.testing.assert_allclose(r1.objective, r0.objective, rtol=1e-8)
    np.testing.assert_array_equal(np.asarray(r1.s[:, -pad:]), 0.0)


def test_drift_qp_without_rows_matches_closed_form():
    """Eq. (19): no inequality rows, infinite bounds; the KKT system gives the answer."""
    rng = np.random.default_rng(4)
    J, e = rng.normal(size=(6, 25)), rng.normal(size=6)
    lam = 0.1
    r = rng.normal(size=4)
    a = np.zeros((1, 25))
    a[0, :4] = r / np.linalg.norm(r)
    res = qp.solve_posture_qp(J, e, lam, 1.0, np.zeros((0, 25)), np.zeros(0), np.zeros(0),
                              np.full(25, -np.inf), np.full(25, np.inf), a, np.zeros(1))
    H = J.T @ J + lam**2 * np.eye(25)
    K = np.block([[H, a.T], [a, np.zeros((1, 1))]])
    x = np.linalg.solve(K, np.concatenate([-J.T @ e, [0.0]]))[:25]
    assert int(res.status) == Status.SOLVED
    np.testing.assert_allclose(res.qd, x, atol=1e-9)


def test_primal_infeasible_is_detected():
    n = 3
    eye = np.eye(n)
    # x0 ≤ −1 and x0 ≥ 1 through C; an equality outside the box; a contradictory LP
    C = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    probs = [
        (eye, np.ones(n), np.zeros((0, n)), np.zeros(0), C, np.full(2, -np.inf),
         np.array([-1.0, -1.0]), np.full(n, -np.inf), np.full(n, np.inf)),
        (eye, np.ones(n), np.ones((1, n)), np.array([10.0]), np.zeros((2, n)), np.full(2, -1.0),
         np.full(2, 1.0), -np.ones(n), np.ones(n)),
        (0 * eye, np.ones(n), np.zeros((0, n)), np.zeros(0), C, np.full(2, -np.inf),
         np.array([-1.0, -1.0]), -5 * np.ones(n), 5 * np.ones(n)),
    ]
    for args in probs:
        r = qp.solve_qp(*args)
        assert int(r.status) == Status.PRIMAL_INFEASIBLE, args
        assert np.all(np.isfinite(np.asarray(r.x)))
    # a lower bound above its upper bound is reported at once
    r = qp.solve_qp(eye, np.ones(n), np.zeros((0, n)), np.zeros(0), np.zeros((0, n)),
                    np.zeros(0), np.zeros(0), np.array([0.0, 2.0, 0.0]), np.ones(n))
    assert int(r.status) == Status.PRIMAL_INFEASIBLE and int(r.iterations) == 0
    # posture QP with two contradictory hard rows: a·q̇ ≤ −1 and −a·q̇ ≤ −1
    p = take(random_posture_qps(np.random.default_rng(8), 1), 0)
    p["W"][-1] = -p["W"][-2]
    p["w"][-2:] = -1.0
    p["s_max"][-2:] = 0.0
    r = qp.solve_posture_qp(**jnp_args(p))
    assert int(r.status) == Status.PRIMAL_INFEASIBLE
    assert np.all(np.isfinite(np.asarray(r.qd)))


def test_unbounded_is_detected():
    n = 2
    none = (np.zeros((0, n)), np.zeros(0), np.zeros((0, n)), np.zeros(0), np.zeros(0))
    # LP min −x0 on x ≥ 0; QP min −x0 + x1² with x0 free and x1 bounded
    lp = qp.solve_qp(np.zeros((n, n)), np.array([-1.0, 0.0]), *none, np.zeros(n), np.full(n, np.inf))
    P = np.diag([0.0, 2.0])
    qpr = qp.solve_qp(P, np.array([-1.0, 0.0]), *none, np.array([-np.inf, -1.0]), np.array([np.inf, 1.0]))
    for r in (lp, qpr):
        assert int(r.status) == Status.DUAL_INFEASIBLE
        assert np.all(np.isfinite(np.asarray(r.x)))


@pytest.mark.parametrize("field,value", [("J", np.nan), ("W", np.inf), ("w", np.nan),
                                         ("qd_min", np.inf), ("qd_max", -np.inf), ("e", -np.inf)])
def test_non_finite_input_gives_a_status_and_finite_output(field, value):
    p = random_posture_qps(np.random.default_rng(9), 4)
    p[field] = p[field].copy()
    p[field][1].flat[0] = value
    r = qp.solve_posture_qp(**jnp_args(p))
    status = np.asarray(r.status)
    assert status[1] == Status.NON_FINITE_INPUT
    assert np.all(status[[0, 2, 3]] == Status.SOLVED)  # the other lanes are unaffected
    for leaf in jax.tree_util.tree_leaves(r):
        assert np.all(np.isfinite(np.asarray(leaf)))
    np.testing.assert_array_equal(np.asarray(r.qd[1]), 0.0)


def test_non_finite_general_input():
    n = 3
    good = (np.eye(n), np.ones(n), np.zeros((0, n)), np.zeros(0), np.eye(n), -np.ones(n),
            np.ones(n), np.full(n, -np.inf), np.full(n, np.inf))
    bad_P = (np.full((n, n), np.nan),) + good[1:]
    bad_l = good[:5] + (np.array([np.inf, 0, 0]),) + good[6:]
    for args in (bad_P, bad_l):
        r = qp.solve_qp(*args)
        assert int(r.status) == Status.NON_FINITE_INPUT
        assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree_util.tree_leaves(r))
    assert int(qp.solve_qp(*good).status) == Status.SOLVED


def test_iteration_limit_is_reported():
    """MAX_ITER at the cap; with the restart after a second run of as many."""
    p = random_posture_qps(np.random.default_rng(10), 4)
    r = qp.solve_posture_qp(**jnp_args(p), max_iter=3)
    assert np.all(np.asarray(r.status) == Status.MAX_ITER)
    assert np.all(np.asarray(r.iterations) == 3)
    r = qp.solve_posture_qp(**jnp_args(p), max_iter=3, restart=True)
    assert np.all(np.asarray(r.status) == Status.MAX_ITER)
    assert np.all(np.asarray(r.iterations) == 6)


@pytest.mark.slow  # ~33 s (slow tier: CI's 20 minutes)
def test_restart_solves_problems_the_cap_stopped_and_leaves_the_others_alone():
    """The 11 benchmark problems (of 65,536; scripts/bench_qp.py's draw, saved in
    tests/data/qp_slow_tail.npz) that end MAX_ITER at 50 iterations on the Intel VM,
    batched with 29 that solve. How many of the 11 a first run stops at the cap depends on
    the machine's floating point (on an AMD EPYC VM 9 of them; they sit on a knife's edge,
    docs/qp.md, "The slow tail"), so the test takes the stopped lanes as it finds them:
    restarted warm with the robust steps, every one that has a strictly feasible point is
    SOLVED, to the reference's objective (the four without one — interior margins 0, 0, 0,
    8e-7, scripts/qp_tail.py — may stay stopped: Intel leaves three, AMD four); lanes solved
    by the first run are the same bit for bit, their iterations too."""
    hard = dict(np.load("tests/data/qp_slow_tail.npz"))
    no_interior = np.isin(hard.pop("index"), [12678, 21924, 25702, 37680])
    easy = random_posture_qps(np.random.default_rng(21), 29)
    p = {k: np.concatenate([hard[k], easy[k]]) for k in easy}
    off = qp.solve_posture_qp(**jnp_args(p))
    on = qp.solve_posture_qp(**jnp_args(p), restart=True)
    st_off, st_on = np.asarray(off.status), np.asarray(on.status)
    # stopped by the cap: MAX_ITER, or NUMERICAL_ERROR where shifted retries ran into it
    # (such a lane returns its iterate from before the retries)
    stopped = np.flatnonzero((st_off != Status.SOLVED) & (np.asarray(off.iterations) >= 50))
    assert np.all(st_off[11:] == Status.SOLVED) and np.all(stopped < 11) and len(stopped) >= 5
    solved = stopped[st_on[stopped] == Status.SOLVED]
    assert set(stopped[~no_interior[stopped]]) <= set(solved)
    its = np.asarray(on.iterations)[stopped]
    assert np.all((its > 50) & (its <= 100))
    for i in solved:
        one = take(p, i)
        qd, s = np.asarray(on.qd[i]), np.asarray(on.s[i])
        f_ref = reference_posture(one)[2]
        assert posture_violation(one, qd, s) <= VIOL
        assert abs(posture_cost(one, qd, s) - f_ref) <= GAP * abs(f_ref)
    first = np.setdiff1d(np.arange(len(st_off)), stopped)
    for name in ("qd", "s", "status", "iterations", "objective"):
        np.testing.assert_array_equal(np.asarray(getattr(on, name))[first], np.asarray(getattr(off, name))[first])


# ----------------------------------------------------------------------------------
# Batching, warm start, dtypes, backends
# ----------------------------------------------------------------------------------


def test_vmap_equals_loop_of_single_solves():
    p = random_posture_qps(np.random.default_rng(12), 12)
    batched = qp.solve_posture_qp(**jnp_args(p))
    vmapped = jax.vmap(lambda a: qp.solve_posture_qp(**a))(jnp_args(p))
    for i in range(12):
        single = qp.solve_posture_qp(**jnp_args(take(p, i)))
        assert int(single.status) == int(batched.status[i]) == Status.SOLVED
        np.testing.assert_allclose(batched.qd[i], single.qd, atol=1e-10)
        np.testing.assert_allclose(batched.s[i], single.s, atol=1e-10)
        assert int(batched.iterations[i]) == int(single.iterations)
    for a, b in zip(jax.tree_util.tree_leaves(vmapped), jax.tree_util.tree_leaves(batched)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-10)


@pytest.mark.slow  # ~45 s in CI; CPU posture solves all run in chunks of 16, and the compaction test chunks too
def test_leading_batch_axes_and_chunking():
    p = random_posture_qps(np.random.default_rng(13), 40)
    grid = {k: v.reshape((5, 8) + v.shape[1:]) for k, v in p.items()}
    r_grid = qp.solve_posture_qp(**jnp_args(grid), chunk=16)  # 40 = 2 chunks + a remainder
    r_flat = qp.solve_posture_qp(**jnp_args(p), chunk=None)
    assert r_grid.qd.shape == (5, 8, 25) and r_grid.status.shape == (5, 8)
    np.testing.assert_allclose(np.asarray(r_grid.qd).reshape(40, 25), r_flat.qd, atol=1e-10)


@pytest.mark.slow  # ~50 s of batched solves (slow tier: CI's 20 minutes)
def test_compaction_gives_the_same_results():
    """Compacting the unfinished lanes (compact=True, vfi_jax.batching) changes which
    lanes share a batch, not what each lane computes: the same statuses and iterations,
    solutions to round-off — on posture QPs (warm and cold), on the dense path, and on an
    infeasible lane among solvable ones. In chunks of 16 (the CPU default; the batch of
    test_batched_cholesky_in_while_loop_does_not_hang is compacted unchunked)."""
    chunk = 16
    p = random_posture_qps(np.random.default_rng(17), 192)  # 12 chunks, no remainder: one program to compile
    p["w"][3] = -1e3  # lane 3: W q̇ ≤ −1000 + s with s ≤ s_max: primal infeasible
    p["s_max"][3] = 1.0
    args = jnp_args(p)
    on = qp.solve_posture_qp(**args, chunk=chunk)
    off = qp.solve_posture_qp(**args, chunk=chunk, compact=False)
    its = np.asarray(off.iterations)
    assert its.max() >= np.median(its) + 8  # the lanes spread out, so compaction has work to do
    assert int(on.status[3]) == Status.PRIMAL_INFEASIBLE
    np.testing.assert_array_equal(on.status, off.status)
    np.testing.assert_array_equal(on.iterations, off.iterations)
    np.testing.assert_allclose(on.qd, off.qd, atol=1e-12)
    np.testing.assert_allclose(on.objective, off.objective, rtol=1e-12)
    x0 = jnp.concatenate([on.qd, on.s], axis=-1)
    warm_on = qp.solve_posture_qp(**args, x0=x0, chunk=chunk)
    warm_off = qp.solve_posture_qp(**args, x0=x0, chunk=chunk, compact=False)
    np.testing.assert_array_equal(warm_on.iterations, warm_off.iterations)
    np.testing.assert_allclose(warm_on.qd, warm_off.qd, atol=1e-12)
    dense = [jnp.asarray(a) for a in posture_general(take(p, slice(32)))]
    d_on, d_off = qp.solve_qp(*dense, chunk=chunk), qp.solve_qp(*dense, chunk=chunk, compact=False)
    np.testing.assert_array_equal(d_on.iterations, d_off.iterations)
    np.testing.assert_allclose(d_on.x, d_off.x, atol=1e-12)


@pytest.mark.slow  # ~20 s each (slow tier: CI's 20 minutes)
def test_warm_start_gives_the_same_solution(family):
    p, refs, r = family
    k = 64
    sub = {key: v[:k] for key, v in p.items()}
    # from the exact solution, and from the solution of a perturbed ("previous step") problem
    prev = dict(sub)
    rng = np.random.default_rng(14)
    prev["J"] = sub["J"] * (1 + 0.01 * rng.normal(size=sub["J"].shape))
    prev["e"] = sub["e"] * (1 + 0.01 * rng.normal(size=sub["e"].shape))
    r_prev = qp.solve_posture_qp(**jnp_args(prev))
    for x0 in (np.concatenate([r.qd[:k], r.s[:k]], 1),
               np.concatenate([np.asarray(r_prev.qd), np.asarray(r_prev.s)], 1)):
        w = qp.solve_posture_qp(**jnp_args(sub), x0=jnp.asarray(x0))
        assert np.all(np.asarray(w.status) == Status.SOLVED)
        for i in range(k):
            assert posture_violation(take(sub, i), np.asarray(w.qd[i]), np.asarray(w.s[i])) <= VIOL
            f = posture_cost(take(sub, i), np.asarray(w.qd[i]), np.asarray(w.s[i]))
            assert abs(f - refs[i][2]) <= GAP * abs(refs[i][2])
    # a non-finite warm start is an input error, not a NaN
    bad = jnp.asarray(np.concatenate([r.qd[:k], r.s[:k]], 1)).at[0, 0].set(jnp.nan)
    w = qp.solve_posture_qp(**jnp_args(sub), x0=bad)
    assert int(w.status[0]) == Status.NON_FINITE_INPUT and int(w.status[1]) == Status.SOLVED


@pytest.mark.slow  # ~20 s each (slow tier: CI's 20 minutes)
def test_float32_to_stated_tolerance(family):
    p, refs, _ = family
    k = 300
    sub = {key: v[:k] for key, v in p.items()}
    r = qp.solve_posture_qp(**jnp_args(sub, jnp.float32))
    assert r.qd.dtype == jnp.float32
    status = np.asarray(r.status)
    assert np.all(np.isin(status, [Status.SOLVED, Status.NUMERICAL_ERROR]))
    assert np.mean(status == Status.SOLVED) >= 0.85
    assert np.all(np.isfinite(np.asarray(r.qd))) and np.all(np.isfinite(np.asarray(r.s)))
    for i in np.flatnonzero(status == Status.SOLVED):
        qd, s = np.asarray(r.qd[i], np.float64), np.asarray(r.s[i], np.float64)
        assert posture_violation(take(sub, i), qd, s) <= F32_VIOL
        assert abs(posture_cost(take(sub, i), qd, s) - refs[i][2]) <= F32_GAP * abs(refs[i][2])


def _dot_precisions(jaxpr):
    """The precision of every dot_general in a (closed) jaxpr, sub-jaxprs included."""
    jaxpr = getattr(jaxpr, "jaxpr", jaxpr)
    found = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "dot_general":
            found.append(eqn.params["precision"])
        for v in eqn.params.values():
            for sub in v if isinstance(v, (list, tuple)) else (v,):
                if hasattr(sub, "eqns") or hasattr(getattr(sub, "jaxpr", None), "eqns"):
                    found += _dot_precisions(sub)
    return found


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_every_product_runs_at_full_precision(dtype):
    """The solver's matmuls ask for HIGHEST precision even under a caller's lower default:
    on GPUs JAX's float32 default is TF32, which on an H100 left 10.6 % of float32 lanes
    SOLVED instead of 87.7 % (docs/qp.md). Checked on the traced program, since the CPU
    ignores the setting."""
    p = random_posture_qps(np.random.default_rng(3), 4)
    P, q, G, h, A, b, lb, ub, _ = posture_dense(take(p, 0))
    general = [jnp.asarray(a, dtype) for a in (P, q, A, b, G, np.full_like(h, -np.inf), h, lb, ub)]
    for solve, args in ((lambda a: qp.solve_posture_qp(**a), jnp_args(p, dtype)), (lambda a: qp.solve_qp(*a), general)):
        with jax.default_matmul_precision("bfloat16"):
            prec = _dot_precisions(jax.make_jaxpr(solve)(args))
        assert len(prec) >= 5
        highest = (jax.lax.Precision.HIGHEST, jax.lax.Precision.HIGHEST)
        assert all(pr == highest for pr in prec), set(map(str, prec))


def test_jaxopt_osqp_backend():
    """BoxOSQP (ADMM, default tol 1e-3) is a baseline: it reports its own status, and what
    it calls solved is feasible and near-optimal to its tolerance."""
    p = random_posture_qps(np.random.default_rng(15), 8)
    r = qp.solve_posture_qp(**jnp_args(p), backend="jaxopt_osqp")
    status = np.asarray(r.status)
    assert np.all(np.isin(status, [Status.SOLVED, Status.MAX_ITER])) and np.any(status == 0)
    assert all(np.all(np.isfinite(np.asarray(v))) for v in jax.tree_util.tree_leaves(r))
    for i in np.flatnonzero(status == Status.SOLVED):
        ref = reference_posture(take(p, i))
        qd, s = np.asarray(r.qd[i]), np.asarray(r.s[i])
        assert posture_violation(take(p, i), qd, s) <= 1e-2
        assert abs(posture_cost(take(p, i), qd, s) - ref[2]) <= 0.1 * abs(ref[2]) + 1e-3
    with pytest.raises(ValueError, match="unknown QP backend"):
        qp.solve_posture_qp(**jnp_args(p), backend="nope")


@pytest.mark.slow  # 2 min on a 2-core AMD VM, the unrolled factorisation's compile (its own tests run in CI)
def test_unrolled_cholesky_gives_the_same_solutions():
    """linalg="columns" (vfi_jax.qp.cholesky, no LAPACK calls) takes the same iterations to
    the same optima as LAPACK, on posture QPs and on the dense path."""
    p = random_posture_qps(np.random.default_rng(16), 16)
    ref = qp.solve_posture_qp(**jnp_args(p), linalg="lapack")
    r = qp.solve_posture_qp(**jnp_args(p), linalg="columns")
    assert np.all(np.asarray(r.status) == Status.SOLVED)
    np.testing.assert_allclose(r.objective, ref.objective, rtol=1e-9)
    assert np.max(np.abs(np.asarray(r.iterations) - np.asarray(ref.iterations))) <= 1
    dense = qp.solve_qp(*(jnp.asarray(a[0]) for a in posture_general(take(p, slice(1)))), linalg="columns")
    assert int(dense.status) == Status.SOLVED  # objective = cost − ‖e‖² (see above)
    np.testing.assert_allclose(float(dense.objective) + p["e"][0] @ p["e"][0], float(ref.objective[0]), rtol=1e-8)
    with pytest.raises(ValueError, match="unknown linalg 'qr'"):
        qp.solve_posture_qp(**jnp_args(p), linalg="qr")


@pytest.mark.slow  # ~27 s; tests/test_stack.py keeps a quick guard against the hang in the fast tier
@pytest.mark.timeout(180)
def test_batched_cholesky_in_while_loop_does_not_hang():
    """jax_stack.md: batched LAPACK Cholesky inside a while_loop deadlocked on 2 cores with
    jaxlib 0.10.x at B ≥ 512; one vmapped batch of 1,024 (no chunking) must finish."""
    p = random_posture_qps(np.random.default_rng(16), 1024)
    r = qp.solve_posture_qp(**jnp_args(p), chunk=None)
    assert np.mean(np.asarray(r.status) == Status.SOLVED) >= 0.99


def test_result_is_a_pytree_and_status_values():
    assert [s.value for s in Status] == [0, 1, 2, 3, 4, 5]
    p = take(random_posture_qps(np.random.default_rng(17), 1), 0)
    r = qp.solve_posture_qp(**jnp_args(p))
    leaves, tree = jax.tree_util.tree_flatten(r)
    assert len(leaves) == 7
    assert isinstance(jax.tree_util.tree_unflatten(tree, leaves), qp.PostureQPResult)
    assert r.status.dtype == jnp.int32
    assert posture_dense(p)[0].shape[0] == 25 + int(np.sum(p["s_max"] > 0))


def test_the_backend_registry_names_every_backend_once():
    """``Backend`` (for type checkers) spells out the registry's names; a backend added to one
    and not the other fails here. Every registered module has the one entry ``solve``, and an
    unknown name is refused with the list of names."""
    import typing

    from vfi_jax.qp import backends

    assert typing.get_args(backends.Backend) == backends.NAMES
    for name in backends.NAMES:  # importing is cheap: the CUDA library is built on a first solve
        assert callable(backends.get(name).solve), name
    with pytest.raises(ValueError, match="unknown QP backend 'osqp'; use 'ipm', 'pallas', 'cuda' or 'jaxopt_osqp'"):
        backends.get("osqp")
