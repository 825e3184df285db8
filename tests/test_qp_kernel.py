"""The fused Pallas kernel of the posture QP (vfi_jax.qp.backends.pallas, ``backend="pallas"``).

On the CPU the kernel runs in Pallas's interpret mode, the same program a GPU compiles
through Triton; that the kernel lowers to Triton at all is checked by lowering it for CUDA
here. Oracles: the reference solvers through qpsolvers (``reference_posture``), and the
XLA interior-point path, whose steps the kernel takes one for one.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vfi_jax  # noqa: F401  (float64)
from kernel_checks import (
    check_same_steps,
    check_spoiled_lanes,
    check_warm_start_single_solves_and_the_cap,
    jnp_args,
    spoil_lanes_0_and_1,
)
from vfi_jax import qp
from vfi_jax.qp import Status
from vfi_jax.qp.backends import pallas as qp_kernel
from vfi_jax.qp.problems import posture_cost, posture_violation, random_posture_qps, reference_posture, take

VIOL, GAP = 1e-8, 1e-7
F32_VIOL, F32_GAP = 2e-4, 2e-3
K = 96


@pytest.fixture(scope="module")
def family():
    """96 posture-like problems — lane 0 made primal infeasible (two contradictory hard
    rows), lane 1 given a NaN — their reference optima (lanes ≥ 2), and the kernel's and the
    XLA path's solutions (one batch each: every compile is paid once)."""
    p = random_posture_qps(np.random.default_rng(21), K)
    spoil_lanes_0_and_1(p)
    refs = [None, None] + [reference_posture(take(p, i)) for i in range(2, K)]
    fused = qp.solve_posture_qp(**jnp_args(p), backend="pallas")
    xla = qp.solve_posture_qp(**jnp_args(p))
    return p, refs, *(jax.tree_util.tree_map(np.asarray, r) for r in (fused, xla))


def check_against_references(p, refs, r):
    lanes = range(2, K)
    assert np.all(r.status[2:] == Status.SOLVED)
    viol = np.array([posture_violation(take(p, i), r.qd[i], r.s[i]) for i in lanes])
    cost = np.array([posture_cost(take(p, i), r.qd[i], r.s[i]) for i in lanes])
    f_ref = np.array([refs[i][2] for i in lanes])
    assert viol.max() <= VIOL
    assert np.max(np.abs(cost - f_ref) / np.abs(f_ref)) <= GAP
    np.testing.assert_allclose(r.objective[2:], cost, rtol=1e-12, atol=1e-14)
    assert np.all(r.primal_residual[2:] <= VIOL)


def test_kernel_matches_the_reference_solvers(family):
    p, refs, r, _ = family
    check_against_references(p, refs, r)


def test_kernel_takes_the_xla_paths_steps(family):
    _, _, r, ref = family
    check_same_steps(r, ref)


@pytest.fixture
def fresh_traces(monkeypatch):
    """The kernel reads its settings (interpret) when a call is traced, and
    ``solve_posture_qp`` keeps its traces: a test that changes them starts and ends
    without any."""
    jax.clear_caches()
    yield monkeypatch
    monkeypatch.undo()
    jax.clear_caches()


def test_statuses_of_the_kernel(family):
    """Contradictory hard rows and non-finite input: each its status, every output finite,
    zeros for the bad input."""
    _, _, r, _ = family
    check_spoiled_lanes(r)


@pytest.mark.slow  # 50 s on the 2-core VM (three more interpret-mode compiles)
def test_warm_start_single_solves_and_the_cap(family):
    p, refs, r, _ = family
    check_warm_start_single_solves_and_the_cap(p, r, lambda i: refs[i][2], "pallas")


@pytest.mark.slow  # 22 s on the 2-core VM
def test_float32_to_stated_tolerance(family):
    """float32: every SOLVED lane feasible to 2e-4; the objective within 2e-3 of the optimum
    on all but 2 % of them. (Of 200 problems drawn with seed 21, one — optimum 2.8e-9
    against a cost of 1.1e-4 at q̇ = 0 — stops SOLVED 26 % above it, where the XLA path ends
    NUMERICAL_ERROR; docs/qp.md. These 96 have none.)"""
    p, refs, _, _ = family
    r = qp.solve_posture_qp(**jnp_args(p, jnp.float32), backend="pallas")
    assert r.qd.dtype == jnp.float32
    status = np.asarray(r.status)
    assert status[0] == Status.PRIMAL_INFEASIBLE and status[1] == Status.NON_FINITE_INPUT
    assert np.all(np.isin(status[2:], [Status.SOLVED, Status.NUMERICAL_ERROR]))
    assert np.mean(status[2:] == Status.SOLVED) >= 0.85
    assert np.all(np.isfinite(np.asarray(r.qd)))
    gaps = []
    for i in 2 + np.flatnonzero(status[2:] == Status.SOLVED):
        qd, s = np.asarray(r.qd[i], np.float64), np.asarray(r.s[i], np.float64)
        assert posture_violation(take(p, i), qd, s) <= F32_VIOL
        gaps.append(abs(posture_cost(take(p, i), qd, s) - refs[i][2]) / abs(refs[i][2]))
    assert np.mean(np.array(gaps) <= F32_GAP) >= 0.98


def test_kernel_lowers_to_triton(fresh_traces):
    """The program a GPU would compile: lowered for CUDA here (no GPU needed), every
    operation of the kernel must have a Triton lowering."""
    solve = qp_kernel.solve
    fresh_traces.setattr(qp_kernel, "solve", lambda *a, **kw: solve(*a, **kw, interpret=False))
    args = jnp_args(random_posture_qps(np.random.default_rng(23), 4))
    fn = jax.jit(lambda a: qp.solve_posture_qp(**a, backend="pallas", chunk=None, devices=1))
    text = fn.trace(args).lower(lowering_platforms=("cuda",)).as_text()
    assert "__gpu$xla.gpu.triton" in text


@pytest.mark.parametrize("backend", ["pallas", "cuda"])
def test_single_kernel_backends_are_for_the_posture_qp_only(backend):
    """Both one-kernel backends (this one and ``"cuda"``, tests/test_qp_cuda.py) solve the
    posture QP's structure only, without restart: anything else is a clear error, on any
    machine (the check comes before any kernel is built)."""
    n = 3
    args = (np.eye(n), np.ones(n), np.zeros((0, n)), np.zeros(0), np.eye(n), -np.ones(n),
            np.ones(n), np.full(n, -np.inf), np.full(n, np.inf))
    with pytest.raises(ValueError, match=backend):
        qp.solve_qp(*args, backend=backend)
    p = jnp_args(take(random_posture_qps(np.random.default_rng(24), 1), 0))
    with pytest.raises(ValueError, match="restart"):
        qp.solve_posture_qp(**p, backend=backend, restart=True)
