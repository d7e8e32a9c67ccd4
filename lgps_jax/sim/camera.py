"""The overhead camera: a pinhole looking straight down at the table, and its (de)projections.

World frame: the robot base at the origin, z up, table top at ``z = 0``. The camera looks along
world -z with image x along world +x and image y (down the image) along world -y. Pixel
coordinates are pixel-index coordinates: the centre of pixel ``(row i, column j)`` is ``(x=j, y=i)``,
the convention every array indexing and the Cornell labels use. MuJoCo renders a symmetric frustum,
so the principal point is the image centre, ``((W - 1) / 2, (H - 1) / 2)``.

Depth is the distance along the optical axis (what MuJoCo's depth buffer and a RealSense give), not
the ray length.
"""

from __future__ import annotations

import dataclasses
import json
import math

import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class Camera:
    """Overhead pinhole camera (RealSense D415-like at 640x480).

    Attributes:
      width, height: image size in pixels.
      focal: focal length in pixels (square pixels, so ``fx = fy``).
      position: optical centre in the world (metres); 0.65 m above the table by default, as in the paper.
    """

    width: int = 640
    height: int = 480
    focal: float = 615.0
    position: tuple[float, float, float] = (0.5, 0.0, 0.65)

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0 or not self.focal > 0:
            raise ValueError(f"camera {self}: expected positive width, height and focal")
        if not self.position[2] > 0:
            raise ValueError(f"camera position {self.position}: expected it above the table (z > 0)")

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2

    @property
    def table_pixel_size(self) -> float:
        """Metres per pixel on the table plane (depth ``position[2]`` over the focal length)."""
        return self.position[2] / self.focal

    @property
    def fovy_degrees(self) -> float:
        """MuJoCo's vertical field of view for this focal length."""
        return math.degrees(2 * math.atan(self.height / 2 / self.focal))

    @property
    def intrinsics(self) -> np.ndarray:
        """``(3, 3)`` K matrix."""
        return np.array([[self.focal, 0, self.cx], [0, self.focal, self.cy], [0, 0, 1]])

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "fx": self.focal, "fy": self.focal, "cx": self.cx, "cy": self.cy}

    def to_json(self) -> str:
        return json.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        fields = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: tuple(v) if k == "position" else v for k, v in d.items() if k in fields})

    @classmethod
    def from_json(cls, text: str) -> Camera:
        return cls.from_dict(json.loads(text))


def _xp(a):
    return jnp if isinstance(a, jnp.ndarray) else np


def project(camera: Camera, points):
    """World points ``(..., 3)`` -> (pixels ``(..., 2)`` [x, y], depth ``(...)`` metres)."""
    xp = _xp(points)
    c = xp.asarray(camera.position, dtype=points.dtype)
    depth = c[2] - points[..., 2]
    u = camera.cx + camera.focal * (points[..., 0] - c[0]) / depth
    v = camera.cy - camera.focal * (points[..., 1] - c[1]) / depth
    return xp.stack([u, v], axis=-1), depth


def deproject(camera: Camera, pixels, depth):
    """Pixels ``(..., 2)`` [x, y] and depth ``(...)`` metres -> world points ``(..., 3)``."""
    xp = _xp(pixels)
    depth = xp.broadcast_to(xp.asarray(depth, dtype=pixels.dtype), pixels.shape[:-1])
    c = camera.position
    x = c[0] + (pixels[..., 0] - camera.cx) * depth / camera.focal
    y = c[1] - (pixels[..., 1] - camera.cy) * depth / camera.focal
    return xp.stack([x, y, c[2] - depth], axis=-1)


def to_pixels(camera: Camera, length, depth):
    """A length in metres seen at ``depth`` -> pixels."""
    return camera.focal * length / depth


def to_metres(camera: Camera, length, depth):
    """A length in pixels seen at ``depth`` -> metres."""
    return length * depth / camera.focal
