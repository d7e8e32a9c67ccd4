"""The LGPS comparison protocol for GG-CNN / GR-ConvNet: fit on a few chosen labels, predict one grasp per test scene.

Per run (one budget x replicate): the chosen labels' positives are shuffled and split
``config.n_folds`` ways; the network trains on the other folds and early-stops on the first one's
validation loss. Negative labels are not used (both papers train on positives only: every pixel
outside a drawn positive is quality 0). A scene's targets hold only its chosen positives.
With one positive there is nothing to validate on: the run trains for ``config.steps``.

Fallback, when a run has no positive label (budget 0, or only negatives chosen): no network is
trained and every test scene gets the grasp at the image centre with angle 0, opening
``config.fallback_width`` and the default jaw, i.e. a fixed uninformed guess.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.baselines.augment import crop_transform, network_input, warp
from lgps_jax.baselines.config import BaselineConfig
from lgps_jax.baselines.maps import decode
from lgps_jax.baselines.train import Targets, TrainedBaselines, apply, runs_in_parallel, take_run, train
from lgps_jax.geometry import DEFAULT_HEIGHT


class Fitted(NamedTuple):
    """``grasp (R, T, 5)`` per run and test scene; ``best_step (R,)`` the training step of each run's
    kept weights (-1 for a run that trained nothing: the fallback guess)."""

    grasp: np.ndarray
    best_step: np.ndarray


class Labels(NamedTuple):
    """The labels one run may learn from: ``scene (L,)`` int index into the training scenes,
    ``grasp (L, 5)`` in that scene's image coordinates, ``positive (L,)`` bool."""

    scene: np.ndarray
    grasp: np.ndarray
    positive: np.ndarray


def stack_rgbd(rgb, depth, name: str = "scenes"):
    """``(S, H, W, 3)`` uint8 + ``(S, H, W)`` depth -> ``(S, H, W, 4)`` float32 [r, g, b, depth], checked."""
    rgb, depth = np.asarray(rgb), np.asarray(depth)
    if rgb.ndim != 4 or rgb.shape[-1] != 3 or depth.shape != rgb.shape[:3]:
        raise ValueError(
            f"{name}: expected rgb (S, H, W, 3) and depth (S, H, W) of matching size, got {rgb.shape} and {depth.shape}"
        )
    bad = ~np.isfinite(depth).all(axis=(1, 2))
    if bad.any():
        index = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"{name}: depth of scene {index} has {int((~np.isfinite(depth[index])).sum())} non-finite values; "
            "expected finite depth (inpaint NaNs first, as the Cornell loader does)"
        )
    return np.concatenate([rgb.astype(np.float32), depth[..., None].astype(np.float32)], axis=-1)


def _predict_rows(config: BaselineConfig, graphdef, params, stats, images, centres):
    """Grasps ``(B, 5)`` of one run on scenes ``(B, H, W, 4)`` cropped around ``centres (B, 2)``."""
    shape = images.shape[1:3]
    transforms = jax.vmap(lambda c: crop_transform(c, 0.0, 1.0, shape, config.input_size))(centres)
    crops = jax.vmap(lambda image, t: warp(image, t, config.input_size))(images, transforms)
    inputs = jax.vmap(functools.partial(network_input, config))(crops)
    maps, _ = apply(graphdef, params, stats, inputs, train=False)
    return jax.vmap(functools.partial(decode, config))(maps, transforms)


_predict_one = jax.jit(_predict_rows, static_argnames=("config", "graphdef"))
_predict_all = jax.jit(jax.vmap(_predict_rows, in_axes=(None, None, 0, 0, None, None)), static_argnames=("config", "graphdef"))


def predict(trained: TrainedBaselines, images, centres=None):
    """Grasps ``(R, T, 5)`` of every trained run on scenes ``(T, H, W, 4)`` [r, g, b, depth].

    Each scene is cropped to the input size around ``centres (T, 2)`` (x, y), by default the image
    centre: the test labels are unknown here (both papers centre test crops on the labels).
    """
    images = jnp.asarray(images, jnp.float32)
    if centres is None:
        centres = jnp.broadcast_to(jnp.array([images.shape[2] / 2, images.shape[1] / 2]), (images.shape[0], 2))
    centres = jnp.asarray(centres, jnp.float32)
    if centres.shape != (images.shape[0], 2):
        raise ValueError(f"predict: centres must be ({images.shape[0]}, 2) (x, y), got {centres.shape}")
    config, graphdef = trained.config, trained.graphdef
    n_runs = trained.best_step.shape[0]
    chunks = []
    for start in range(0, images.shape[0], config.batch):
        rows = (images[start : start + config.batch], centres[start : start + config.batch])
        if runs_in_parallel(config):
            chunks.append(np.asarray(_predict_all(config, graphdef, trained.params, trained.stats, *rows)))
        else:
            chunks.append(np.stack([
                np.asarray(_predict_one(config, graphdef, *take_run((trained.params, trained.stats), r), *rows))
                for r in range(n_runs)
            ]))
    return np.concatenate(chunks, axis=1)


def fallback_grasps(config: BaselineConfig, image_shape: tuple[int, int], n_test: int):
    """The no-label guess ``(n_test, 5)``: image centre, angle 0, ``config.fallback_width``."""
    height, width = image_shape
    grasp = np.array([width / 2, height / 2, 0.0, config.fallback_width, DEFAULT_HEIGHT], np.float32)
    return np.tile(grasp, (n_test, 1))


def checked_labels(labels: Labels, n_scenes: int, caller: str, run: int, positives_only: bool = False):
    """``(scene (L,), grasp (L, 5), positive (L,))`` of one run's :class:`Labels`, flattened and checked.

    ``caller`` (e.g. ``"fit_and_predict"``) and ``run`` name the labels in the errors. With
    ``positives_only`` only the positive labels are returned and need finite grasps (a method that
    ignores negatives does not reject them).
    """
    scene = np.asarray(labels.scene).reshape(-1)
    grasp = np.asarray(labels.grasp, np.float32).reshape(-1, 5)
    positive = np.asarray(labels.positive, bool).reshape(-1)
    if not len(scene) == len(grasp) == len(positive):
        raise ValueError(
            f"{caller}: labels of run {run} have {len(scene)} scenes, {len(grasp)} grasps, "
            f"{len(positive)} flags; expected one each per label"
        )
    outside = scene[(scene < 0) | (scene >= n_scenes)]
    if len(outside):
        raise ValueError(f"{caller}: run {run} labels scene index {int(outside[0])}; expected 0 <= index < {n_scenes}")
    if positives_only:
        scene, grasp, positive = scene[positive], grasp[positive], positive[positive]
    if not np.isfinite(grasp).all():
        raise ValueError(f"{caller}: run {run} has non-finite {'positive ' if positives_only else ''}grasps "
                         f"{grasp[~np.isfinite(grasp).all(1)].tolist()}; expected finite [x, y, theta, width, height]")
    return scene, grasp, positive


def _split_positives(config: BaselineConfig, labels: Labels, n_scenes: int, seed: int, run: int):
    """``(train, val)`` (scene ``(n,)``, grasps ``(n, 5)``) of one run's positives, checked."""
    scene, grasp, _ = checked_labels(labels, n_scenes, "fit_and_predict", run, positives_only=True)
    order = np.random.default_rng([seed, run]).permutation(len(scene))
    scene, grasp = scene[order], grasp[order]
    n_folds = min(config.n_folds, len(scene))
    held = (np.arange(len(scene)) % n_folds == 0) if n_folds >= 2 else np.zeros(len(scene), bool)
    return (scene[~held], grasp[~held]), (scene[held], grasp[held])


def _pack(groups: Sequence[tuple[np.ndarray, np.ndarray]], index_of: dict[int, int], n_rows: int, n_per_row: int) -> Targets:
    """Pads each run's (scene, grasp) labels into one row per scene: :class:`Targets` ``(R, n_rows, n_per_row, ...)``."""
    scene = np.zeros((len(groups), n_rows), np.int32)
    grasps = np.zeros((len(groups), n_rows, n_per_row, 5), np.float32)
    mask = np.zeros((len(groups), n_rows, n_per_row), bool)
    for r, (scenes, run_grasps) in enumerate(groups):
        for row, s in enumerate(np.unique(scenes)):
            mine = run_grasps[scenes == s]
            scene[r, row] = index_of[int(s)]
            grasps[r, row, : len(mine)] = mine
            mask[r, row, : len(mine)] = True
    return Targets(jnp.asarray(scene), jnp.asarray(grasps), jnp.asarray(mask))


def _row_sizes(groups):
    rows = [len(np.unique(s)) for s, _ in groups]
    per_row = [np.unique(s, return_counts=True)[1].max() for s, _ in groups if len(s)]
    return max(rows + [1]), max(per_row + [1])


def fit_and_predict(
    config: BaselineConfig,
    train_rgb,
    train_depth,
    labels: Sequence[Labels],
    test_rgb,
    test_depth,
    seed: int,
    test_centres=None,
) -> Fitted:
    """Trains one network per label set (all in one vmapped call) and predicts a grasp per test scene.

    Args:
      train_rgb, train_depth: training scenes ``(S, H, W, 3)`` uint8 and ``(S, H, W)`` float32.
      labels: one :class:`Labels` per run (e.g. per budget x replicate), indexing those scenes.
      test_rgb, test_depth: test scenes ``(T, H', W', 3)``, ``(T, H', W')``.
      seed: fixes folds, initial weights and augmentation.
      test_centres: optional ``(T, 2)`` (x, y) crop centres for the test scenes (default: image centre).

    Returns:
      :class:`Fitted`: ``grasp (len(labels), T, 5)`` float32 [x, y, theta, width, DEFAULT_HEIGHT] in
      test-image pixels, ``best_step (len(labels),)``.
    """
    train_images = stack_rgbd(train_rgb, train_depth, "fit_and_predict: training scenes")
    test_images = stack_rgbd(test_rgb, test_depth, "fit_and_predict: test scenes")
    splits = [_split_positives(config, run_labels, len(train_images), seed, r) for r, run_labels in enumerate(labels)]
    out = np.stack([fallback_grasps(config, test_images.shape[1:3], len(test_images))] * len(labels)) if labels else np.zeros(
        (0, len(test_images), 5), np.float32
    )
    best_step = np.full(len(labels), -1)
    learning = [r for r, (tr, _) in enumerate(splits) if len(tr[0])]
    if not learning:
        return Fitted(out, best_step)
    train_groups = [splits[r][0] for r in learning]
    val_groups = [splits[r][1] for r in learning]
    used = sorted({int(x) for scenes, _ in train_groups + val_groups for x in scenes})
    index_of = {s: i for i, s in enumerate(used)}
    n_train_rows, n_val_rows = _row_sizes(train_groups)[0], _row_sizes(val_groups)[0]
    per_row = max(_row_sizes(train_groups)[1], _row_sizes(val_groups)[1])
    trained = train(
        config,
        train_images[used],
        _pack(train_groups, index_of, n_train_rows, per_row),
        _pack(val_groups, index_of, n_val_rows, per_row),
        jax.random.key(seed),
    )
    out[learning] = predict(trained, test_images, test_centres)
    best_step[learning] = trained.best_step
    return Fitted(out, best_step)
