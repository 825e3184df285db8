"""The CUDA kernel of the posture QP (vfi_jax.qp.backends.cuda, ``backend="cuda"``).

The kernel needs a CUDA GPU and nvcc; without them its GPU tests are skipped (with the
reason) and only the backend's limits and its error for a missing compiler are checked.
Oracles: the stored reference optima of the benchmark family (``tests/data/qp_reference.json``,
quadprog / DAQP / Clarabel on its first 300 problems; the GPU machine has no qpsolvers),
and the XLA interior-point path, whose steps the kernel takes one for one (a port of the Pallas
kernel, which tests/test_qp_kernel.py checks likewise).
"""

from __future__ import annotations

import json
from pathlib import Path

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
from vfi_jax.qp.backends import cuda as qp_cuda
from vfi_jax.qp.problems import posture_cost, posture_violation, random_posture_qps, take

VIOL, GAP = 1e-8, 1e-7
F32_VIOL, F32_GAP = 2e-4, 2e-3
SEED, DRAW = 20261214, 65536  # scripts/bench_qp.py's problems: the first K of one draw of DRAW
K = 1024
REFS = Path(__file__).resolve().parent / "data" / "qp_reference.json"

_ok, _why = qp_cuda.available()
gpu = pytest.mark.skipif(not _ok, reason=_why)


@pytest.fixture(scope="module")
def family():
    """The first K benchmark problems — lane 0 made primal infeasible (two contradictory
    hard rows), lane 1 given a NaN — the reference optima of lanes 2 … 299, and the
    kernel's and the XLA path's solutions (one batch each)."""
    full = random_posture_qps(np.random.default_rng(SEED), DRAW)
    p = {k: np.array(v[:K]) for k, v in full.items()}
    del full
    spoil_lanes_0_and_1(p)
    f_ref = np.asarray(json.loads(REFS.read_text()), np.float64)
    cuda = qp.solve_posture_qp(**jnp_args(p), backend="cuda")
    xla = qp.solve_posture_qp(**jnp_args(p))
    return p, f_ref, *(jax.tree_util.tree_map(np.asarray, r) for r in (cuda, xla))


@gpu
def test_cuda_matches_the_reference_optima(family):
    p, f_ref, r, _ = family
    lanes = np.arange(2, min(K, len(f_ref)))
    assert np.all(r.status[lanes] == Status.SOLVED)
    viol = np.array([posture_violation(take(p, i), r.qd[i], r.s[i]) for i in lanes])
    cost = np.array([posture_cost(take(p, i), r.qd[i], r.s[i]) for i in lanes])
    assert viol.max() <= VIOL
    assert np.max(np.abs(cost - f_ref[lanes]) / np.abs(f_ref[lanes])) <= GAP
    np.testing.assert_allclose(r.objective[lanes], cost, rtol=1e-12, atol=1e-14)
    solved = np.flatnonzero(r.status == Status.SOLVED)
    assert np.all(r.primal_residual[solved] <= VIOL)


@gpu
def test_cuda_takes_the_xla_paths_steps(family):
    """The same method: the same status everywhere and the same iterations on all but
    round-off's share of lanes (a lane whose last step lands on the tolerance)."""
    _, _, r, ref = family
    check_same_steps(r, ref)


@gpu
def test_statuses_of_the_kernel(family):
    """Contradictory hard rows and non-finite input: each its status, every output finite,
    zeros for the bad input."""
    _, _, r, _ = family
    check_spoiled_lanes(r)


@gpu
def test_warm_start_single_solves_and_the_cap(family):
    p, f_ref, r, _ = family
    check_warm_start_single_solves_and_the_cap(p, r, lambda i: f_ref[i], "cuda")


@gpu
def test_leading_batch_axes(family):
    """Batch axes (4, 8) are the flat batch of 32, lane for lane."""
    p, _, r, _ = family
    sub = {key: v[:32].reshape((4, 8) + v.shape[1:]) for key, v in p.items()}
    out = qp.solve_posture_qp(**jnp_args(sub), backend="cuda")
    np.testing.assert_array_equal(np.asarray(out.status).reshape(-1), r.status[:32])
    np.testing.assert_array_equal(np.asarray(out.iterations).reshape(-1), r.iterations[:32])
    np.testing.assert_allclose(np.asarray(out.qd).reshape(32, -1), r.qd[:32], rtol=0, atol=1e-12)


@gpu
def test_float32_to_stated_tolerance(family):
    """float32: every SOLVED lane feasible to 2e-4; the objective within 2e-3 of the optimum
    on all but 2 % of the SOLVED lanes with a reference (as tests/test_qp_kernel.py)."""
    p, f_ref, _, _ = family
    r = qp.solve_posture_qp(**jnp_args(p, jnp.float32), backend="cuda")
    assert r.qd.dtype == jnp.float32
    status = np.asarray(r.status)
    assert status[0] == Status.PRIMAL_INFEASIBLE and status[1] == Status.NON_FINITE_INPUT
    assert np.all(np.isin(status[2:], [Status.SOLVED, Status.NUMERICAL_ERROR, Status.MAX_ITER]))
    assert np.mean(status[2:] == Status.SOLVED) >= 0.85
    assert np.all(np.isfinite(np.asarray(r.qd)))
    gaps = []
    for i in 2 + np.flatnonzero(status[2:] == Status.SOLVED):
        qd, s = np.asarray(r.qd[i], np.float64), np.asarray(r.s[i], np.float64)
        assert posture_violation(take(p, i), qd, s) <= F32_VIOL
        if i < len(f_ref):
            gaps.append(abs(posture_cost(take(p, i), qd, s) - f_ref[i]) / abs(f_ref[i]))
    assert np.mean(np.array(gaps) <= F32_GAP) >= 0.98


@gpu
def test_the_posture_generator_on_the_cuda_backend_reaches_the_xla_paths_stances():
    """Inside the posture generator (vmapped calls, compacted loops, warm starts, the drift
    QP with its single row): the wall scene's calls of tests/test_posture.py end with the same
    statuses and stances, and about the same number of QP solves, on either backend."""
    from vfi_jax import posture as pm
    from vfi_jax import scenes
    from vfi_jax.config.robot import load_robot

    def run(backend):
        problem, q0, stance = scenes.wall_scene(load_robot(), pm.PostureParams(qp_backend=backend))
        calls = [(f, scenes.FLOOR) for f in range(6)] + [(0, scenes.WALL), (3, scenes.FAR)]
        st = jax.tree.map(lambda a: jnp.stack([a] * len(calls)), stance)
        res = pm.expand(problem, jnp.tile(q0, (len(calls), 1)), st, jnp.array([c[0] for c in calls]),
                        jnp.array([c[1] for c in calls]))
        return jax.tree.map(np.asarray, res)

    cuda, xla = run("cuda"), run("ipm")
    np.testing.assert_array_equal(cuda.status, xla.status)
    assert (xla.status == pm.PostureStatus.SUCCESS).sum() >= 6  # the floor and wall calls succeed
    np.testing.assert_allclose(cuda.stance.feet, xla.stance.feet, atol=1e-4)
    np.testing.assert_array_equal(cuda.stance.in_contact, xla.stance.in_contact)
    np.testing.assert_allclose(cuda.qp_solves, xla.qp_solves, rtol=0.05)


def test_a_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("CUDA_HOME", raising=False)
    monkeypatch.delenv("CUDA_PATH", raising=False)
    with pytest.raises(RuntimeError, match="nvcc"):
        qp_cuda.nvcc()
    assert not qp_cuda.available()[0]


def test_a_problem_too_large_for_shared_memory_is_a_clear_error():
    # measured on an H200: 143 rows (flat_ground) ran; 1,293 (chimney_walking) failed at launch
    # with "invalid argument" when the kernel asked for its 262 KiB of shared memory
    assert qp_cuda.build_config(25, 143, 1) == (25, 5, 1)
    assert qp_cuda.max_rows() < 1293
    qp_cuda.build_config(25, qp_cuda.max_rows(), 1)
    for m in (qp_cuda.max_rows() + 1, 1293):
        with pytest.raises(ValueError, match="shared memory.*backend 'ipm'"):
            qp_cuda.build_config(25, m, 1)


@pytest.mark.skipif(qp_cuda.has_gpu(), reason="a GPU is present")
def test_no_gpu_is_a_clear_error():
    p = jnp_args(take(random_posture_qps(np.random.default_rng(25), 1), 0))
    with pytest.raises(RuntimeError, match="GPU"):
        qp.solve_posture_qp(**p, backend="cuda")
