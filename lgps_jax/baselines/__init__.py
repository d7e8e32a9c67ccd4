"""GG-CNN and GR-ConvNet baselines, trained on the same few labels as LGPS.

``fit_and_predict`` is the entry point of the comparison; the modules underneath:
``config`` (:class:`BaselineConfig`), ``maps`` (target rendering, decoding), ``augment`` (crops,
rotation, zoom, input normalisation), ``ggcnn`` / ``grconvnet`` (the networks), ``train``
(vmapped jitted training with early stopping; its ``train`` is not re-exported here so that
``lgps_jax.baselines.train`` stays the module), ``fit`` (the LGPS protocol, prediction, fallback).
"""

from lgps_jax.baselines.config import WIDTH_SCALE, BaselineConfig
from lgps_jax.baselines.fit import Fitted, Labels, fallback_grasps, fit_and_predict, predict, stack_rgbd
from lgps_jax.baselines.train import Targets, TrainedBaselines, make_model

__all__ = [
    "WIDTH_SCALE",
    "BaselineConfig",
    "Fitted",
    "Labels",
    "Targets",
    "TrainedBaselines",
    "fallback_grasps",
    "fit_and_predict",
    "make_model",
    "predict",
    "stack_rgbd",
]
