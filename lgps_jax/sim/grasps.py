"""Image grasps ``(..., 5)`` <-> gripper grasps in the world, through the overhead camera.

The camera's image x is world +x and image y is world -y, so the image closing axis
``(cos theta, -sin theta)`` is the world direction ``(cos theta, sin theta, 0)``: the world yaw of
the closing axis equals the image angle ``theta``.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.geometry import DEFAULT_HEIGHT, wrap_angle
from lgps_jax.sim.camera import Camera, deproject, project, to_metres, to_pixels


@functools.partial(jax.tree_util.register_dataclass, data_fields=["position", "yaw", "opening"], meta_fields=[])
@dataclasses.dataclass(frozen=True)
class WorldGrasp:
    """Top-down parallel-jaw grasps in the world (a pytree, so it vmaps).

    Attributes:
      position: ``(..., 3)`` the seen surface point under the grasp centre (metres).
      yaw: ``(...)`` world angle of the closing axis about z, in ``[-pi/2, pi/2)``.
      opening: ``(...)`` jaw opening in metres.
    """

    position: jax.Array
    yaw: jax.Array
    opening: jax.Array


def image_to_world(camera: Camera, grasps, depth) -> WorldGrasp:
    """Image grasps ``(..., 5)`` and the depth ``(...)`` (metres) at their centres -> :class:`WorldGrasp`."""
    grasps = jnp.asarray(grasps)
    depth = jnp.asarray(depth, dtype=grasps.dtype)
    return WorldGrasp(
        position=deproject(camera, grasps[..., :2], depth),
        yaw=wrap_angle(grasps[..., 2]),
        opening=to_metres(camera, grasps[..., 3], depth),
    )


def world_to_image(camera: Camera, grasp: WorldGrasp, height=DEFAULT_HEIGHT):
    """:class:`WorldGrasp` -> (image grasps ``(..., 5)``, depth ``(...)``); ``height`` is the jaw size in pixels."""
    centre, depth = project(camera, jnp.asarray(grasp.position))
    width = to_pixels(camera, grasp.opening, depth)
    height = jnp.broadcast_to(jnp.asarray(height, dtype=centre.dtype), depth.shape)
    return jnp.concatenate([centre, wrap_angle(grasp.yaw)[..., None], width[..., None], height[..., None]], -1), depth


def depth_at(depth_image, grasps, window: int = 2):
    """Seen depth ``(...)`` under each grasp centre: the nearest surface in a ``(2w+1)^2`` pixel window.

    The minimum, not the centre pixel, so that a grasp centred on a thin handle's edge still goes
    for the handle rather than the table behind it.
    """
    depth_image = np.asarray(depth_image)
    grasps = np.asarray(grasps)
    if depth_image.ndim != 2:
        raise ValueError(f"depth image of shape {depth_image.shape}; expected (H, W)")
    if not np.isfinite(depth_image).all():
        raise ValueError(f"depth image has {int((~np.isfinite(depth_image)).sum())} non-finite values; expected metres")
    h, w = depth_image.shape
    offsets = np.arange(-window, window + 1)
    cols = np.clip(np.rint(grasps[..., 0, None, None]).astype(int) + offsets[None, :], 0, w - 1)
    rows = np.clip(np.rint(grasps[..., 1, None, None]).astype(int) + offsets[:, None], 0, h - 1)
    return depth_image[rows, cols].min(axis=(-2, -1))
