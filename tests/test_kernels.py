"""The matrix-product kernel engine gives gpjax's dense matrices and gradients."""

from __future__ import annotations

import gpjax as gpx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax.kernels import MatmulDistances


def _pair(cls, lengthscale):
    dense = cls(lengthscale=lengthscale, variance=1.7, n_dims=5)
    return dense, cls(lengthscale=lengthscale, variance=1.7, n_dims=5, compute_engine=MatmulDistances())


@pytest.mark.parametrize("cls", [gpx.kernels.RBF, gpx.kernels.Matern52])
@pytest.mark.parametrize("lengthscale", [1.3, jnp.array([0.5, 1.0, 2.0, 3.0, 0.8])])
def test_matrices_equal_the_pairwise_engine(cls, lengthscale):
    x = jax.random.normal(jax.random.key(0), (40, 5))
    y = jax.random.normal(jax.random.key(1), (25, 5)) * 2.0
    dense, fast = _pair(cls, lengthscale)
    np.testing.assert_allclose(fast.cross_covariance(x, y), dense.cross_covariance(x, y), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(fast.gram(x).as_matrix(), dense.gram(x).as_matrix(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.diag(fast.gram(x).as_matrix()), 1.7, rtol=1e-6)


@pytest.mark.parametrize("cls", [gpx.kernels.RBF, gpx.kernels.Matern52])
def test_gradients_equal_the_pairwise_engine(cls):
    x = jax.random.normal(jax.random.key(2), (30, 5))

    def total(log_lengthscale, kernel_cls, engine):
        kernel = kernel_cls(lengthscale=jnp.exp(log_lengthscale), variance=1.0, n_dims=5,
                            **({"compute_engine": engine} if engine else {}))
        return jnp.sum(jnp.sin(kernel.gram(x).as_matrix())) + jnp.sum(kernel.cross_covariance(x[:7], x))

    ls = jnp.log(jnp.array([0.5, 1.0, 2.0, 3.0, 0.8]))
    fast = jax.grad(total)(ls, cls, MatmulDistances())
    dense = jax.grad(total)(ls, cls, None)
    assert bool(jnp.all(jnp.isfinite(fast)))
    np.testing.assert_allclose(fast, dense, rtol=2e-4, atol=2e-4)


def test_far_points_have_an_exact_unit_diagonal_and_no_coupling():
    # lgps_jax.gp parks unused inducing slots at norms ~1e4, where the expansion's rounding is large.
    far = 1e4 * (1.0 + jnp.arange(4.0))[:, None] * jnp.ones((1, 32))
    x = jnp.concatenate([jax.random.normal(jax.random.key(3), (3, 32)), far])
    kernel = gpx.kernels.RBF(lengthscale=6.0, variance=1.0, n_dims=32, compute_engine=MatmulDistances())
    gram = np.asarray(kernel.gram(x).as_matrix())
    np.testing.assert_array_equal(np.diag(gram), 1.0)
    np.testing.assert_array_equal(gram[3:, :3], 0.0)
    np.testing.assert_array_equal(gram[3:, 3:] - np.eye(4), 0.0)


def test_other_kernels_are_refused_by_name():
    kernel = gpx.kernels.Matern32(lengthscale=1.0, n_dims=2, compute_engine=MatmulDistances())
    with pytest.raises(TypeError, match="Matern32"):
        kernel.cross_covariance(jnp.zeros((2, 2)), jnp.ones((3, 2)))
