"""The Cholesky methods of vfi_jax.qp.cholesky against NumPy's LAPACK solve."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vfi_jax.qp import cholesky


def spd(rng, batch, n, cond_decades):
    """Random SPD matrices with eigenvalues spread over ``cond_decades`` decades."""
    Q, _ = np.linalg.qr(rng.normal(size=(batch, n, n)))
    lam = 10.0 ** rng.uniform(-cond_decades / 2, cond_decades / 2, size=(batch, n))
    return (Q * lam[:, None, :]) @ Q.transpose(0, 2, 1)


@pytest.mark.parametrize("method, n", [("lapack", 25), ("columns", 25), ("scalar", 7)])
def test_solve_matches_numpy(method, n):
    rng = np.random.default_rng(3)
    K, r = spd(rng, 32, n, 6), rng.normal(size=(32, n))
    x = jax.jit(jax.vmap(lambda K, r: cholesky.factor(K, method)(r)))(jnp.asarray(K), jnp.asarray(r))
    ref = np.linalg.solve(K, r[..., None])[..., 0]
    # backward-stable Cholesky: error ≲ cond · ε relative (cond 1e6 here)
    assert np.max(np.abs(np.asarray(x) - ref) / np.abs(ref).max(axis=1, keepdims=True)) < 1e-8


@pytest.mark.parametrize("method", cholesky.METHODS)
def test_the_methods_agree_to_round_off(method):
    rng = np.random.default_rng(4)
    K, r = spd(rng, 8, 6, 3), rng.normal(size=(8, 6))
    solve = jax.vmap(lambda K, r: cholesky.factor(K, method)(r))
    x, ref = solve(jnp.asarray(K), jnp.asarray(r)), jax.vmap(lambda K, r: cholesky.factor(K)(r))(K, r)
    np.testing.assert_allclose(x, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("method", cholesky.METHODS)
def test_an_indefinite_matrix_gives_non_finite_output_not_an_exception(method):
    K = np.diag([1.0, -2.0, 3.0, 4.0])
    x = jax.jit(lambda K: cholesky.factor(K, method)(jnp.ones(4)))(jnp.asarray(K))
    assert not np.all(np.isfinite(np.asarray(x)))


def test_unknown_method_is_named():
    with pytest.raises(ValueError, match="unknown Cholesky method 'qr'"):
        cholesky.factor(jnp.eye(3), "qr")
