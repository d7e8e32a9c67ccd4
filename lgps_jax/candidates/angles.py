"""Grasp angles across a curve: perpendicular to the direction given by each point's two nearest neighbours."""

from __future__ import annotations

import numpy as np

from lgps_jax.geometry import wrap_angle


def local_directions(points: np.ndarray) -> np.ndarray:
    """Curve direction at each point from its two nearest neighbours: ``(M, 2)`` -> ``(M,)`` angles.

    The direction is the vector from one neighbour to the other, as an angle in the geometry
    convention (counter-clockwise from x with y up), so it can be compared with closing axes.
    Needs M >= 3.
    """
    p = points.astype(np.float64)
    d2 = np.sum((p[:, None, :] - p[None, :, :]) ** 2, axis=-1)
    np.fill_diagonal(d2, np.inf)
    nearest = np.argpartition(d2, 1, axis=1)[:, :2]  # (M, 2)
    step = p[nearest[:, 1]] - p[nearest[:, 0]]
    return np.arctan2(-step[:, 1], step[:, 0])


def perpendicular_poses(points: np.ndarray, jitter: float, rng: np.random.Generator) -> np.ndarray:
    """Poses closing across the curve at each point: ``(M, 2)`` -> ``(M, 3)`` float32 [x, y, theta].

    ``theta`` is the closing axis (perpendicular to the local direction) plus N(0, jitter) noise.
    """
    theta = local_directions(points) + np.pi / 2 + rng.normal(0.0, jitter, len(points))
    return np.concatenate([points, wrap_angle(theta)[:, None]], axis=1).astype(np.float32)
