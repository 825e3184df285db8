"""Cholesky factorisation and solves of one small SPD matrix, in three forms that trace to
very different programs (the QP solver's Newton systems, ``vfi_jax.qp``; vmap for batches).

``"lapack"``
    ``jnp.linalg.cholesky`` and two triangular solves: LAPACK on the CPU, cuSOLVER / cuBLAS
    batched calls on a GPU. Cheap to compile.
``"columns"``
    a left-looking Cholesky unrolled over the n columns, each column a length-n vector
    operation (≈ n²/2 vector ops), and substitutions likewise: elementwise code that XLA
    fuses, no library calls.
``"scalar"``
    fully unrolled over the matrix entries (≈ n³/6 multiply-adds on scalars; under vmap each
    is one operation on the batch), so a GPU runs each problem's factorisation in one thread
    (no library calls, no per-column kernels). Compiles slowly (n = 25 on the 2-core CPU:
    ≈ 25 s for a factorisation and solve alone, ≈ 110 s inside the QP solver); meant for
    n ≲ 32.

Which is fastest depends on the device and batch size; ``docs/qp.md`` has the measurements
behind ``vfi_jax.qp``'s default. All three return the same ``solve`` up to round-off.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import jax
import jax.numpy as jnp
from jax.scipy.linalg import cho_solve

Method = Literal["lapack", "columns", "scalar"]
METHODS = ("lapack", "columns", "scalar")


def factor(K: jax.Array, method: Method = "lapack") -> Callable[[jax.Array], jax.Array]:
    """Factor K = L Lᵀ (n, n), symmetric positive definite; return ``solve(r) = K⁻¹ r``
    for r (n,). A K that is not numerically positive definite gives non-finite solutions
    (the caller tests for them), never an exception."""
    if method == "lapack":
        L = jnp.linalg.cholesky(K)
        return lambda r: cho_solve((L, True), r)
    if method == "columns":
        return _columns(K)
    if method == "scalar":
        return _scalar(K)
    raise ValueError(f"unknown Cholesky method {method!r}; use one of {', '.join(METHODS)}")


def _columns(K):
    n = K.shape[-1]
    below = [jnp.arange(n) >= j for j in range(n)]
    cols = []  # cols[j] = L[:, j], zero above the diagonal
    for j in range(n):
        c = K[:, j]
        for k in range(j):
            c = c - cols[k][j] * cols[k]
        cols.append(jnp.where(below[j], c, 0) / jnp.sqrt(c[j]))
    L = jnp.stack(cols, axis=1)
    diag = jnp.diagonal(L)

    def solve(r):
        y = r  # forward: L y = r, eliminating one column at a time
        ys = []
        for k in range(n):
            yk = y[k] / diag[k]
            ys.append(yk)
            y = y - yk * cols[k]
        x = jnp.stack(ys)  # backward: Lᵀ x = y, row k of Lᵀ is column k of L
        xs = [None] * n
        for k in reversed(range(n)):
            xs[k] = x[k] / diag[k]
            x = x - xs[k] * L[k]
        return jnp.stack(xs)

    return solve


def _scalar(K):
    n = K.shape[-1]
    L = [[None] * n for _ in range(n)]  # L[i][j], i ≥ j
    inv = [None] * n  # 1 / L[j][j]
    for j in range(n):
        s = K[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        L[j][j] = jnp.sqrt(s)
        inv[j] = 1 / L[j][j]
        for i in range(j + 1, n):
            t = K[i, j]
            for k in range(j):
                t = t - L[i][k] * L[j][k]
            L[i][j] = t * inv[j]

    def solve(r):
        y = [None] * n
        for i in range(n):
            t = r[i]
            for k in range(i):
                t = t - L[i][k] * y[k]
            y[i] = t * inv[i]
        x = [None] * n
        for i in reversed(range(n)):
            t = y[i]
            for k in range(i + 1, n):
                t = t - L[k][i] * x[k]
            x[i] = t * inv[i]
        return jnp.stack(x)

    return solve
