"""Guards for the pinned JAX stack (``shared/reference/jax_stack.md``).

jax/jaxlib 0.10.2 can deadlock on a 2-core machine when batched LAPACK custom calls
(Cholesky, ``potrf``) run concurrently on the intra-op thread pool. The check runs in a
subprocess with a timeout so that a hang fails this test instead of stalling CI.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import jax
import pytest

import vfi_jax

PROGRAM = textwrap.dedent(
    """
    import jax, jax.numpy as jnp
    import vfi_jax  # float64 on
    B, n = 1024, 25
    key = jax.random.PRNGKey(0)
    A = jax.random.normal(key, (B, n, n))
    M = A @ jnp.swapaxes(A, -1, -2) + n * jnp.eye(n)

    @jax.jit
    def run(M):
        def body(state):
            i, x = state
            L = jnp.linalg.cholesky(M + i * jnp.eye(n))          # batched potrf
            y = jax.scipy.linalg.cho_solve((L, True), x[..., None])[..., 0]
            return i + 1, y / jnp.linalg.norm(y, axis=-1, keepdims=True)
        return jax.lax.while_loop(lambda s: s[0] < 20, body, (0, jnp.ones((B, n))))

    for dtype in (jnp.float32, jnp.float64):
        i, x = run(M.astype(dtype))
        x.block_until_ready()
        assert int(i) == 20 and bool(jnp.all(jnp.isfinite(x))), dtype
    print("ok")
    """
)


def test_batched_cholesky_in_while_loop_does_not_hang():
    try:
        proc = subprocess.run(
            [sys.executable, "-c", PROGRAM], capture_output=True, text=True, timeout=180
        )
    except subprocess.TimeoutExpired:
        pytest.fail(
            "batched Cholesky (B=1024) inside while_loop did not finish in 180 s: the JAX "
            f"stack ({jax.__version__}) deadlocks on this machine; see docs/installation.md"
        )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip().endswith("ok")


def test_package_enables_float64():
    import jax.numpy as jnp

    assert vfi_jax is not None
    assert jnp.zeros(1).dtype == jnp.float64
