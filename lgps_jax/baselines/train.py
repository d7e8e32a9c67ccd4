"""Training several baseline networks at once: a jitted Adam step vmapped over independent runs.

A *run* is one network trained on its own labels (one budget x replicate of the LGPS protocol).
All runs of a call share one image stack ``(U, H, W, 4)`` = [r, g, b, depth] and differ in their
:class:`Targets` (padded to common sizes), their initial weights and their random augmentation;
with ``config.vmap_runs`` one ``jax.vmap`` over the runs trains them together; by default they are
looped over, which measured faster on CPU and GPU (:func:`runs_in_parallel`). Each run
keeps the weights of its lowest validation loss and stops improving them after
``config.patience`` validations without progress (the others go on; a call ends when all
are done or after ``config.steps``, rounded up to a multiple of ``config.eval_every``), the
loop of ``lgps_jax.baselines.early_stopping``.

Networks are handled functionally (``nnx.split`` once, ``nnx.merge`` inside the traced step), so
weights, batch-norm statistics and optimiser state are plain array pytrees (``nnx.as_pure``: nnx
Variables may not be mutated across trace levels, as under ``grad`` inside ``scan``) with a
leading run axis.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx

from lgps_jax.baselines.augment import make_example
from lgps_jax.baselines.config import BaselineConfig
from lgps_jax.baselines.early_stopping import train_early_stopped
from lgps_jax.baselines.ggcnn import GGCNN
from lgps_jax.baselines.grconvnet import GRConvNet


class Targets(NamedTuple):
    """The drawn positives of a padded set of scenes (leading run axis ``(R, ...)`` when batched).

    scene: ``(N,)`` int32 index into the image stack; grasps: ``(N, K, 5)`` in scene coordinates;
    mask: ``(N, K)`` bool, False on padding. A row with no True is a padding scene.
    """

    scene: jax.Array
    grasps: jax.Array
    mask: jax.Array


@dataclasses.dataclass(frozen=True)
class TrainedBaselines:
    """The best weights of ``R`` runs: ``params`` / ``stats`` (batch norm) carry a leading ``(R,)``.

    ``train_loss (E, R)``: mean training loss over the steps before each of the E validations;
    ``val_history (E, R)``: validation loss at each validation (NaN for runs without a validation
    fold; both NaN once the run has stopped); ``best_step (R,)``: training step of the kept weights.
    """

    config: BaselineConfig
    graphdef: nnx.GraphDef
    params: nnx.State
    stats: nnx.State
    train_loss: np.ndarray
    val_history: np.ndarray
    best_step: np.ndarray


def make_model(config: BaselineConfig, rngs: nnx.Rngs) -> nnx.Module:
    """The network ``config.arch`` names, freshly initialised."""
    dtype = jnp.dtype(config.compute_dtype)
    if config.arch == "ggcnn":
        return GGCNN(config.in_channels, dtype=dtype, rngs=rngs)
    return GRConvNet(config.in_channels, config.channels, config.n_residual, dtype=dtype, rngs=rngs)


@functools.partial(jax.jit, static_argnums=0)
def _init_run(config: BaselineConfig, key: jax.Array) -> tuple[nnx.State, nnx.State]:
    """One run's ``(params, batch_stats)``, the same bit for bit as eagerly.

    Jitted per run, not vmapped over runs: one compile per config whatever the number of runs, where
    eagerly every initialiser's shape compiles on its own (and a vmap recompiles for each count).
    """
    return nnx.as_pure(nnx.split(make_model(config, nnx.Rngs(key)), nnx.Param, nnx.BatchStat)[1:])


def apply(graphdef, params, stats, inputs, train: bool):
    """Maps ``(N, S, S, 4)`` of inputs ``(N, S, S, C)`` and the updated batch-norm statistics."""
    model = nnx.merge(graphdef, params, stats)
    if not train:
        model.eval()
    return model(inputs), nnx.as_pure(nnx.state(model, nnx.BatchStat))


def map_loss(config: BaselineConfig, maps, targets):
    """Both papers' loss: per-map mean (MSE or smooth L1), summed over the 4 maps; ``(..., 4)`` -> ``()``."""
    if config.loss == "mse":
        per_pixel = optax.squared_error(maps, targets)
    else:
        per_pixel = optax.huber_loss(maps, targets, delta=1.0)  # = PyTorch's smooth_l1_loss
    return per_pixel.reshape(-1, 4).mean(axis=0).sum()


def _optimizer(config: BaselineConfig):
    return optax.adam(config.lr)


def _sample_batch(config: BaselineConfig, images, targets: Targets, key):
    """A random augmented batch (inputs ``(B, S, S, C)``, targets ``(B, S, S, 4)``) of one run."""
    key_pick, key_aug = jax.random.split(key)
    present = targets.mask.any(axis=-1)
    rows = jax.random.choice(key_pick, present.shape[0], (config.batch,), p=present / present.sum())
    keys = jax.random.split(key_aug, config.batch)
    example = functools.partial(make_example, config)
    return jax.vmap(example)(images[targets.scene[rows]], targets.grasps[rows], targets.mask[rows], keys)


def runs_in_parallel(config) -> bool:
    """Whether runs are vmapped (one call for all) or looped over (one jitted call per run).

    ``config`` is any training config with a ``vmap_runs`` field (``BaselineConfig``, ``CNNConfig``).

    ``config.vmap_runs`` decides. XLA turns a vmap over weights into grouped convolutions, 2.9-6.6x
    slower than a loop of plain ones on the 2-core CPU and 2.3-6.7x on an H100 (measured by
    ``experiments/baselines_sanity.py --bench``), hence the default False.
    """
    return bool(config.vmap_runs)


def _train_step(config: BaselineConfig, graphdef, images, targets: Targets, carry, key):
    """One Adam step of one run: ``carry`` = (params, stats, opt_state) -> (carry, loss ``()``)."""
    params, stats, opt_state = carry
    inputs, maps = _sample_batch(config, images, targets, key)

    def loss_fn(p):
        out, new_stats = apply(graphdef, p, stats, inputs, train=True)
        return map_loss(config, out, maps), new_stats

    (loss, stats), grads = jax.value_and_grad(loss_fn, has_aux=True)(params)
    updates, opt_state = _optimizer(config).update(grads, opt_state, params)
    return (optax.apply_updates(params, updates), stats, opt_state), loss


def _row_losses(config: BaselineConfig, graphdef, images, scene, grasps, mask, params, stats):
    """Un-augmented loss ``(B,)`` of one run on validation rows ``scene (B,)``, ``grasps (B, K, 5)``, ``mask (B, K)``."""
    inputs, maps = jax.vmap(functools.partial(make_example, config))(images[scene], grasps, mask)
    out, _ = apply(graphdef, params, stats, inputs, train=False)
    return jax.vmap(functools.partial(map_loss, config))(out, maps)


# One jitted call per step and per validation chunk (see lgps_jax.baselines.early_stopping for why).
_step_one = jax.jit(_train_step, static_argnames=("config", "graphdef"))
_step_all = jax.jit(jax.vmap(_train_step, in_axes=(None, None, None, 0, 0, 0)), static_argnames=("config", "graphdef"))
_losses_one = jax.jit(_row_losses, static_argnames=("config", "graphdef"))
_losses_all = jax.jit(jax.vmap(_row_losses, in_axes=(None, None, None, 0, 0, 0, 0, 0)), static_argnames=("config", "graphdef"))


def take_run(tree, run: int):
    """Run ``run`` of a pytree with a leading run axis."""
    return jax.tree.map(lambda leaf: leaf[run], tree)


def validation_loss(config: BaselineConfig, graphdef, images, targets: Targets, params, stats) -> np.ndarray:
    """Mean loss ``(R,)`` over each run's validation rows (un-augmented crops); NaN where a run has none."""
    chunks = []
    for start in range(0, targets.scene.shape[1], config.batch):
        rows = slice(start, start + config.batch)
        args = (targets.scene[:, rows], targets.grasps[:, rows], targets.mask[:, rows], params, stats)
        if runs_in_parallel(config):
            chunks.append(np.asarray(_losses_all(config, graphdef, images, *args)))
        else:
            chunks.append(np.stack([np.asarray(_losses_one(config, graphdef, images, *take_run(args, r))) for r in range(len(args[0]))]))
    losses = np.concatenate(chunks, axis=1)  # (R, V)
    present = np.asarray(targets.mask).any(axis=-1)
    with np.errstate(invalid="ignore"):
        return np.where(present.any(axis=1), (losses * present).sum(axis=1) / present.sum(axis=1), np.nan)


def train(config: BaselineConfig, images, train_targets: Targets, val_targets: Targets, key) -> TrainedBaselines:
    """Trains ``R`` runs, each on its ``train_targets``, early-stopped on its ``val_targets``.

    Args:
      images: ``(U, H, W, 4)`` float32 [r (0-255), g, b, depth] scenes the targets index.
      train_targets, val_targets: :class:`Targets` with a leading run axis ``(R, ...)``. A run
        whose validation rows are all padding trains for all steps and keeps its last weights.
      key: PRNG key; run ``r`` gets its own initialisation and augmentation stream.
    """
    images = jnp.asarray(images, jnp.float32)
    if images.ndim != 4 or images.shape[-1] != 4:
        raise ValueError(f"train: images must be (U, H, W, 4) [r, g, b, depth], got shape {images.shape}")
    empty = ~np.asarray(train_targets.mask).any(axis=(1, 2))
    if empty.any():
        raise ValueError(f"train: runs {np.flatnonzero(empty).tolist()} have no positive grasp to train on")
    n_runs = train_targets.mask.shape[0]
    parallel = runs_in_parallel(config)
    key_init, key_train = jax.random.split(key)

    graphdef, _, _ = nnx.split(make_model(config, nnx.Rngs(0)), nnx.Param, nnx.BatchStat)
    carries = []
    for k in jax.random.split(key_init, n_runs):
        params, stats = _init_run(config, k)
        carries.append((params, stats, _optimizer(config).init(params)))
    run_targets = [] if parallel else [take_run(train_targets, r) for r in range(n_runs)]
    stopped = train_early_stopped(
        config,
        carries,
        step_all=lambda carry, keys: _step_all(config, graphdef, images, train_targets, carry, keys),
        step_one=lambda r, carry, k: _step_one(config, graphdef, images, run_targets[r], carry, k),
        evaluated=lambda carry: (carry[0], carry[1]),
        validate=lambda state: validation_loss(config, graphdef, images, val_targets, *state),
        has_val=np.asarray(val_targets.mask).any(axis=(1, 2)),
        parallel=parallel,
        key=key_train,
    )
    best_params, best_stats = stopped.best
    return TrainedBaselines(
        config, graphdef, best_params, best_stats, stopped.train_loss, stopped.val_history, stopped.best_step
    )
