"""GG-CNN-style grasp maps: rendering training targets from grasps, and decoding a grasp from maps.

A map stack is ``(S, S, 4)`` = [quality, cos 2theta, sin 2theta, width / WIDTH_SCALE] over the
network input's pixels, pixel ``[row, col]`` sitting at image position ``(x, y) = (col, row)``.
Angles follow ``lgps_jax.geometry`` (closing axis ``(cos t, -sin t)`` in image x, y), which is
GG-CNN's own convention, so the angle maps mean what theirs mean.

Targets are drawn as both papers draw them from Cornell rectangles (GG-CNN ``grasp.py``,
``GraspRectangles.draw`` with ``compact_polygon_coords``): the rectangle shortened to a third of
its opening along the closing axis and kept at its full jaw height gets quality 1, the grasp's
angle and its full opening; every other pixel is quality 0, angle 0 (so cos 2theta = 1,
sin 2theta = 0, as in their code) and width 0. Where rectangles overlap, the later one wins
(they draw in order). Pixels count as inside when their centre is inside the closed rectangle.

Rendering is a jnp inside-rectangle test rather than ``cv2.fillPoly``: it runs inside the jitted,
vmapped training step right after the augmentation moves the grasps, so no host round trip and no
per-(crop, label) CPU loop; ``experiments/baselines_sanity.py --bench`` measures both.

Grasp positions move between the scene image and the network input through a similarity
``transform (3, 3)``: homogeneous, mapping scene ``(x, y, 1)`` to input ``(x, y, 1)``; its linear
part is ``s * [[cos r, sin r], [-sin r, cos r]]`` (a counter-clockwise turn by ``r`` as seen on
screen, which adds ``r`` to every grasp angle, and a zoom ``s``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.baselines.config import WIDTH_SCALE, BaselineConfig
from lgps_jax.geometry import DEFAULT_HEIGHT, wrap_angle


def transform_grasps(transform, grasps):
    """Moves grasps ``(..., 5)`` through a similarity ``transform (3, 3)``: position, angle and sizes."""
    linear = transform[:2, :2]
    scale = jnp.sqrt(jnp.abs(jnp.linalg.det(linear)))
    turn = jnp.arctan2(linear[0, 1], linear[0, 0])
    centre = grasps[..., :2] @ linear.T + transform[:2, 2]
    theta = wrap_angle(grasps[..., 2] + turn)
    return jnp.concatenate(
        [centre, theta[..., None], grasps[..., 3:5] * scale], axis=-1
    )


def render_targets(grasps, mask, size: int):
    """Training targets ``(size, size, 4)`` from grasps ``(K, 5)`` in input-pixel coordinates.

    ``mask (K,)`` bool marks the real grasps of a padded set; with none, the maps are all background.
    """
    grasps = jnp.asarray(grasps, jnp.float32)
    rows, cols = jnp.meshgrid(jnp.arange(size, dtype=jnp.float32), jnp.arange(size, dtype=jnp.float32), indexing="ij")
    offset = jnp.stack([cols, rows], axis=-1)[:, :, None, :] - grasps[:, :2]  # (S, S, K, 2)
    cos_t, sin_t = jnp.cos(grasps[:, 2]), jnp.sin(grasps[:, 2])
    along = offset[..., 0] * cos_t - offset[..., 1] * sin_t  # along the closing axis
    across = offset[..., 0] * sin_t + offset[..., 1] * cos_t
    inside = (jnp.abs(along) <= grasps[:, 3] / 6) & (jnp.abs(across) <= grasps[:, 4] / 2) & mask
    # The last rectangle covering a pixel sets its angle and width, as sequential drawing would.
    last = jnp.argmax(jnp.where(inside, jnp.arange(grasps.shape[0]), -1), axis=-1)  # (S, S)
    covered = inside.any(axis=-1)
    theta = jnp.where(covered, grasps[last, 2], 0.0)
    width = jnp.where(covered, grasps[last, 3], 0.0)
    return jnp.stack(
        [covered.astype(jnp.float32), jnp.cos(2 * theta), jnp.sin(2 * theta), jnp.clip(width, 0.0, WIDTH_SCALE) / WIDTH_SCALE],
        axis=-1,
    )


def gaussian_blur(image, sigma: float):
    """Gaussian filter of a map ``(H, W)``, as ``skimage.filters.gaussian`` does it.

    Same kernel (radius ``int(4 sigma + 0.5)``) and border (edge values repeated, scipy's
    ``"nearest"``); ``sigma <= 0`` returns the map unchanged.
    """
    if sigma <= 0:
        return image
    radius = int(4.0 * sigma + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float32)
    kernel = np.exp(-0.5 * (x / sigma) ** 2)
    kernel = jnp.asarray(kernel / kernel.sum())
    padded = jnp.pad(image, radius, mode="edge")
    padded = jax.scipy.signal.convolve(padded, kernel[:, None], mode="valid")
    return jax.scipy.signal.convolve(padded, kernel[None, :], mode="valid")


def decode(config: BaselineConfig, maps, transform):
    """The grasp ``(5,)`` in scene coordinates from network maps ``(S, S, 4)``.

    As both papers' ``post_process_output`` + ``detect_grasps``: Gaussian-filter the maps, take
    the quality peak, read angle ``0.5 * atan2(sin 2t, cos 2t)`` and width ``* WIDTH_SCALE`` there.
    Deviations, on purpose: the cos/sin maps are filtered before the ``atan2`` instead of filtering
    the angle map (filtering angles averages across the +-pi/2 wrap); the peak is the global
    argmax, so a grasp always comes out (``peak_local_max`` with ``threshold_abs=0.2`` returns
    none on a flat map). ``transform (3, 3)`` is the scene -> input map the crop was made with;
    its inverse brings the grasp back. The jaw is ``geometry.DEFAULT_HEIGHT``.
    """
    quality = gaussian_blur(maps[..., 0], config.q_sigma)
    cos2 = gaussian_blur(maps[..., 1], config.angle_sigma)
    sin2 = gaussian_blur(maps[..., 2], config.angle_sigma)
    width = gaussian_blur(maps[..., 3] * WIDTH_SCALE, config.width_sigma)
    row, col = jnp.unravel_index(jnp.argmax(quality), quality.shape)
    theta = 0.5 * jnp.arctan2(sin2[row, col], cos2[row, col])
    local = jnp.stack([col.astype(jnp.float32), row.astype(jnp.float32), theta, width[row, col], jnp.float32(DEFAULT_HEIGHT)])
    grasp = transform_grasps(jnp.linalg.inv(transform), local)
    return grasp.at[4].set(DEFAULT_HEIGHT)
