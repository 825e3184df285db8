"""Shared fixtures and random generators for the test-suite (float64 throughout)."""

from __future__ import annotations

import numpy as np
import pytest

import vfi_jax  # noqa: F401  (enables float64)


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def random_unit_quaternions(rng, n):
    """Uniform random unit quaternions (n, 4)."""
    r = rng.normal(size=(n, 4))
    return r / np.linalg.norm(r, axis=-1, keepdims=True)


def random_unit_vectors(rng, n):
    """Uniform random unit 3-vectors (n, 3)."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_poses(rng, n, scale=1.0):
    """Random unit dual quaternion poses (n, 8) and their (r, p)."""
    from vfi_jax import dq

    r = random_unit_quaternions(rng, n)
    p = scale * rng.normal(size=(n, 3))
    return np.asarray(dq.pose(r, p)), r, p
