"""vfi_jax.batching.while_loop: the compacting loop gives, lane by lane, what lax.while_loop
gives under vmap, whatever the spread of iteration counts, batch size or nesting."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vfi_jax  # noqa: F401  (float64)
from vfi_jax import batching


def collatz(ops, c):
    """Operands (scale (), offset (k,)); carry (n, steps, acc (k,)): a Collatz walk from n,
    whose length spreads widely from lane to lane, accumulating a vector along the way."""
    scale, offset = ops
    n, steps, acc = c
    n = jnp.where(n % 2 == 0, n // 2, 3 * n + 1)
    return n, steps + 1, acc * scale + offset * n


def running(ops, c):
    return c[0] != 1


def start(n, k=3):
    return jnp.asarray(n), jnp.asarray(0), jnp.zeros(k)


def plain(ops, c):
    return jax.lax.while_loop(lambda c: running(ops, c), lambda c: collatz(ops, c), c)


def compacting(ops, c, **kw):
    return batching.while_loop(running, collatz, ops, c, **kw)


def assert_same(a, b):
    """Integers exactly; floats to round-off (XLA may fuse a sub-batch's arithmetic
    differently from the whole batch's: 3e-17 in the float lanes of B = 1,000)."""
    for u, v in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        u, v = np.asarray(u), np.asarray(v)
        if np.issubdtype(u.dtype, np.floating):
            np.testing.assert_allclose(u, v, rtol=1e-13, atol=1e-13)
        else:
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize("B", [1, 2, 7, 64, 1000])
def test_vmapped_equals_plain_vmap_and_single_runs(B):
    rng = np.random.default_rng(B)
    n = jnp.asarray(rng.integers(1, 5000, size=B))
    ops = (jnp.float64(0.5), jnp.asarray(rng.normal(size=(B, 3))))
    axes = ((None, 0), (0, None, None))
    init = start(n)
    got = jax.jit(jax.vmap(compacting, in_axes=axes))(ops, init)
    want = jax.jit(jax.vmap(plain, in_axes=axes))(ops, init)
    assert_same(got, want)
    steps = np.asarray(got[1])
    assert steps.max() > 3 * max(1, np.median(steps)) or B < 64  # the lanes do spread out
    for i in rng.choice(B, size=min(B, 3), replace=False):
        one = plain((ops[0], ops[1][i]), start(n[i]))
        assert_same(jax.tree_util.tree_map(lambda a: a[i], got), one)  # noqa: B023 (called at once)


def test_unbatched_call_is_the_plain_loop():
    ops = (jnp.float64(0.25), jnp.arange(3.0))
    assert_same(jax.jit(compacting)(ops, start(27)), plain(ops, start(27)))


def test_nested_vmap_and_finished_lanes_and_levels():
    rng = np.random.default_rng(1)
    n = jnp.asarray(rng.integers(1, 3000, size=(4, 50)))
    n = n.at[0, :10].set(1)  # lanes that are done before the first iteration
    ops = (jnp.float64(0.9), jnp.ones(3))
    f = lambda n: compacting(ops, start(n), ratio=4, levels=3)  # noqa: E731
    g = lambda n: plain(ops, start(n))  # noqa: E731
    assert_same(jax.jit(jax.vmap(jax.vmap(f)))(n), jax.jit(jax.vmap(jax.vmap(g)))(n))


def test_sizes_and_one_loop_per_level():
    assert batching.sizes(65536) == [65536, 8192, 1024, 128]
    assert batching.sizes(16) == [16, 2]
    assert batching.sizes(1) == [1]
    assert batching.sizes(100, ratio=4, levels=10, min_size=5) == [100, 25, 7]
    ops = (jnp.float64(0.5), jnp.ones(3))
    jaxpr = jax.make_jaxpr(jax.vmap(lambda n: compacting(ops, start(n))))(jnp.arange(1, 1025))
    assert str(jaxpr).count("while[") == len(batching.sizes(1024)) == 4
