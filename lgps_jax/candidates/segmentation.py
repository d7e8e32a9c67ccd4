"""Object mask of an RGB-D scene: cue votes seed GrabCut, then the main component(s) are kept."""

from __future__ import annotations

import cv2
import numpy as np

from lgps_jax.candidates import cues
from lgps_jax.candidates.background import load_backgrounds
from lgps_jax.candidates.config import CandidateConfig
from lgps_jax.candidates.errors import NoObjectError
from lgps_jax.candidates.inputs import check_rgbd


def vote_seeds(votes: np.ndarray, roi: np.ndarray) -> np.ndarray:
    """Cue votes -> GrabCut's four classes.

    Args:
      votes: ``(C, H, W)`` bool, one map per cue ("object here").
      roi: ``(H, W)`` bool; outside it everything is sure background.
    Returns:
      ``(H, W)`` uint8 of ``cv2.GC_*``: all cues agree -> sure FG / sure BG; they disagree -> the
      majority gives "probably object" / "probably background" (a tie leans to object, so GrabCut
      rather than one cue decides).
    """
    count = votes.sum(axis=0)
    n = votes.shape[0]
    seeds = np.where(2 * count >= n, cv2.GC_PR_FGD, cv2.GC_PR_BGD)
    seeds = np.where(count == n, cv2.GC_FGD, seeds)
    seeds = np.where((count == 0) | ~roi, cv2.GC_BGD, seeds)
    return seeds.astype(np.uint8)


def object_seed_component(seeds: np.ndarray, roi: np.ndarray) -> np.ndarray:
    """The seeded-object component most likely to be the object: ``(H, W)`` uint8 GC seeds -> ``(H, W)`` bool.

    Components (8-connected) of the "object" seeds are ranked first by lying inside the region of
    interest without touching its rim (an object on the table is a hole in it; the shadowed wall
    and the table's edges are not), then by their sure-FG pixels, then by area. Requires at least
    one object seed.
    """
    n, labels = cv2.connectedComponents(np.isin(seeds, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8))
    rim = ~(cv2.erode(roi.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=0) > 0)
    touches = np.bincount(labels[rim], minlength=n)[1:] > 0
    sure = np.bincount(labels[seeds == cv2.GC_FGD], minlength=n)[1:]
    area = np.bincount(labels.ravel(), minlength=n)[1:]
    best = 1 + int(np.lexsort((area, sure, ~touches))[-1])
    return labels == best


def focus_seeds(seeds: np.ndarray, component: np.ndarray) -> np.ndarray:
    """Object seeds outside the chosen component become "probably background": ``(H, W)`` uint8.

    Another region that won a cue (the wall, a shadow) must not enter the mask just because it
    lies in GrabCut's box.
    """
    elsewhere = ~component & np.isin(seeds, (cv2.GC_FGD, cv2.GC_PR_FGD))
    return np.where(elsewhere, cv2.GC_PR_BGD, seeds).astype(np.uint8)


def grabcut(rgb: np.ndarray, seeds: np.ndarray, component: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """GrabCut from seeds, run on the box around the seeded object plus ``grabcut_margin``.

    Args:
      rgb: ``(H, W, 3)`` uint8; seeds: ``(H, W)`` uint8 of ``cv2.GC_*``;
      component: ``(H, W)`` bool, the seeded object (not empty).
    Returns:
      ``(H, W)`` bool object mask.
    """
    ys, xs = np.nonzero(component)
    h, w = seeds.shape
    m = config.grabcut_margin
    y0, y1 = max(ys.min() - m, 0), min(ys.max() + 1 + m, h)
    x0, x1 = max(xs.min() - m, 0), min(xs.max() + 1 + m, w)
    crop = seeds[y0:y1, x0:x1].copy()
    # GrabCut fits one colour model per side: it needs both sides seeded in the crop.
    if not np.isin(crop, (cv2.GC_BGD, cv2.GC_PR_BGD)).any():
        crop[[0, -1], :] = cv2.GC_BGD
        crop[:, [0, -1]] = cv2.GC_BGD
    bgd_model = np.zeros((1, 65), np.float64)
    fgd_model = np.zeros((1, 65), np.float64)
    # GrabCut's colour models are OpenCV's BGR-agnostic GMMs; the channel order does not matter.
    # It seeds them from OpenCV's global RNG, so a mask depends on earlier calls
    # (experiments/RESULTS.md, Notes).
    cv2.grabCut(
        np.ascontiguousarray(rgb[y0:y1, x0:x1]), crop, None, bgd_model, fgd_model,
        config.grabcut_iterations, cv2.GC_INIT_WITH_MASK,
    )
    mask = np.zeros((h, w), bool)
    mask[y0:y1, x0:x1] = (crop == cv2.GC_FGD) | (crop == cv2.GC_PR_FGD)
    return mask


def keep_main_components(mask: np.ndarray, component: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """The object's part of GrabCut's mask, with small holes filled: ``(H, W)`` bool -> ``(H, W)`` bool.

    Kept: the components that overlap the seeded object ``component`` and are at least
    ``keep_component_fraction`` of the largest such one (an object split by a thin part stays
    whole; specks go). Holes of at least ``min_object_area`` (a mug's handle) stay: their rims
    are graspable edges.
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    overlaps = np.bincount(labels[component & mask], minlength=n)[1:] > 0
    if not overlaps.any():
        return np.zeros(mask.shape, bool)
    areas = np.where(overlaps, stats[1:, cv2.CC_STAT_AREA], 0)
    kept = np.isin(labels, 1 + np.flatnonzero(areas >= config.keep_component_fraction * areas.max()))
    n, labels, stats, _ = cv2.connectedComponentsWithStats((~kept).astype(np.uint8), connectivity=4)
    small_holes = 1 + np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] < config.min_object_area)
    return kept | np.isin(labels, small_holes)


def segment(rgb: np.ndarray, depth: np.ndarray, config: CandidateConfig | None = None) -> np.ndarray:
    """Object mask of one scene.

    Three cues vote, inside the table region (the white-ish table with the holes objects leave in
    it): colour (saturation/value unlike the table's), spectral-residual saliency, and a MOG2
    background model of ``config.background_dir`` (left out when it is ``None``). The votes seed
    GrabCut around the one seeded region most likely to be the object; of GrabCut's mask only the
    components overlapping that region are kept, and of those the ones not far smaller than the
    largest. Depth is validated but not used:
    Cornell's depth is not registered exactly with its RGB, so it blurs the outline.

    Args:
      rgb: ``(H, W, 3)`` uint8 RGB.
      depth: ``(H, W)`` float, finite.
      config: ``CandidateConfig()`` when ``None``.
    Returns:
      ``(H, W)`` bool.
    Raises:
      ValueError: bad shapes, dtypes, NaN depth, unreadable background images.
      NoObjectError: no cue finds anything, or the mask is smaller than ``config.min_object_area``.
    """
    config = CandidateConfig() if config is None else config
    rgb, depth = check_rgbd(rgb, depth)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    table, roi = cues.table_region(hsv, config)
    votes = [cues.colour_cue(hsv, table, config), cues.saliency_cue(rgb, roi, config)]
    if config.background_dir is not None:
        backgrounds = load_backgrounds(config.background_dir, rgb.shape[:2])
        votes.append(cues.background_cue(rgb, backgrounds, config))
    seeds = vote_seeds(np.stack(votes), roi)
    if not np.isin(seeds, (cv2.GC_FGD, cv2.GC_PR_FGD)).any():
        raise NoObjectError("no object found: no segmentation cue marks any pixel of the table as object")
    component = object_seed_component(seeds, roi)
    mask = keep_main_components(grabcut(rgb, focus_seeds(seeds, component), component, config), component, config)
    area = int(mask.sum())
    if area < config.min_object_area:
        raise NoObjectError(
            f"no object found: the object mask has {area} pixels, expected >= "
            f"config.min_object_area={config.min_object_area}"
        )
    return mask
