"""Checks the RGB-D input every public function of the candidate generator takes."""

from __future__ import annotations

import numpy as np

from lgps_jax.data.readers import depth_holes


def check_rgbd(rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validates an RGB-D pair; returns them as ``(H, W, 3)`` uint8 and ``(H, W)`` float32.

    Raises ``ValueError`` naming the offending value and what was expected.
    """
    rgb = np.asarray(rgb)
    depth = np.asarray(depth)
    if rgb.ndim != 3 or rgb.shape[-1] != 3:
        raise ValueError(f"rgb must have shape (H, W, 3), got {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8 (0..255), got dtype {rgb.dtype}")
    if depth.shape != rgb.shape[:2]:
        raise ValueError(f"depth must have shape {rgb.shape[:2]} (the rgb's H, W), got {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(f"depth must be a float array, got dtype {depth.dtype}")
    if min(rgb.shape[:2]) < 16:
        raise ValueError(f"image too small for candidate generation: {rgb.shape[:2]}, expected >= 16x16")
    if message := depth_holes(depth):
        raise ValueError(f"{message} (inpaint the holes first: lgps_jax.data.readers.fill_depth_holes)")
    # OpenCV wants C-contiguous buffers; a channel-flipped view (bgr[..., ::-1]) is not one.
    return np.ascontiguousarray(rgb), depth.astype(np.float32, copy=False)
