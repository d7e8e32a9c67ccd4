"""GG-CNN (Morrison, Corke and Leitner, RSS 2018) in flax nnx: depth in, four grasp maps out.

The original GG-CNN, not GG-CNN2: three strided convolutions (9x9/3, 5x5/2, 3x3/2 with 32, 16, 8
filters) and three mirrored up-sampling layers (8, 16, 32 filters), ReLU after each, then a
2x2 convolution to the four maps [quality, cos 2theta, sin 2theta, width] (one 4-channel
convolution equals their four 1-channel heads). About 62k weights, as in the paper.

Their up-sampling layers are transposed convolutions; ours are nearest up-sampling by the same
stride followed by a convolution of the same kernel size (same weight count). On XLA the backward
pass of ``ConvTranspose`` was 32x slower than up-sample + conv on CPU (GR-ConvNet's 128->64 layer, 56->112 px,
batch 8; ``experiments/baselines_sanity.py --bench``), and resize-convolution avoids the
checkerboard artefacts of strided transposed convolutions (Odena et al., Distill 2016).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx


# Both papers' code initialises every convolution with Xavier-uniform (gain 1); uniform draws are also
# far cheaper to compile than flax's default truncated normal.
INIT = nnx.initializers.xavier_uniform()


def upsample(x, factor: int):
    """Nearest-neighbour up-sampling of ``(N, H, W, C)`` to ``(N, H * factor, W * factor, C)``."""
    return jnp.repeat(jnp.repeat(x, factor, axis=1), factor, axis=2)


class GGCNN(nnx.Module):
    """``(N, S, S, in_channels)`` -> ``(N, S, S, 4)``; ``S`` a multiple of 12 (300 in the paper)."""

    def __init__(self, in_channels: int = 1, *, rngs: nnx.Rngs):
        self.conv1 = nnx.Conv(in_channels, 32, (9, 9), strides=3, kernel_init=INIT, rngs=rngs)
        self.conv2 = nnx.Conv(32, 16, (5, 5), strides=2, kernel_init=INIT, rngs=rngs)
        self.conv3 = nnx.Conv(16, 8, (3, 3), strides=2, kernel_init=INIT, rngs=rngs)
        self.up1 = nnx.Conv(8, 8, (3, 3), kernel_init=INIT, rngs=rngs)
        self.up2 = nnx.Conv(8, 16, (5, 5), kernel_init=INIT, rngs=rngs)
        self.up3 = nnx.Conv(16, 32, (9, 9), kernel_init=INIT, rngs=rngs)
        self.head = nnx.Conv(32, 4, (2, 2), kernel_init=INIT, rngs=rngs)

    def __call__(self, x):
        x = jax.nn.relu(self.conv1(x))
        x = jax.nn.relu(self.conv2(x))
        x = jax.nn.relu(self.conv3(x))
        x = jax.nn.relu(self.up1(upsample(x, 2)))
        x = jax.nn.relu(self.up2(upsample(x, 2)))
        x = jax.nn.relu(self.up3(upsample(x, 3)))
        return self.head(x)
