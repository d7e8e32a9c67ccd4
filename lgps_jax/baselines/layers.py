"""Layers both baselines share: their weight initialiser and a transposed convolution computed as a sub-pixel one.

``ConvTranspose`` computes exactly what ``flax.nnx.ConvTranspose(padding="SAME")`` computes
(stride ``s``: ``(N, H, W, C)`` -> ``(N, s H, s W, F)``, same ``(k, k, C, F)`` kernel and bias, so
the papers' weight counts hold), but as one plain convolution over the *low-resolution* input
producing ``s * s * F`` channels, then a depth-to-space shuffle (Shi et al., CVPR 2016, show the
two are the same operation). Output pixel ``s * m + p`` of a transposed convolution only ever meets
the kernel taps ``k = r_p + s * j`` (one residue per phase ``p``), so each phase is a small
convolution of about ``k / s`` taps; the layer stacks the phases' tap sets, zero-padded to a common
window, into one kernel.

Why not ``nnx.ConvTranspose`` itself: XLA lowers it to a convolution over the zero-dilated input,
``s * s`` times the work. Why not nearest up-sampling + convolution (the earlier choice): it keeps
the ``k x k`` kernel at the *high* resolution, ``s * s`` times the multiply-adds too. Forward +
backward on the 2-core CPU, batch 8 (``experiments/baselines_sanity.py --bench``): GG-CNN's 9x9
stride-3 layer 8.0 s (flax), 2.8 s (up-sample + conv), 0.36 s (this); GR-ConvNet's first 4x4
stride-2 layer 8.8 s, 0.75 s, 0.34 s.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

# Both papers' code initialises every convolution with Xavier-uniform (gain 1); uniform draws are also
# far cheaper to compile than flax's default truncated normal.
INIT = nnx.initializers.xavier_uniform()


@functools.cache
def _phase_taps(kernel: int, stride: int):
    """Per-dimension gather plan of a 'SAME' transposed convolution.

    Returns ``(taps (stride, window) int, valid (stride, window) bool, low, high)``: phase ``p``
    of the output reads input offsets ``low + t`` (``t < window``) with kernel tap ``taps[p, t]``
    where ``valid``; ``low`` / ``high`` pad the input so every offset exists.
    """
    # lax.conv_transpose's 'SAME' padding of the zero-dilated input (jax _conv_transpose_padding).
    pad_len = kernel + stride - 2
    pad_a = kernel - 1 if stride > kernel - 1 else int(np.ceil(pad_len / 2))
    # y[s m + p] = sum_k x[(s m + p + k - pad_a) / s] w[k] over the k that make the index whole.
    residue = [(pad_a - p) % stride for p in range(stride)]
    start = [(p + residue[p] - pad_a) // stride for p in range(stride)]
    count = [len(range(residue[p], kernel, stride)) for p in range(stride)]
    low = min(start)
    window = max(start[p] - low + count[p] for p in range(stride))
    taps = np.zeros((stride, window), np.int32)
    valid = np.zeros((stride, window), bool)
    for p in range(stride):
        for j in range(count[p]):
            t = start[p] - low + j
            taps[p, t], valid[p, t] = residue[p] + stride * j, True
    return taps, valid, -low, window - 1 + low


class ConvTranspose(nnx.Module):
    """Stride-``s`` 'SAME' transposed convolution ``(N, H, W, in)`` -> ``(N, s H, s W, out)``."""

    def __init__(self, in_features: int, out_features: int, kernel: int, stride: int, *, dtype=None,
                 rngs: nnx.Rngs):
        self.kernel = nnx.Param(INIT(rngs.params(), (kernel, kernel, in_features, out_features)))
        self.bias = nnx.Param(jnp.zeros((out_features,)))
        self.stride = stride
        # The arithmetic's dtype, as nnx.Conv's ``dtype`` (None: the input's); weights stay float32.
        self.dtype = dtype

    def __call__(self, x):
        s, (n, h, w, _) = self.stride, x.shape
        kernel = self.kernel[...]
        out = kernel.shape[-1]
        taps, valid, low, high = _phase_taps(kernel.shape[0], s)
        # The (window, window, s, s, in, out) sub-pixel kernel, gathered with static indices, then
        # (window, window, in, s * s * out) with phase-major output channels.
        rows, cols = taps.T[:, None, :, None], taps.T[None, :, None, :]
        mask = valid.T[:, None, :, None] & valid.T[None, :, None, :]
        sub = jnp.where(mask[..., None, None], kernel[rows, cols], 0.0)
        sub = jnp.moveaxis(sub, (2, 3), (3, 4)).reshape(*sub.shape[:2], kernel.shape[2], s * s * out)
        pad = ((low, high), (low, high))
        dtype = self.dtype or x.dtype
        y = jax.lax.conv_general_dilated(x.astype(dtype), sub.astype(dtype), (1, 1), pad,
                                         dimension_numbers=("NHWC", "HWIO", "NHWC"))
        y = y.reshape(n, h, w, s, s, out).transpose(0, 1, 3, 2, 4, 5).reshape(n, h * s, w * s, out)
        return y + self.bias[...].astype(dtype)
