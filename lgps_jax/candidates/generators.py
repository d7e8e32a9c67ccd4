"""Candidate generators: the protocol, the paper's edge/skeleton generator and a uniform baseline."""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from lgps_jax.candidates.angles import perpendicular_poses
from lgps_jax.candidates.config import CandidateConfig
from lgps_jax.candidates.inputs import check_rgbd
from lgps_jax.candidates.points import edge_points, skeleton_points, thin
from lgps_jax.candidates.segmentation import segment
from lgps_jax.geometry import wrap_angle


class CandidateGenerator(Protocol):
    """Anything that turns an RGB-D scene into grasp poses.

    ``rgb (H, W, 3)`` uint8, ``depth (H, W)`` float -> ``(N, 3)`` float32 [x, y, theta], theta the
    closing-axis angle of ``lgps_jax.geometry``; raises ``NoObjectError`` when there is no object.
    """

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, seed: int) -> np.ndarray: ...


def _cap(poses: np.ndarray, limit: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``limit`` rows of ``poses (N, 3)``: a random subset, in the original order."""
    if len(poses) <= limit:
        return poses
    return poses[np.sort(rng.choice(len(poses), limit, replace=False))]


def _curve_poses(points: np.ndarray, config: CandidateConfig, rng: np.random.Generator) -> np.ndarray:
    """Thinned, perpendicular poses along one family of curves ``(M, 2)`` -> ``(N, 3)``."""
    kept = points[thin(points, config.spacing)]
    # Two neighbours are needed for a direction; a curve family of fewer points gives nothing.
    if len(kept) < 3:
        return np.zeros((0, 3), np.float32)
    return perpendicular_poses(kept, config.angle_jitter, rng)


@dataclasses.dataclass(frozen=True)
class EdgeSkeletonGenerator:
    """The paper's generator: grasps across the object's Canny edges and across its skeleton.

    Edge points (the mask's outline, then the image's edges inside the mask) and skeleton points
    are walked separately, each in its own order, with ``config.spacing``. Each kept point's
    direction comes from its two nearest kept neighbours of the same family: they span about two
    spacings, so directions are not quantised to the 8 pixel directions. Edge poses come first,
    then skeleton poses.
    """

    config: CandidateConfig = dataclasses.field(default_factory=CandidateConfig)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, seed: int = 0) -> np.ndarray:
        rgb, depth = check_rgbd(rgb, depth)
        mask = segment(rgb, depth, self.config)
        rng = np.random.default_rng(seed)
        poses = np.concatenate(
            [
                _curve_poses(edge_points(rgb, mask, self.config), self.config, rng),
                _curve_poses(skeleton_points(mask), self.config, rng),
            ]
        )
        return _cap(poses, self.config.max_candidates, rng)


@dataclasses.dataclass(frozen=True)
class UniformMaskSampler:
    """Baseline: ``config.uniform_count`` poses uniform over the mask's pixels, angles uniform."""

    config: CandidateConfig = dataclasses.field(default_factory=CandidateConfig)

    def __call__(self, rgb: np.ndarray, depth: np.ndarray, seed: int = 0) -> np.ndarray:
        mask = segment(rgb, depth, self.config)
        rng = np.random.default_rng(seed)
        ys, xs = np.nonzero(mask)
        pick = rng.integers(0, len(xs), self.config.uniform_count)
        # Uniform within each chosen pixel, so the density is uniform over the mask's area.
        xy = np.stack([xs[pick], ys[pick]], axis=1) + rng.uniform(-0.5, 0.5, (self.config.uniform_count, 2))
        theta = wrap_angle(rng.uniform(-np.pi / 2, np.pi / 2, self.config.uniform_count))
        return np.concatenate([xy, theta[:, None]], axis=1).astype(np.float32)
