"""The one configuration type of the GG-CNN / GR-ConvNet baselines."""

from __future__ import annotations

import dataclasses
from typing import Literal

# Both papers store the opening as ``min(width, 150) / 150`` in the width map (GG-CNN's
# ``cornell_data``: ``np.clip(width_img, 0.0, 150.0) / 150.0``), and multiply by 150 to decode.
WIDTH_SCALE = 150.0

# Total stride of each network: the input side must be a multiple of it.
_STRIDE = {"ggcnn": 12, "grconvnet": 4}


@dataclasses.dataclass(frozen=True)
class BaselineConfig:
    """Architecture, augmentation, training and decoding settings of one baseline.

    Use :meth:`ggcnn` / :meth:`grconvnet` for each paper's own settings; override fields there.

    Attributes:
      arch: ``"ggcnn"`` (Morrison et al. 2018, depth only) or ``"grconvnet"`` (Kumra et al. 2020, RGB-D).
      input_size: side of the square network input, in pixels (the crop taken from the scene).
      channels: GR-ConvNet's ``channel_size`` (32 in the paper; the encoder has c, 2c, 4c);
        ignored by GG-CNN, whose filter counts (32, 16, 8) are fixed by its paper.
      n_residual: GR-ConvNet's residual blocks (5 in the paper).
      loss: per-map loss, summed over the four maps: GG-CNN uses MSE, GR-ConvNet smooth L1.
      steps: maximal training steps.
      batch: images per step.
      lr: Adam learning rate (1e-3 in both papers).
      eval_every: steps between two validation losses (early stopping).
      patience: validations without improvement before a run stops (keeps its best weights).
      n_folds: the chosen positives are split this many ways; one fold validates (LGPS protocol).
      rotate: random quarter turns (0, 90, 180, 270 degrees), as both papers do on Cornell.
      zoom_range: random zoom factor; the crop's central ``zoom * input_size`` square is scaled
        up to the input size (``(0.5, 1.0)`` in both papers; ``(1, 1)`` turns zoom off).
      q_sigma, angle_sigma, width_sigma: Gaussian filters applied to the output maps before
        decoding (2, 2, 1 pixels in both papers' ``post_process_output``).
      fallback_width: opening (pixels) of the grasp returned when there is nothing to learn from.
      compute_dtype: the convolutions' arithmetic: ``"float32"`` or ``"bfloat16"`` (mixed precision:
        weights, batch norm, loss and Adam stay float32; only the convolutions' inputs and kernels
        are cast, where the H100's tensor cores run bf16 at twice the TF32 rate).
      vmap_runs: train / evaluate the runs of one call vmapped (True) or one after the other
        (False, the default: XLA makes a vmap over weights grouped convolutions, measured slower
        on the 2-core CPU, 2.9-6.6x, and on an H100, 2.3-6.7x; ``baselines_sanity.py --bench``).
    """

    arch: Literal["ggcnn", "grconvnet"] = "grconvnet"
    input_size: int = 224
    channels: int = 32
    n_residual: int = 5
    loss: Literal["mse", "smooth_l1"] = "smooth_l1"
    steps: int = 1000
    batch: int = 8
    lr: float = 1e-3
    eval_every: int = 50
    patience: int = 5
    n_folds: int = 5
    rotate: bool = True
    zoom_range: tuple[float, float] = (0.5, 1.0)
    q_sigma: float = 2.0
    angle_sigma: float = 2.0
    width_sigma: float = 1.0
    fallback_width: float = 60.0
    compute_dtype: Literal["float32", "bfloat16"] = "float32"
    vmap_runs: bool = False

    def __post_init__(self):
        if self.arch not in _STRIDE:
            raise ValueError(f"BaselineConfig.arch: got {self.arch!r}; expected 'ggcnn' or 'grconvnet'")
        stride = _STRIDE[self.arch]
        if self.input_size <= 0 or self.input_size % stride:
            raise ValueError(
                f"BaselineConfig.input_size: got {self.input_size} for {self.arch}; expected a positive "
                f"multiple of {stride} (the network's total stride)"
            )
        if self.loss not in ("mse", "smooth_l1"):
            raise ValueError(f"BaselineConfig.loss: got {self.loss!r}; expected 'mse' or 'smooth_l1'")
        for name in ("channels", "steps", "batch", "eval_every", "patience", "n_folds"):
            if getattr(self, name) < 1:
                raise ValueError(f"BaselineConfig.{name}: got {getattr(self, name)}; expected >= 1")
        if self.compute_dtype not in ("float32", "bfloat16"):
            raise ValueError(
                f"BaselineConfig.compute_dtype: got {self.compute_dtype!r}; expected 'float32' or 'bfloat16'"
            )
        low, high = self.zoom_range
        if not 0 < low <= high <= 1:
            raise ValueError(f"BaselineConfig.zoom_range: got {self.zoom_range}; expected 0 < low <= high <= 1")

    @property
    def in_channels(self) -> int:
        """Input channels: depth for GG-CNN, depth + RGB for GR-ConvNet."""
        return 1 if self.arch == "ggcnn" else 4

    @classmethod
    def ggcnn(cls, **overrides) -> BaselineConfig:
        """GG-CNN's settings: 300x300 depth input, MSE loss."""
        return cls(**{"arch": "ggcnn", "input_size": 300, "loss": "mse", **overrides})

    @classmethod
    def grconvnet(cls, **overrides) -> BaselineConfig:
        """GR-ConvNet's settings: 224x224 RGB-D input, smooth L1 loss, 32 channels, 5 residual blocks."""
        return cls(**{"arch": "grconvnet", "input_size": 224, "loss": "smooth_l1", **overrides})
