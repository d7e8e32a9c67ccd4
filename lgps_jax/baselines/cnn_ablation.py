"""Ours-CNN, the paper's second ablation: a CNN classifier on the labeled patches (no VAE, no GP).

The network is the VAE encoder's convolution stack and dense layer (``lgps_jax.vae.Encoder.features``)
with a one-logit head, trained from scratch on the chosen labels only (positive = 1, negative = 0)
with binary cross-entropy and Adam. The protocol is the GG-CNN / GR-ConvNet one
(``lgps_jax.baselines.fit``): per run the labels are shuffled and split ``config.n_folds`` ways, the
first fold validates and early-stops on its loss; with one label there is no fold to validate on and
the run trains for ``config.steps``. It selects as LGPS does: the highest-scoring candidate of a
scene (ties broken at random by ``lgps_jax.select.choose``; a run without labels scores every
candidate 0, i.e. random choice), with the mean opening of the run's positives
(``config.default_opening`` without positives) and the default jaw height.

Patches are the ones LGPS encodes (``lgps_jax.patches``): training patches are cut inside the jitted
step from the stack of the used scenes (``lgps_jax.patches.extract_stack_patches``) at label poses
jittered by a small shift, a small rotation and a half turn (a parallel-jaw grasp is symmetric),
so no patch cache is needed. Runs are looped over unless ``config.vmap_runs``, as for the other
baselines (XLA makes grouped convolutions of a vmap over weights, slower on CPU and GPU alike).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from lgps_jax.baselines.early_stopping import train_early_stopped
from lgps_jax.baselines.fit import Labels, checked_labels, stack_rgbd
from lgps_jax.baselines.train import runs_in_parallel, take_run
from lgps_jax.geometry import DEFAULT_HEIGHT
from lgps_jax.gp import GPConfig
from lgps_jax.patches import PatchConfig, extract_patches, extract_stack_patches, make_image7
from lgps_jax.select import choose
from lgps_jax.vae import Encoder, VAEConfig


@dataclasses.dataclass(frozen=True)
class CNNConfig:
    """Architecture, training and selection settings of Ours-CNN.

    Attributes:
      vae: the encoder architecture (``patch_size`` must equal ``patch.size``).
      patch: how patches are cut (the same as the VAE's, so both methods see the same pixels).
      steps, batch, lr: maximal Adam steps, patches per step, learning rate.
      eval_every, patience, n_folds: early stopping on the held-out fold, as ``BaselineConfig``.
      shift: training poses move by up to this many image pixels in x and y (uniform).
      rotation: training poses turn by up to this many radians (uniform).
      half_turn: also turn training poses by pi half of the time.
      default_opening: opening (pixels) of a run without positive labels (LGPS's default).
      score_batch: patches per validation / scoring call (candidates are padded to a multiple).
      vmap_runs: vmap runs (True) or loop over them (False, the default; see ``BaselineConfig``).
    """

    vae: VAEConfig = VAEConfig()
    patch: PatchConfig = PatchConfig()
    steps: int = 1000
    batch: int = 64
    lr: float = 1e-3
    eval_every: int = 50
    patience: int = 5
    n_folds: int = 5
    shift: float = 4.0
    rotation: float = 0.1
    half_turn: bool = True
    default_opening: float = GPConfig.default_opening
    score_batch: int = 256
    vmap_runs: bool = False

    def __post_init__(self):
        if self.vae.patch_size != self.patch.size:
            raise ValueError(
                f"CNNConfig: vae.patch_size is {self.vae.patch_size} but patch.size is {self.patch.size}; "
                "expected the network's input side to be the patch side"
            )
        for name in ("steps", "batch", "eval_every", "patience", "n_folds", "score_batch"):
            if getattr(self, name) < 1:
                raise ValueError(f"CNNConfig.{name}: got {getattr(self, name)}; expected >= 1")
        if self.shift < 0 or self.rotation < 0:
            raise ValueError(f"CNNConfig: shift {self.shift} and rotation {self.rotation}; expected >= 0")


class PatchClassifier(nnx.Module):
    """Patches ``(N, P, P, C)`` -> logits ``(N,)`` that the expert labels the grasp correct."""

    def __init__(self, config: VAEConfig, *, rngs: nnx.Rngs):
        self.encoder = Encoder(config, rngs=rngs)
        self.head = nnx.Linear(config.hidden, 1, rngs=rngs)

    def __call__(self, x: jax.Array) -> jax.Array:
        return self.head(self.encoder.features(x))[:, 0]


class PoseLabels(NamedTuple):
    """Padded labels of one run (leading ``(R,)`` when batched): ``scene (N,)`` int32 index into the
    stack of scene images, ``pose (N, 3)`` [x, y, theta], ``y (N,)`` float32 1 = positive, ``mask (N,)``
    bool."""

    scene: jax.Array
    pose: jax.Array
    y: jax.Array
    mask: jax.Array


@dataclasses.dataclass(frozen=True)
class TrainedClassifiers:
    """Best weights of ``R`` runs (``params`` with a leading ``(R,)``); ``train_loss``, ``val_history``
    ``(E, R)`` per validation (NaN without a validation fold); ``best_step (R,)``."""

    config: CNNConfig
    graphdef: nnx.GraphDef
    params: nnx.State
    train_loss: np.ndarray
    val_history: np.ndarray
    best_step: np.ndarray


class Selections(NamedTuple):
    """``grasp (R, T, 5)`` chosen per run and test scene, ``score (R, T)`` its logit (0 without labels),
    ``best_step (R,)`` the training step of each run's kept weights (-1 without labels)."""

    grasp: np.ndarray
    score: np.ndarray
    best_step: np.ndarray


def _jitter(config: CNNConfig, pose, key):
    """Poses ``(B, 3)`` moved by the training augmentation."""
    k_shift, k_turn, k_half = jax.random.split(key, 3)
    b = pose.shape[0]
    shift = jax.random.uniform(k_shift, (b, 2), minval=-config.shift, maxval=config.shift)
    turn = jax.random.uniform(k_turn, (b,), minval=-config.rotation, maxval=config.rotation)
    if config.half_turn:
        turn = turn + jnp.pi * jax.random.bernoulli(k_half, 0.5, (b,))
    return pose + jnp.concatenate([shift, turn[:, None]], axis=1)


def _train_step(config: CNNConfig, graphdef, images, labels: PoseLabels, carry, key):
    """One Adam step of one run: ``carry`` = (params, opt_state) -> (carry, loss ``()``)."""
    params, opt_state = carry
    k_pick, k_aug = jax.random.split(key)
    rows = jax.random.choice(k_pick, labels.mask.shape[0], (config.batch,), p=labels.mask / labels.mask.sum())
    pose = _jitter(config, labels.pose[rows], k_aug)
    patches = extract_stack_patches(images, labels.scene[rows], pose, config.patch)

    def loss_fn(p):
        return optax.sigmoid_binary_cross_entropy(nnx.merge(graphdef, p)(patches), labels.y[rows]).mean()

    loss, grads = jax.value_and_grad(loss_fn)(params)
    updates, opt_state = optax.adam(config.lr).update(grads, opt_state, params)
    return (optax.apply_updates(params, updates), opt_state), loss


def _loss_sum(config: CNNConfig, graphdef, images, labels: PoseLabels, params):
    """Summed un-augmented loss ``()`` of one run over its unmasked labels (one chunk)."""
    patches = extract_stack_patches(images, labels.scene, labels.pose, config.patch)
    losses = optax.sigmoid_binary_cross_entropy(nnx.merge(graphdef, params)(patches), labels.y)
    return jnp.sum(jnp.where(labels.mask, losses, 0.0))


def _logits(graphdef, params, patches):
    return nnx.merge(graphdef, params)(patches)


_STATIC = ("config", "graphdef")
_step_one = jax.jit(_train_step, static_argnames=_STATIC)
_step_all = jax.jit(jax.vmap(_train_step, in_axes=(None, None, None, 0, 0, 0)), static_argnames=_STATIC)
_loss_one = jax.jit(_loss_sum, static_argnames=_STATIC)
_loss_all = jax.jit(jax.vmap(_loss_sum, in_axes=(None, None, None, 0, 0)), static_argnames=_STATIC)
_logits_one = jax.jit(_logits, static_argnames="graphdef")
_logits_all = jax.jit(jax.vmap(_logits, in_axes=(None, 0, None)), static_argnames="graphdef")
_choose_all = jax.jit(jax.vmap(choose, in_axes=(0, None, 0)))


def validation_loss(config: CNNConfig, graphdef, images, labels: PoseLabels, params) -> np.ndarray:
    """Mean loss ``(R,)`` of every run over its validation labels ``(R, V)``; NaN where a run has none."""
    n = labels.mask.shape[1]
    padded = -(-n // config.score_batch) * config.score_batch
    labels = jax.tree.map(lambda a: jnp.pad(a, [(0, 0), (0, padded - n)] + [(0, 0)] * (a.ndim - 2)), labels)
    total = np.zeros(labels.mask.shape[0])
    for start in range(0, padded, config.score_batch):
        chunk = jax.tree.map(lambda a: a[:, start : start + config.score_batch], labels)
        if runs_in_parallel(config):
            total += np.asarray(_loss_all(config, graphdef, images, chunk, params))
        else:
            total += np.array([float(_loss_one(config, graphdef, images, take_run(chunk, r),
                                               take_run(params, r))) for r in range(len(total))])
    count = np.asarray(labels.mask).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / count, np.nan)


@partial(jax.jit, static_argnums=0)
def _init_run(vae_config: VAEConfig, key: jax.Array) -> nnx.State:
    """One run's classifier weights, as eagerly bit for bit; one compile per config (eagerly every
    initialiser's shape compiles on its own)."""
    return nnx.as_pure(nnx.split(PatchClassifier(vae_config, rngs=nnx.Rngs(key)))[1])


def train_classifiers(config: CNNConfig, images, train_labels: PoseLabels, val_labels: PoseLabels,
                      key) -> TrainedClassifiers:
    """Trains ``R`` classifiers, each on its ``train_labels``, early-stopped on its ``val_labels``.

    Args:
      images: the scenes' ``make_image7`` images ``(S, H, W, 7)``, indexed by the labels' ``scene``.
      train_labels, val_labels: :class:`PoseLabels` with a leading run axis ``(R, N)``. A run whose
        validation labels are all masked trains for all steps and keeps its last weights.
      key: PRNG key; run ``r`` gets its own initialisation and augmentation stream.
    """
    empty = ~np.asarray(train_labels.mask).any(axis=1)
    if empty.any():
        raise ValueError(f"train_classifiers: runs {np.flatnonzero(empty).tolist()} have no label to train on")
    n_runs = train_labels.mask.shape[0]
    parallel = runs_in_parallel(config)
    key_init, key_train = jax.random.split(key)
    graphdef = nnx.split(PatchClassifier(config.vae, rngs=nnx.Rngs(0)))[0]
    carries = []
    for k in jax.random.split(key_init, n_runs):
        params = _init_run(config.vae, k)
        carries.append((params, optax.adam(config.lr).init(params)))
    run_labels = [] if parallel else [take_run(train_labels, r) for r in range(n_runs)]
    stopped = train_early_stopped(
        config,
        carries,
        step_all=lambda carry, keys: _step_all(config, graphdef, images, train_labels, carry, keys),
        step_one=lambda r, carry, k: _step_one(config, graphdef, images, run_labels[r], carry, k),
        evaluated=lambda carry: carry[0],
        validate=lambda params: validation_loss(config, graphdef, images, val_labels, params),
        has_val=np.asarray(val_labels.mask).any(axis=1),
        parallel=parallel,
        key=key_train,
    )
    return TrainedClassifiers(config, graphdef, stopped.best, stopped.train_loss, stopped.val_history,
                              stopped.best_step)


def score_candidates(trained: TrainedClassifiers, image7, candidates) -> np.ndarray:
    """Logits ``(R, C)`` of every run for ``candidates (C, 3)`` on one scene image ``(H, W, 7)``."""
    config = trained.config
    n = len(candidates)
    padded = np.zeros((-(-n // config.score_batch) * config.score_batch, 3), np.float32)
    padded[:n] = np.asarray(candidates, np.float32)[:, :3]
    n_runs = trained.best_step.shape[0]
    chunks = []
    for start in range(0, len(padded), config.score_batch):
        patches = extract_patches(image7, jnp.asarray(padded[start : start + config.score_batch]), config.patch)
        if runs_in_parallel(config):
            chunks.append(np.asarray(_logits_all(trained.graphdef, trained.params, patches)))
        else:
            chunks.append(np.stack([np.asarray(_logits_one(trained.graphdef, take_run(trained.params, r), patches))
                                    for r in range(n_runs)]))
    return np.concatenate(chunks, axis=1)[:, :n]


def split_labels(config: CNNConfig, n_labels: int, seed: int, run: int) -> tuple[np.ndarray, np.ndarray]:
    """``(train, val)`` label indices of one run: shuffled, every ``n_folds``-th one validates."""
    order = np.random.default_rng([seed, run]).permutation(n_labels)
    n_folds = min(config.n_folds, n_labels)
    held = (np.arange(n_labels) % n_folds == 0) if n_folds >= 2 else np.zeros(n_labels, bool)
    return order[~held], order[held]


def _pose_labels(rows: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], index_of: dict[int, int]) -> PoseLabels:
    """Pads each run's (scene, grasp, positive) rows into :class:`PoseLabels` ``(R, N)``."""
    n = max([1] + [len(s) for s, _, _ in rows])
    out = PoseLabels(np.zeros((len(rows), n), np.int32), np.zeros((len(rows), n, 3), np.float32),
                     np.zeros((len(rows), n), np.float32), np.zeros((len(rows), n), bool))
    for r, (scene, grasp, positive) in enumerate(rows):
        k = len(scene)
        out.scene[r, :k] = [index_of[int(s)] for s in scene]
        out.pose[r, :k], out.y[r, :k], out.mask[r, :k] = grasp[:, :3], positive, True
    return PoseLabels(*(jnp.asarray(a) for a in out))


def fit_and_select(
    config: CNNConfig,
    train_rgb,
    train_depth,
    labels: Sequence[Labels],
    test_rgb,
    test_depth,
    test_candidates: Sequence[np.ndarray],
    seed: int,
) -> Selections:
    """Trains one classifier per label set and selects one candidate per test scene with each.

    Args:
      train_rgb, train_depth: training scenes ``(S, H, W, 3)`` uint8 and ``(S, H, W)`` float32.
      labels: one ``lgps_jax.baselines.Labels`` per run, indexing those scenes.
      test_rgb, test_depth: test scenes ``(T, H', W', 3)``, ``(T, H', W')``.
      test_candidates: per test scene ``(C_t, 3)`` [x, y, theta] candidates (``C_t >= 1``).
      seed: fixes folds, initial weights, augmentation and tie breaking.

    Returns:
      :class:`Selections`: ``grasp (len(labels), T, 5)`` [x, y, theta, opening, DEFAULT_HEIGHT], ``score``,
      ``best_step``.
    """
    train_images = stack_rgbd(train_rgb, train_depth, "fit_and_select: training scenes")
    stack_rgbd(test_rgb, test_depth, "fit_and_select: test scenes")
    if len(test_candidates) != len(test_rgb):
        raise ValueError(f"fit_and_select: {len(test_candidates)} candidate arrays for {len(test_rgb)} test scenes; "
                         "expected one per test scene")
    for t, c in enumerate(test_candidates):
        c = np.asarray(c)
        if c.ndim != 2 or c.shape[1] not in (3, 5) or len(c) == 0:
            raise ValueError(f"fit_and_select: test scene {t} has candidates of shape {c.shape}; "
                             "expected (C, 3) [x, y, theta] with C >= 1")
    checked = [checked_labels(run_labels, len(train_images), "fit_and_select", r) for r, run_labels in enumerate(labels)]
    openings = np.array([grasp[positive, 3].mean() if positive.any() else config.default_opening
                         for _, grasp, positive in checked], np.float32)
    learning = [r for r, (scene, _, _) in enumerate(checked) if len(scene)]
    trained = None
    if learning:
        splits = [split_labels(config, len(checked[r][0]), seed, r) for r in learning]
        used = sorted({int(s) for r in learning for s in checked[r][0]})
        index_of = {s: i for i, s in enumerate(used)}
        images7 = jnp.stack([make_image7(train_rgb[s], train_depth[s], config.patch) for s in used])

        def part(which):
            return _pose_labels([tuple(a[idx[which]] for a in checked[r]) for r, idx in zip(learning, splits)], index_of)

        trained = train_classifiers(config, images7, part(0), part(1), jax.random.key(seed))
        del images7
    n_runs, n_test = len(labels), len(test_rgb)
    grasps = np.zeros((n_runs, n_test, 5), np.float32)
    scores = np.zeros((n_runs, n_test), np.float32)
    key = jax.random.fold_in(jax.random.key(seed), 1)
    for t in range(n_test):
        candidates = np.asarray(test_candidates[t], np.float32)[:, :3]
        n = len(candidates)
        # Padding to a multiple of score_batch keeps the choice to a few compiled shapes.
        logits = np.zeros((n_runs, -(-n // config.score_batch) * config.score_batch), np.float32)
        if trained is not None:
            logits[learning, :n] = score_candidates(trained, make_image7(test_rgb[t], test_depth[t], config.patch),
                                                    candidates)
        keys = jax.random.split(jax.random.fold_in(key, t), n_runs)
        chosen = np.asarray(_choose_all(jnp.asarray(logits), jnp.arange(logits.shape[1]) < n, keys))
        grasps[:, t, :3] = candidates[chosen]
        grasps[:, t, 3], grasps[:, t, 4] = openings, DEFAULT_HEIGHT
        scores[:, t] = logits[np.arange(n_runs), chosen]
    best_step = np.full(n_runs, -1)
    if trained is not None:
        best_step[learning] = trained.best_step
    return Selections(grasps, scores, best_step)
