"""Every parameter of the candidate generator, in one frozen dataclass."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class CandidateConfig:
    """Parameters of segmentation and candidate generation (defaults tuned on Cornell, 640x480).

    Segmentation (``segment``):
      table_max_saturation, table_min_value: HSV (OpenCV scale, 0..255) bounds of the white-ish
        table; the table with the holes objects leave in it is the region of interest (Cornell's
        objects never touch the table's edge; the dark floor around it is excluded).
      hsv_saturation_delta, hsv_value_delta: a pixel is "not table colour" when its saturation or
        value differs from the table's median by more than these (0..255).
      saliency_width: the image is shrunk to this width before the spectral residual, as Hou & Zhang
        do (64 px): at that scale the object, not its texture, is what stands out.
      saliency_box, saliency_blur_sigma: the box filter on the log-amplitude (px) and the Gaussian on
        the squared back-transform (fraction of ``saliency_width``).
      saliency_factor: salient where the map exceeds this multiple of its mean over the table.
      background_dir: folder of empty-table images for the MOG2 cue, or ``None`` to leave that cue
        out (``cornell_background_dir`` finds Cornell's).
      mog2_var_threshold: MOG2's squared Mahalanobis threshold; high because backgrounds are not
        exactly aligned with scenes nor lit alike.
      grabcut_iterations: GrabCut rounds.
      grabcut_margin: pixels of context around the seeded foreground that GrabCut sees; cropping
        keeps GrabCut fast and its colour models local.
      min_object_area: a mask smaller than this (pixels) means no object was found.
      keep_component_fraction: of GrabCut's components overlapping the seeded object, those at
        least this fraction of the largest are kept (an object split by a thin part stays whole;
        specks go).
    Candidates:
      canny_low, canny_high: Canny hysteresis thresholds, for the 0/255 mask and the grey image.
      inner_edge_margin: image edges closer than this (px) to the mask's outline are left out.
      spacing: walking the points in order, one closer than this (px) to the previous kept point
        (paper: 4 on Cornell) or to any earlier kept point (no near-twins) is skipped.
      angle_jitter: standard deviation (rad) of the Gaussian noise on every angle (paper: 0.4).
      max_candidates: at most this many candidates per scene (a seeded random subset beyond it).
      uniform_count: how many poses ``UniformMaskSampler`` draws.
      default_opening: the gripper opening (px) a candidate is scored with when nothing better is
        known (the random-choice baseline): the median opening of Cornell's positive labels
        (32.5 px over folder 01's 474 finite positives).
    """

    table_max_saturation: int = 60
    table_min_value: int = 120
    hsv_saturation_delta: int = 30
    hsv_value_delta: int = 45
    saliency_width: int = 64
    saliency_box: int = 3
    saliency_blur_sigma: float = 0.04
    saliency_factor: float = 3.0
    background_dir: str | None = None
    mog2_var_threshold: float = 64.0
    grabcut_iterations: int = 5
    grabcut_margin: int = 30
    min_object_area: int = 80
    keep_component_fraction: float = 0.2
    canny_low: int = 50
    canny_high: int = 150
    inner_edge_margin: int = 3
    spacing: float = 4.0
    angle_jitter: float = 0.4
    max_candidates: int = 2000
    uniform_count: int = 300
    default_opening: float = 32.0

    def __post_init__(self):
        positive = {
            "saliency_width": self.saliency_width,
            "saliency_box": self.saliency_box,
            "saliency_blur_sigma": self.saliency_blur_sigma,
            "grabcut_iterations": self.grabcut_iterations,
            "min_object_area": self.min_object_area,
            "spacing": self.spacing,
            "max_candidates": self.max_candidates,
            "uniform_count": self.uniform_count,
            "default_opening": self.default_opening,
        }
        for name, value in positive.items():
            if not value > 0:
                raise ValueError(f"CandidateConfig.{name} must be > 0, got {value!r}")
        if self.angle_jitter < 0:
            raise ValueError(f"CandidateConfig.angle_jitter must be >= 0, got {self.angle_jitter!r}")
        if not 0 < self.keep_component_fraction <= 1:
            raise ValueError(
                f"CandidateConfig.keep_component_fraction must be in (0, 1], got {self.keep_component_fraction!r}"
            )
