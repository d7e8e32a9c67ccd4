"""Grasp candidates from an RGB-D scene: segment the object, then grasp across its edges and skeleton.

``generate(rgb, depth)`` is the paper's generator (``EdgeSkeletonGenerator``); ``segment`` gives
the object mask it works on. Both raise ``NoObjectError`` (a ``ValueError``) when the scene shows
no object; callers running over a dataset catch it and skip the scene.
"""

from __future__ import annotations

import numpy as np

from lgps_jax.candidates.background import cornell_background_dir
from lgps_jax.candidates.config import CandidateConfig
from lgps_jax.candidates.errors import NoObjectError
from lgps_jax.candidates.generators import CandidateGenerator, EdgeSkeletonGenerator, UniformMaskSampler
from lgps_jax.candidates.segmentation import segment


def generate(rgb: np.ndarray, depth: np.ndarray, config: CandidateConfig | None = None, seed: int = 0) -> np.ndarray:
    """Grasp candidates of one scene: ``rgb (H, W, 3)`` uint8, ``depth (H, W)`` -> ``(N, 3)`` float32 [x, y, theta].

    ``theta`` is the closing axis in ``lgps_jax.geometry``'s convention. Raises ``NoObjectError``
    when no object is found and ``ValueError`` on bad input.

    ``seed`` draws the angle jitter; GrabCut's colour models come from OpenCV's process-wide RNG, so
    after other GrabCut calls in the same process a scene's candidates can differ slightly. Call
    ``cv2.setRNGSeed(0)`` first to get the candidates a fresh process gets (experiments/RESULTS.md,
    Notes).
    """
    return EdgeSkeletonGenerator(CandidateConfig() if config is None else config)(rgb, depth, seed)


__all__ = [
    "CandidateConfig",
    "CandidateGenerator",
    "EdgeSkeletonGenerator",
    "NoObjectError",
    "UniformMaskSampler",
    "cornell_background_dir",
    "generate",
    "segment",
]
