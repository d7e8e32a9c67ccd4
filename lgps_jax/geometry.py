"""Grasp geometry: the grasp parameterisation and conversions to and from Cornell rectangles.

A grasp is an array ``(..., 5)`` = ``[x, y, theta, width, height]``:

* ``x, y``: centre in image pixels (x to the right, y down).
* ``theta``: angle of the gripper's closing axis in ``[-pi/2, pi/2)``, measured as GG-CNN and
  GR-ConvNet measure it: counter-clockwise from the image x axis *as seen with y pointing up*.
  The closing axis therefore points along ``(cos theta, -sin theta)`` in image (x, y).
* ``width``: gripper opening along the closing axis, in pixels.
* ``height``: jaw size, across the closing axis, in pixels.

Cornell rectangles are four corners ``(4, 2)`` in image (x, y). Following GG-CNN's reading
(``GraspRectangle`` in their ``grasp.py``), the edge p0 -> p1 is the closing axis, so its length
is the opening, and the edge p1 -> p2 is the jaw. Using the same reading keeps our rectangle-metric
numbers comparable with theirs.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# Every chosen grasp is scored with this jaw size (pixels), as in the paper.
DEFAULT_HEIGHT = 38.0


def wrap_angle(theta):
    """Wraps angles to ``[-pi/2, pi/2)`` (a grasp is symmetric under a half turn)."""
    xp = jnp if isinstance(theta, jnp.ndarray) else np
    wrapped = xp.mod(theta + np.pi / 2, np.pi) - np.pi / 2
    # Just below -pi/2 (+ k pi), mod rounds up to exactly pi and gives +pi/2: the same angle, out of range.
    return xp.where(wrapped >= np.pi / 2, wrapped - np.pi, wrapped)


def closing_axis(theta):
    """Unit vectors ``(..., 2)`` of the closing axis in image (x, y) for angles ``(...)``."""
    xp = jnp if isinstance(theta, jnp.ndarray) else np
    return xp.stack([xp.cos(theta), -xp.sin(theta)], axis=-1)


def rect_to_grasp(rects):
    """Cornell rectangles ``(..., 4, 2)`` (x, y) -> grasps ``(..., 5)``."""
    xp = jnp if isinstance(rects, jnp.ndarray) else np
    centre = rects.mean(axis=-2)
    d01 = rects[..., 1, :] - rects[..., 0, :]
    d12 = rects[..., 2, :] - rects[..., 1, :]
    theta = wrap_angle(xp.arctan2(-d01[..., 1], d01[..., 0]))
    width = xp.linalg.norm(d01, axis=-1)
    height = xp.linalg.norm(d12, axis=-1)
    return xp.concatenate(
        [centre, theta[..., None], width[..., None], height[..., None]], axis=-1
    ).astype(rects.dtype)


def grasp_to_rect(grasps):
    """Grasps ``(..., 5)`` -> rectangles ``(..., 4, 2)`` in image (x, y), corners in GG-CNN order.

    p0 -> p1 runs along the closing axis, p1 -> p2 along the jaw; ``rect_to_grasp`` inverts it.
    """
    xp = jnp if isinstance(grasps, jnp.ndarray) else np
    centre = grasps[..., 0:2]
    theta, width, height = grasps[..., 2], grasps[..., 3], grasps[..., 4]
    along = closing_axis(theta)  # (..., 2)
    # Perpendicular, oriented so that p1 -> p2 turns the same way as Cornell's annotations.
    across = xp.stack([-along[..., 1], along[..., 0]], axis=-1)
    half_w = (width / 2)[..., None] * along
    half_h = (height / 2)[..., None] * across
    p0 = centre - half_w - half_h
    p1 = centre + half_w - half_h
    p2 = centre + half_w + half_h
    p3 = centre - half_w + half_h
    return xp.stack([p0, p1, p2, p3], axis=-2)


def with_size(poses, width, height=DEFAULT_HEIGHT):
    """Candidate poses ``(..., 3)`` [x, y, theta] + an opening -> grasps ``(..., 5)``.

    ``width`` broadcasts against ``poses[..., 0]``.
    """
    xp = jnp if isinstance(poses, jnp.ndarray) else np
    width = xp.broadcast_to(xp.asarray(width, dtype=poses.dtype), poses.shape[:-1])
    height = xp.broadcast_to(xp.asarray(height, dtype=poses.dtype), poses.shape[:-1])
    return xp.concatenate([poses, width[..., None], height[..., None]], axis=-1)
