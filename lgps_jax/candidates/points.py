"""Ordered point chains of a mask (outline and skeleton) and their thinning to a fixed spacing."""

from __future__ import annotations

import cv2
import numpy as np

from lgps_jax.candidates.config import CandidateConfig


def trace(curves: np.ndarray) -> np.ndarray:
    """Walks one-pixel-wide curves ``(H, W)`` bool -> their pixels in walking order ``(M, 2)`` (x, y) int.

    OpenCV's border following visits every pixel of a thin curve twice (out and back); only each
    pixel's first visit is kept, so the order is the walk along the curve.
    """
    contours, _ = cv2.findContours(curves.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros((0, 2), np.int64)
    walk = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.int64)
    _, first = np.unique(walk, axis=0, return_index=True)
    return walk[np.sort(first)]


def edge_points(rgb: np.ndarray, mask: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """Canny edges of the object, in walking order: ``(H, W, 3)``, ``(H, W)`` bool -> ``(M, 2)`` (x, y) int.

    The mask's own outline, plus the image's edges inside the mask (the object's parts and
    texture), which is where most of the candidates come from.
    """
    outline = cv2.Canny(mask.astype(np.uint8) * 255, config.canny_low, config.canny_high) > 0
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    # The image's own edge at the outline runs a pixel or two beside the mask's: a parallel twin
    # would steal the nearest neighbours, so inner edges start ``inner_edge_margin`` px inside.
    size = 2 * config.inner_edge_margin + 1
    core = cv2.erode(mask.astype(np.uint8), np.ones((size, size), np.uint8)) > 0
    inner = (cv2.Canny(gray, config.canny_low, config.canny_high) > 0) & core
    return np.concatenate([trace(outline), trace(inner)])


def skeleton_points(mask: np.ndarray) -> np.ndarray:
    """Lee's skeleton of the mask, in walking order: ``(H, W)`` bool -> ``(M, 2)`` (x, y) int."""
    # Imported here: only candidate generation needs scikit-image, not loading packs or running sweeps.
    from skimage.morphology import skeletonize

    return trace(skeletonize(mask, method="lee"))


def thin(points: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of the points kept when walking integer points ``(M, 2)`` (x, y) in order.

    A point closer than ``spacing`` to the previously kept one is skipped, as in the paper, and so
    is one closer than ``spacing`` to any earlier kept point: border following leaves stray pixels
    of a curve for a later pass, and without this they come back as near-twins of kept points,
    with wrong directions. Each decision depends on the points kept before, so this is a sequential
    walk by definition (M is a few thousand); an occupancy image makes each step O(spacing^2).
    """
    if len(points) == 0:
        return np.zeros(0, np.int64)
    r = int(np.ceil(spacing))
    offsets = np.arange(-r, r + 1)
    disk = offsets[:, None] ** 2 + offsets[None, :] ** 2 < spacing**2  # (2r+1, 2r+1), [dy, dx]
    origin = points.min(axis=0) - r
    shifted = points - origin
    taken = np.zeros((shifted[:, 1].max() + r + 1, shifted[:, 0].max() + r + 1), bool)
    kept = []
    for i, (x, y) in enumerate(shifted.tolist()):
        if not taken[y, x]:
            kept.append(i)
            taken[y - r : y + r + 1, x - r : x + r + 1] |= disk
    return np.asarray(kept, dtype=np.int64)
