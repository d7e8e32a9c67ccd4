"""Offscreen rendering of the overhead camera: RGB, metric depth and part segmentation.

The robot (geom groups 2 and 3) and the collision stand-ins (group 3) are hidden, so that the
images show the table and the object only, as the Cornell images do.
"""

from __future__ import annotations

import os

# MuJoCo picks its GL back end when it is first imported, so this must run before any `import
# mujoco`; lgps_jax/sim/__init__.py imports this module first. EGL renders headless (on the GPU
# machine, and through Mesa on a CPU box).
os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lgps_jax.sim.scene import CAMERA_NAME, VISUAL_GROUP, SimScene  # noqa: E402

BACKGROUND = -1


@dataclasses.dataclass(frozen=True, eq=False)
class Frame:
    """One overhead view.

    Attributes:
      rgb: ``(H, W, 3)`` uint8.
      depth: ``(H, W)`` float32, metres along the optical axis.
      parts: ``(H, W)`` int16: the index (in ``obj.parts``) of the part seen at each pixel, -1 elsewhere.
    """

    rgb: np.ndarray
    depth: np.ndarray
    parts: np.ndarray


def render(scene: SimScene, data: mujoco.MjData) -> Frame:
    """Renders ``data``'s state of ``scene`` through its overhead camera."""
    cam = scene.camera
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[0] = 1
    option.geomgroup[VISUAL_GROUP] = 1
    option.sitegroup[:] = 0
    try:
        renderer = mujoco.Renderer(scene.model, height=cam.height, width=cam.width)
    except mujoco.FatalError as e:
        raise RuntimeError(
            f"no OpenGL context for offscreen rendering ({e}); MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}. "
            "Import lgps_jax.sim before mujoco, or set MUJOCO_GL=egl (osmesa without a GPU driver) in the environment"
        ) from e
    with renderer:
        renderer.update_scene(data, camera=CAMERA_NAME, scene_option=option)
        rgb = renderer.render().copy()
        renderer.enable_depth_rendering()
        renderer.update_scene(data, camera=CAMERA_NAME, scene_option=option)
        depth = renderer.render().astype(np.float32)
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=CAMERA_NAME, scene_option=option)
        seg = renderer.render()
    lookup = np.full(scene.model.ngeom + 1, BACKGROUND, dtype=np.int16)
    lookup[scene.visual_geoms] = np.arange(len(scene.visual_geoms))
    is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    parts = np.where(is_geom, lookup[np.where(is_geom, seg[..., 0], scene.model.ngeom)], BACKGROUND).astype(np.int16)
    return Frame(rgb=rgb, depth=depth, parts=parts)
