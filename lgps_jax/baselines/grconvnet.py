"""GR-ConvNet (Kumra, Joshi and Sahin, IROS 2020) in flax nnx: RGB-D in, four grasp maps out.

Generative residual network as the paper describes it: a 9x9 convolution (c channels) and two
4x4 stride-2 convolutions (2c, 4c), each with batch norm + ReLU; five residual blocks of two 3x3
convolutions with batch norm; two up-sampling layers back to 2c and c channels (batch norm + ReLU)
and a last 9x9 layer, linear like theirs; then 2x2 heads for [quality, cos 2theta, sin 2theta,
width], here one 4-channel convolution. c = 32 in the paper (~1.9M weights).

The two stride-2 up-sampling layers are their 4x4 transposed convolutions, computed as sub-pixel
convolutions (:class:`lgps_jax.baselines.layers.ConvTranspose`); their last 9x9 transposed
convolution has stride 1, i.e. it is a convolution. Batch-norm
momentum 0.9 is PyTorch's default 0.1 written flax's way. Their optional dropout before the heads
is left out. ``dtype`` (None or ``jnp.bfloat16``) is the convolutions' arithmetic; weights, batch
norm (its statistics would lose precision in bf16) and the returned maps are float32.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx

from lgps_jax.baselines.layers import INIT, ConvTranspose


def _bn(features: int, rngs: nnx.Rngs) -> nnx.BatchNorm:
    return nnx.BatchNorm(features, momentum=0.9, epsilon=1e-5, dtype=jnp.float32, rngs=rngs)


class ResidualBlock(nnx.Module):
    """``x + BN(conv(ReLU(BN(conv(x)))))`` at constant width ``(N, H, W, features)``."""

    def __init__(self, features: int, *, dtype=None, rngs: nnx.Rngs):
        self.conv1 = nnx.Conv(features, features, (3, 3), kernel_init=INIT, dtype=dtype, rngs=rngs)
        self.bn1 = _bn(features, rngs)
        self.conv2 = nnx.Conv(features, features, (3, 3), kernel_init=INIT, dtype=dtype, rngs=rngs)
        self.bn2 = _bn(features, rngs)

    def __call__(self, x):
        y = jax.nn.relu(self.bn1(self.conv1(x)))
        return x + self.bn2(self.conv2(y))


class GRConvNet(nnx.Module):
    """``(N, S, S, in_channels)`` -> ``(N, S, S, 4)``; ``S`` a multiple of 4 (224 in the paper)."""

    def __init__(self, in_channels: int = 4, channels: int = 32, n_residual: int = 5, *, dtype=None,
                 rngs: nnx.Rngs):
        c = channels
        conv = dict(kernel_init=INIT, dtype=dtype, rngs=rngs)
        self.conv1 = nnx.Conv(in_channels, c, (9, 9), **conv)
        self.bn1 = _bn(c, rngs)
        self.conv2 = nnx.Conv(c, 2 * c, (4, 4), strides=2, **conv)
        self.bn2 = _bn(2 * c, rngs)
        self.conv3 = nnx.Conv(2 * c, 4 * c, (4, 4), strides=2, **conv)
        self.bn3 = _bn(4 * c, rngs)
        self.residual = nnx.List([ResidualBlock(4 * c, dtype=dtype, rngs=rngs) for _ in range(n_residual)])
        self.up1 = ConvTranspose(4 * c, 2 * c, 4, 2, dtype=dtype, rngs=rngs)
        self.bn4 = _bn(2 * c, rngs)
        self.up2 = ConvTranspose(2 * c, c, 4, 2, dtype=dtype, rngs=rngs)
        self.bn5 = _bn(c, rngs)
        self.conv6 = nnx.Conv(c, c, (9, 9), **conv)
        self.head = nnx.Conv(c, 4, (2, 2), **conv)

    def __call__(self, x):
        x = jax.nn.relu(self.bn1(self.conv1(x)))
        x = jax.nn.relu(self.bn2(self.conv2(x)))
        x = jax.nn.relu(self.bn3(self.conv3(x)))
        for block in self.residual:
            x = block(x)
        x = jax.nn.relu(self.bn4(self.up1(x)))
        x = jax.nn.relu(self.bn5(self.up2(x)))
        return self.head(self.conv6(x)).astype(jnp.float32)
