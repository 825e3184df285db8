"""Guards for the pinned JAX stack (``shared/reference/jax_stack.md``).

jax/jaxlib 0.10.2 can deadlock on a 2-core machine when batched LAPACK custom calls
(Cholesky, ``potrf``) run concurrently on the intra-op thread pool. The check runs in a
subprocess with a timeout so that a hang fails this test instead of stalling CI. Measured
here: the program below hangs (timeout) under jax/jaxlib 0.10.2 and finishes in ~5 s
under 0.9.2.
"""

from __future__ import annotations

import os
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
    A = jax.random.normal(jax.random.PRNGKey(0), (B, n, n))
    M1 = A @ jnp.swapaxes(A, -1, -2) + n * jnp.eye(n)
    M2 = M1 + 2.0 * jnp.eye(n)

    @jax.jit
    def run(M1, M2):
        # two independent batched Choleskys per iteration: XLA may run the two potrf
        # custom calls at once, which is what deadlocks jaxlib 0.10.2 on 2 cores
        def body(state):
            i, x, y = state
            L1 = jnp.linalg.cholesky(M1 + i * jnp.eye(n, dtype=M1.dtype))
            L2 = jnp.linalg.cholesky(M2 + i * jnp.eye(n, dtype=M2.dtype))
            x = jax.scipy.linalg.cho_solve((L1, True), x[..., None])[..., 0]
            y = jax.scipy.linalg.cho_solve((L2, True), y[..., None])[..., 0]
            nx = jnp.linalg.norm(x, axis=-1, keepdims=True)
            ny = jnp.linalg.norm(y, axis=-1, keepdims=True)
            return i + 1, x / nx, y / ny
        ones = jnp.ones(M1.shape[:2], M1.dtype)
        return jax.lax.while_loop(lambda s: s[0] < 20, body, (0, ones, ones))

    for dtype in (jnp.float32, jnp.float64):
        i, x, y = run(M1.astype(dtype), M2.astype(dtype))
        y.block_until_ready()
        assert int(i) == 20 and bool(jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(y))), dtype
    if SPLIT:  # the same loop on each of two CPU devices at once (vfi_jax.devices.spread)
        from vfi_jax import devices
        assert jax.local_device_count() == 2
        split = jax.jit(lambda M1, M2: devices.spread(lambda a, b: run(a, b)[1:], (M1, M2), (True, True)))
        x, y = split(M1, M2)
        assert len(y.sharding.device_set) == 2 and bool(jnp.all(jnp.isfinite(y)))
    print("ok")
    """
)


@pytest.mark.parametrize("split", [False, True], ids=["one-device", "split-over-two-devices"])
def test_batched_cholesky_in_while_loop_does_not_hang(split):
    """jax_stack.md: under 0.10.2 the hang also came with any batched Cholesky once the
    batch was sharded over two CPU devices, which vfi_jax now does by default."""
    env = dict(os.environ, VFI_JAX_CPU_DEVICES="2")
    try:
        proc = subprocess.run(
            [sys.executable, "-c", f"SPLIT = {split}\n" + PROGRAM], capture_output=True, text=True,
            timeout=180, env=env,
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
