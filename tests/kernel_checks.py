"""Checks shared by the tests of the two single-kernel backends of the posture QP,
``"pallas"`` (tests/test_qp_kernel.py) and ``"cuda"`` (tests/test_qp_cuda.py): both run
``vfi_jax.qp.ipm.IPM``'s method in one kernel per problem, so both must take the XLA path's
steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from vfi_jax.qp import Status

GAP = 1e-7  # relative objective gap to the reference optimum (the issue's)


def jnp_args(p, dtype=jnp.float64):
    return {k: jnp.asarray(v, dtype) for k, v in p.items()}


def spoil_lanes_0_and_1(p):
    """Lane 0 made primal infeasible (a·q̇ ≤ −1 and −a·q̇ ≤ −1, both hard), lane 1 given a
    NaN; ``p`` (a dict of batched NumPy arrays) is changed in place."""
    p["W"][0, -1] = -p["W"][0, -2]
    p["w"][0, -2:] = -1.0
    p["s_max"][0, -2:] = 0.0
    p["J"][1, 0, 0] = np.nan


def check_same_steps(r, ref):
    """The same method: the same status everywhere and the same iterations on all but
    round-off's share of lanes (a lane whose last step lands on the tolerance)."""
    np.testing.assert_array_equal(r.status, ref.status)
    assert np.mean(r.iterations == ref.iterations) >= 0.99
    assert np.max(np.abs(r.iterations - ref.iterations)) <= 1
    solved = ref.status == Status.SOLVED  # (an infeasible lane's last iterate is no optimum)
    np.testing.assert_allclose(r.objective[solved], ref.objective[solved], rtol=1e-8)


def check_spoiled_lanes(r):
    """Lanes 0 and 1 of ``spoil_lanes_0_and_1``: each its status, every output finite,
    zeros for the bad input."""
    assert int(r.status[0]) == Status.PRIMAL_INFEASIBLE
    assert int(r.status[1]) == Status.NON_FINITE_INPUT
    for leaf in jax.tree_util.tree_leaves(r):
        assert np.all(np.isfinite(leaf))
    np.testing.assert_array_equal(r.qd[1], 0.0)


def check_warm_start_single_solves_and_the_cap(p, r, f_ref, backend):
    """Lanes 2–7 of the batch ``p`` (NumPy) solved by ``backend``, whose batch result is
    ``r``: warm-started from ``r`` they reach the reference optima ``f_ref`` (lane → f*);
    solved one at a time they take the batch's iterations and q̇; capped at 3 iterations
    they stop ``MAX_ITER`` there."""
    from vfi_jax import qp
    from vfi_jax.qp.problems import posture_cost, take

    sub = {key: v[2:8] for key, v in p.items()}
    x0 = jnp.asarray(np.concatenate([r.qd[2:8], r.s[2:8]], 1))
    warm = qp.solve_posture_qp(**jnp_args(sub), x0=x0, backend=backend)
    assert np.all(np.asarray(warm.status) == Status.SOLVED)
    for i in range(6):
        f = posture_cost(take(sub, i), np.asarray(warm.qd[i]), np.asarray(warm.s[i]))
        assert abs(f - f_ref(i + 2)) <= GAP * abs(f_ref(i + 2))
        single = qp.solve_posture_qp(**jnp_args(take(sub, i)), backend=backend)
        assert int(single.iterations) == int(r.iterations[i + 2])
        np.testing.assert_allclose(single.qd, r.qd[i + 2], atol=1e-10)
    capped = qp.solve_posture_qp(**jnp_args(sub), backend=backend, max_iter=3)
    assert np.all(np.asarray(capped.status) == Status.MAX_ITER)
    assert np.all(np.asarray(capped.iterations) == 3)
