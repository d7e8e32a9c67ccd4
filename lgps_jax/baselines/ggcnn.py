"""GG-CNN (Morrison, Corke and Leitner, RSS 2018) in flax nnx: depth in, four grasp maps out.

The original GG-CNN, not GG-CNN2: three strided convolutions (9x9/3, 5x5/2, 3x3/2 with 32, 16, 8
filters) and three mirrored up-sampling layers (8, 16, 32 filters), ReLU after each, then a
2x2 convolution to the four maps [quality, cos 2theta, sin 2theta, width] (one 4-channel
convolution equals their four 1-channel heads). About 62k weights, as in the paper.

Their up-sampling layers are transposed convolutions, and so are ours (same kernels, strides and
weights), computed as sub-pixel convolutions (:class:`lgps_jax.baselines.layers.ConvTranspose`):
the same function at a fraction of XLA's cost for ``ConvTranspose``. ``dtype`` (None or
``jnp.bfloat16``) is the convolutions' arithmetic; weights and the returned maps are float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from lgps_jax.baselines.layers import INIT, ConvTranspose


class GGCNN(nnx.Module):
    """``(N, S, S, in_channels)`` -> ``(N, S, S, 4)``; ``S`` a multiple of 12 (300 in the paper)."""

    def __init__(self, in_channels: int = 1, *, dtype=None, rngs: nnx.Rngs):
        conv = dict(kernel_init=INIT, dtype=dtype, rngs=rngs)
        self.conv1 = nnx.Conv(in_channels, 32, (9, 9), strides=3, **conv)
        self.conv2 = nnx.Conv(32, 16, (5, 5), strides=2, **conv)
        self.conv3 = nnx.Conv(16, 8, (3, 3), strides=2, **conv)
        self.up1 = ConvTranspose(8, 8, 3, 2, dtype=dtype, rngs=rngs)
        self.up2 = ConvTranspose(8, 16, 5, 2, dtype=dtype, rngs=rngs)
        self.up3 = ConvTranspose(16, 32, 9, 3, dtype=dtype, rngs=rngs)
        self.head = nnx.Conv(32, 4, (2, 2), **conv)

    def __call__(self, x):
        x = jax.nn.relu(self.conv1(x))
        x = jax.nn.relu(self.conv2(x))
        x = jax.nn.relu(self.conv3(x))
        x = jax.nn.relu(self.up1(x))
        x = jax.nn.relu(self.up2(x))
        x = jax.nn.relu(self.up3(x))
        return self.head(x).astype(jnp.float32)
