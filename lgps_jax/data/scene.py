"""The scene type every loader returns and every stage of the pipeline reads."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from lgps_jax.geometry import rect_to_grasp


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """One RGB-D view of one object with its grasp labels.

    Attributes:
      scene_id: e.g. ``"pcd0123"``.
      object_id: integer object id (``objects.csv``), or ``None`` when unknown.
      rgb: ``(H, W, 3)`` uint8.
      depth: ``(H, W)`` float32 (Cornell: relative units; simulated scenes: metres).
      positive_rects, negative_rects: ``(K, 4, 2)`` float32 corners in image (x, y).
      path: the file the RGB image was read from (for messages and label stores).
    """

    scene_id: str
    object_id: int | None
    rgb: np.ndarray
    depth: np.ndarray
    positive_rects: np.ndarray
    negative_rects: np.ndarray
    path: Path | None = None

    @property
    def positives(self) -> np.ndarray:
        """Positive labels as grasps ``(K, 5)`` = [x, y, theta, width, height]."""
        return rect_to_grasp(self.positive_rects).reshape(-1, 5)

    @property
    def negatives(self) -> np.ndarray:
        """Negative labels as grasps ``(K, 5)``."""
        return rect_to_grasp(self.negative_rects).reshape(-1, 5)
