"""The segmentation cues: table region, table-colour difference, spectral-residual saliency, MOG2.

Each cue is a pure function of the image returning an ``(H, W)`` bool map ("object here").
"""

from __future__ import annotations

import cv2
import numpy as np

from lgps_jax.candidates.config import CandidateConfig


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool -> the same with every enclosed hole filled."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    filled = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def largest_component(mask: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool -> its largest 8-connected component (all False if ``mask`` is empty)."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros(mask.shape, bool)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def table_region(hsv: np.ndarray, config: CandidateConfig) -> tuple[np.ndarray, np.ndarray]:
    """The white-ish table and the region of interest: the table with the holes objects leave in it.

    Args:
      hsv: ``(H, W, 3)`` uint8 OpenCV HSV.
    Returns:
      ``(table, roi)``, both ``(H, W)`` bool. Without any table-coloured region both cover the
      whole image, so the other cues still decide alone.
    """
    s, v = hsv[..., 1], hsv[..., 2]
    table = largest_component((s <= config.table_max_saturation) & (v >= config.table_min_value))
    # A table that is mostly object is no table: the image is then one plain scene.
    if table.mean() < 0.1:
        full = np.ones(hsv.shape[:2], bool)
        return full, full
    return table, fill_holes(table)


def colour_cue(hsv: np.ndarray, table: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """Pixels whose saturation or value differs from the table's dominant (median) colour.

    Hue is left out: it is undefined on a white table.
    """
    s = hsv[..., 1].astype(np.int16)
    v = hsv[..., 2].astype(np.int16)
    s0 = np.median(s[table])
    v0 = np.median(v[table])
    return (np.abs(s - s0) > config.hsv_saturation_delta) | (np.abs(v - v0) > config.hsv_value_delta)


def spectral_residual(gray: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """Spectral-residual saliency (Hou & Zhang 2007) of ``(H, W)`` float32 -> ``(H, W)`` float32.

    Computed at ``config.saliency_width`` pixels wide and resized back.
    """
    h, w = gray.shape
    small_h = max(1, round(h * config.saliency_width / w))
    small = cv2.resize(gray, (config.saliency_width, small_h), interpolation=cv2.INTER_AREA)
    spectrum = np.fft.fft2(small)
    log_amplitude = np.log(np.abs(spectrum) + 1e-8).astype(np.float32)
    residual = log_amplitude - cv2.blur(log_amplitude, (config.saliency_box, config.saliency_box))
    back = np.fft.ifft2(np.exp(residual + 1j * np.angle(spectrum)))
    sigma = config.saliency_blur_sigma * config.saliency_width
    saliency = cv2.GaussianBlur((np.abs(back) ** 2).astype(np.float32), (0, 0), sigma)
    return cv2.resize(saliency, (w, h), interpolation=cv2.INTER_LINEAR)


def saliency_cue(rgb: np.ndarray, roi: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """Salient pixels inside the region of interest.

    The saliency map is computed on the ROI's bounding box with everything outside the ROI painted
    the ROI's median grey, so that the textured floor around the table does not steal the saliency.
    """
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0
    ys, xs = np.nonzero(roi)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    crop = np.where(roi[y0:y1, x0:x1], gray[y0:y1, x0:x1], np.median(gray[roi]))
    saliency = spectral_residual(crop.astype(np.float32), config)
    cue = np.zeros(roi.shape, bool)
    inside = roi[y0:y1, x0:x1]
    cue[y0:y1, x0:x1] = saliency > config.saliency_factor * saliency[inside].mean()
    return cue


def background_cue(rgb: np.ndarray, backgrounds: np.ndarray, config: CandidateConfig) -> np.ndarray:
    """Foreground of a MOG2 model fitted on empty-table images.

    Args:
      rgb: ``(H, W, 3)`` uint8.
      backgrounds: ``(B, H, W, 3)`` uint8 images of the empty table, B >= 1.
    Returns:
      ``(H, W)`` bool, shadows counted as background.
    """
    model = cv2.createBackgroundSubtractorMOG2(
        history=len(backgrounds), varThreshold=config.mog2_var_threshold, detectShadows=True
    )
    for image in backgrounds:
        model.apply(image, learningRate=-1)
    # learningRate=0: the scene is judged, never learnt.
    return model.apply(rgb, learningRate=0) == 255
