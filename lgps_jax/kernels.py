"""Stationary kernel matrices through matrix products: a gpjax compute engine.

gpjax's ``DenseKernelComputation`` evaluates ``k(x, y)`` pair by pair (a double ``vmap``), so the
ELBO's gradient carries an ``(N, M, D)`` difference tensor. For the isotropic or ARD RBF and
Matern-5/2 kernels the same matrix is a function of the scaled squared distances
``|x|^2 + |y|^2 - 2 x y^T``: one matrix product. On the Cornell sweep's largest fit (583 labels,
128 inducing points, 32 latent dimensions) that takes an ELBO gradient from 17.1 ms to 3.8 ms and
a 100-step fit from 1.65 s to 0.42 s on the 2-core CPU (``python -m experiments.bench_gp_engine``,
``experiments/results/gp_engine.json``), with the same matrices to float32 rounding
(``tests/test_kernels.py``).
"""

from __future__ import annotations

import gpjax as gpx
import jax
import jax.numpy as jnp
from gpjax.kernels.computations.base import AbstractKernelComputation
from gpjax.parameters import val


def _profile(kernel, d2: jax.Array) -> jax.Array:
    """The kernel as a function of scaled squared distances ``d2`` (any shape)."""
    variance = val(kernel.variance)
    if isinstance(kernel, gpx.kernels.RBF):
        return variance * jnp.exp(-0.5 * d2)
    if isinstance(kernel, gpx.kernels.Matern52):
        # sqrt has an infinite derivative at 0; the floor keeps gradients finite on the diagonal.
        r5 = jnp.sqrt(5.0 * d2 + 1e-12)
        return variance * (1.0 + r5 + jnp.square(r5) / 3.0) * jnp.exp(-r5)
    raise TypeError(f"MatmulDistances supports gpjax RBF and Matern52 kernels, got {type(kernel).__name__}")


def _scaled_sq_distances(kernel, x: jax.Array, y: jax.Array) -> jax.Array:
    lengthscale = val(kernel.lengthscale)
    x, y = x / lengthscale, y / lengthscale
    # Full float32 products: the expansion cancels large terms, and the TF32 products that GPUs use
    # for float32 by default (10-bit mantissa) turned the far-parked slots' distances into noise
    # (NaN scores with few labels on an H100; CPUs compute the same in float32 either way).
    xy = jnp.matmul(x, y.T, precision=jax.lax.Precision.HIGHEST)
    d2 = jnp.sum(jnp.square(x), -1)[:, None] + jnp.sum(jnp.square(y), -1)[None, :] - 2.0 * xy
    return jnp.maximum(d2, 0.0)  # rounding can push near-duplicates below 0


class MatmulDistances(AbstractKernelComputation):
    """Dense gram and cross-covariance of RBF / Matern-5/2 kernels from one matrix product each."""

    def _cross_covariance(self, kernel, x, y):
        """``(N, D), (M, D) -> (N, M)``."""
        return _profile(kernel, _scaled_sq_distances(kernel, x, y))

    def _gram(self, kernel, x):
        """``(N, D) -> (N, N)``, with an exact diagonal.

        The expansion's rounding grows with ``|x|^2``: for the far-parked inducing slots of
        :mod:`lgps_jax.gp` (norms ~1e4) it would be hundreds, so the self-distance is set to 0.
        """
        d2 = _scaled_sq_distances(kernel, x, x) * (1.0 - jnp.eye(x.shape[0], dtype=x.dtype))
        return _profile(kernel, d2)
