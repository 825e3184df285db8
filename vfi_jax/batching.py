"""A ``while_loop`` whose vmapped batches shrink as their lanes finish.

Under ``jax.vmap`` a ``lax.while_loop`` runs until its slowest lane is done and computes
the body for every lane at every iteration (finished lanes are held by a select). When
the lanes' iteration counts spread out — an interior-point solve takes 16 iterations on
average but a batch of 8,192 takes 50 — most of that work is thrown away.
:func:`while_loop` is a per-lane loop with a batching rule that avoids it: the batch of
B lanes runs while more than B/R of them are unfinished; those are then gathered into a
batch of B/R lanes, which runs while more than B/R² are unfinished, and so on (at most
``levels`` sizes, none below ``min_size``); the last size runs until every lane is done,
and each level's lanes are scattered back into the one above. Each lane takes exactly the
iterations of its own loop, so results are those of ``lax.while_loop`` under vmap; what
changes is the work: about Σ_k B/R^k × (iterations while level k is running) instead of
B × the slowest lane's iterations. Each level is one more copy of the body in the
compiled program; a batch too small for a second level (≤ R lanes with the defaults)
runs the plain vmapped loop.

Used by the QP solver (``vfi_jax.qp``) for its interior-point iterations and by the
posture generator (``vfi_jax.posture.expand``) for its calls; measurements in docs/qp.md
("Compaction") and docs/posture.md.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


def while_loop(
    cond_fun: Callable[[Any, Any], jax.Array],
    body_fun: Callable[[Any, Any], Any],
    operands: Any,
    init: Any,
    *,
    ratio: int = 8,
    levels: int = 4,
    min_size: int = 2,
) -> Any:
    """``lax.while_loop(lambda c: cond_fun(operands, c), lambda c: body_fun(operands, c), init)``
    for one lane; vmapped, the compacting loop of the module docstring.

    operands: a pytree of arrays the loop reads (its batched leaves are gathered with the
    lanes, its unbatched ones shared); everything the functions depend on must come
    through ``operands`` or ``init`` (no closure over traced values). cond_fun must be
    pure: it is evaluated again to choose the lanes to gather.
    """

    def plain(operands, init):
        return jax.lax.while_loop(lambda c: cond_fun(operands, c), lambda c: body_fun(operands, c), init)

    loop = jax.custom_batching.custom_vmap(plain)

    @loop.def_vmap
    def rule(size, in_batched, operands, init):
        op_batched, init_batched = in_batched
        schedule = sizes(size, ratio, levels, min_size)
        if len(schedule) == 1:  # nothing to compact: the plain loop, vmapped
            axes = jax.tree_util.tree_map(lambda b: 0 if b else None, (op_batched, init_batched))
            out = jax.vmap(plain, in_axes=axes)(operands, init)
            return out, jax.tree_util.tree_map(lambda _: True, out)
        init = jax.tree_util.tree_map(
            lambda a, b: a if b else jnp.broadcast_to(a, (size,) + jnp.shape(a)), init, init_batched
        )
        axes = jax.tree_util.tree_map(lambda b: 0 if b else None, op_batched)
        cond = jax.vmap(cond_fun, in_axes=(axes, 0))
        body = jax.vmap(body_fun, in_axes=(axes, 0))
        out = _compacted(cond, body, operands, op_batched, init, jnp.ones(size, bool), schedule)
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return loop(operands, init)


def sizes(size: int, ratio: int = 8, levels: int = 4, min_size: int = 2) -> list[int]:
    """Batch sizes of the compaction: size, ⌈size/R⌉, ⌈size/R²⌉, … — at most ``levels``,
    none below ``min_size``."""
    out = [size]
    while len(out) < levels and -(-out[-1] // ratio) >= min_size:
        out.append(-(-out[-1] // ratio))
    return out


def _compacted(cond, body, operands, op_batched, carry, real, sizes):
    """Run the batch (leading axis sizes[0]) while more than sizes[1] lanes are active,
    then the active ones gathered into sizes[1] lanes, recursively; the last size runs
    until no lane is active. cond/body: vmapped; real (sizes[0],) marks the lanes that are
    not padding (padding never runs)."""
    nxt = sizes[1] if len(sizes) > 1 else 0

    def active(c):
        return cond(operands, c) & real

    def step(c):  # inactive lanes are held
        run, new = active(c), body(operands, c)
        hold = lambda u, v: jnp.where(run.reshape(run.shape + (1,) * (u.ndim - 1)), u, v)  # noqa: E731
        return jax.tree_util.tree_map(hold, new, c)

    carry = jax.lax.while_loop(lambda c: jnp.sum(active(c)) > nxt, step, carry)
    if nxt == 0:
        return carry
    act = active(carry)
    idx = jnp.nonzero(act, size=nxt, fill_value=0)[0]
    sub_real = jnp.arange(nxt) < jnp.sum(act)  # the rest pad the batch (copies of lane 0)
    sub_ops = jax.tree_util.tree_map(lambda a, b: a[idx] if b else a, operands, op_batched)
    sub = jax.tree_util.tree_map(lambda a: a[idx], carry)
    sub = _compacted(cond, body, sub_ops, op_batched, sub, sub_real, sizes[1:])
    put = jnp.where(sub_real, idx, sizes[0])  # padding lanes are dropped
    return jax.tree_util.tree_map(lambda a, s: a.at[put].set(s, mode="drop"), carry, sub)
