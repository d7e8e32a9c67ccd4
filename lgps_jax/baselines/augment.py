"""Network inputs and targets from a scene: crop, rotation and zoom, as both papers do on Cornell.

Both papers' Cornell loaders (GG-CNN ``cornell_data.py``, reused by GR-ConvNet) take a crop of
the network's input size around the centre of the scene's grasps (clamped to the image), rotate
the scene about that centre by a random quarter turn, zoom into the crop's middle by a factor in
``[0.5, 1]``, and draw the targets from the grasps moved the same way. Here the three steps are
one similarity ``transform (3, 3)`` (see :mod:`lgps_jax.baselines.maps`): the image is resampled
once through its inverse (bilinear, mirrored borders as their ``mode='symmetric'`` rotation) and
the grasps go through it exactly, so images and maps stay aligned by construction. Everything is
jnp so the augmentation runs inside the jitted training step, on the accelerator.

Inputs are normalised per crop as theirs: depth ``clip(d - mean d, -1, 1)``, RGB ``/255 - mean``
(one scalar mean); their depth mean is taken before the zoom, ours after (same crop otherwise).
GR-ConvNet stacks ``[depth, r, g, b]``; GG-CNN sees the depth alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from lgps_jax.baselines.config import BaselineConfig
from lgps_jax.baselines.maps import render_targets, transform_grasps


def crop_transform(centre, turn, zoom, image_shape: tuple[int, int], size: int):
    """The scene -> input similarity ``(3, 3)`` of one crop.

    Args:
      centre: ``(2,)`` (x, y) in the scene: the crop is centred there (clamped inside the image)
        and the turn is about it.
      turn: counter-clockwise turn as seen on screen, radians ``()``.
      zoom: ``()`` in ``(0, 1]``: the crop's central ``zoom * size`` square fills the input.
      image_shape: scene ``(H, W)``; size: input side.
    """
    height, width = image_shape
    left = jnp.clip(jnp.round(centre[0] - size / 2), 0, width - size)
    top = jnp.clip(jnp.round(centre[1] - size / 2), 0, height - size)
    half = (size - 1) / 2
    cos_r, sin_r = jnp.cos(turn), jnp.sin(turn)
    linear = jnp.array([[cos_r, sin_r], [-sin_r, cos_r]]) / zoom
    # input = half + (R (p - centre) + centre - (left, top) - half) / zoom
    shift = (centre - jnp.stack([left, top]) - half) / zoom + half - linear @ centre
    return jnp.concatenate(
        [jnp.concatenate([linear, shift[:, None]], axis=1), jnp.array([[0.0, 0.0, 1.0]])], axis=0
    )


def random_transform(config: BaselineConfig, key, centre, image_shape: tuple[int, int]):
    """A training crop ``(3, 3)``: random quarter turn (if ``config.rotate``) and zoom in ``config.zoom_range``."""
    key_turn, key_zoom = jax.random.split(key)
    turn = (jnp.pi / 2) * jax.random.randint(key_turn, (), 0, 4) if config.rotate else 0.0
    zoom = jax.random.uniform(key_zoom, (), minval=config.zoom_range[0], maxval=config.zoom_range[1])
    return crop_transform(centre, turn, zoom, image_shape, config.input_size)


def warp(image, transform, size: int):
    """Resamples a scene ``(H, W, C)`` into the input frame ``(size, size, C)`` of ``transform``."""
    rows, cols = jnp.meshgrid(jnp.arange(size, dtype=jnp.float32), jnp.arange(size, dtype=jnp.float32), indexing="ij")
    target = jnp.stack([cols, rows, jnp.ones_like(rows)], axis=-1)  # (size, size, 3)
    source = target @ jnp.linalg.inv(transform).T
    coordinates = [source[..., 1], source[..., 0]]
    channels = jax.vmap(lambda c: jax.scipy.ndimage.map_coordinates(c, coordinates, order=1, mode="reflect"), in_axes=-1, out_axes=-1)
    return channels(image)


def network_input(config: BaselineConfig, crop):
    """Normalised network input ``(S, S, C)`` from a crop ``(S, S, 4)`` = [r, g, b, depth]."""
    depth = crop[..., 3:]
    depth = jnp.clip(depth - depth.mean(), -1.0, 1.0)
    if config.arch == "ggcnn":
        return depth
    rgb = crop[..., :3] / 255.0
    return jnp.concatenate([depth, rgb - rgb.mean()], axis=-1)


def grasp_centre(grasps, mask):
    """Mean (x, y) ``(2,)`` of the masked grasps ``(K, 5)``: where both papers centre the crop."""
    weight = mask.astype(jnp.float32)
    return (grasps[:, :2] * weight[:, None]).sum(axis=0) / jnp.maximum(weight.sum(), 1.0)


def make_example(config: BaselineConfig, image, grasps, mask, key=None):
    """One (input ``(S, S, C)``, targets ``(S, S, 4)``) pair from a scene ``(H, W, 4)`` = [r, g, b, depth].

    ``grasps (K, 5)`` / ``mask (K,)``: the scene's drawn positives. ``key`` None: no augmentation
    (the validation crop around the grasps); else a random turn and zoom.
    """
    centre = grasp_centre(grasps, mask)
    if key is None:
        transform = crop_transform(centre, 0.0, 1.0, image.shape[:2], config.input_size)
    else:
        transform = random_transform(config, key, centre, image.shape[:2])
    inputs = network_input(config, warp(image, transform, config.input_size))
    targets = render_targets(transform_grasps(transform, grasps), mask, config.input_size)
    return inputs, targets
