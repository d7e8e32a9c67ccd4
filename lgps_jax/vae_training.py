"""Training the beta-VAE on unlabeled grasp patches, cut on the fly from scene images.

The training set is a table of candidate poses ``(P, 4)`` = [scene index, x, y, theta] over a stack
of 7-channel scene images ``(S, H, W, 7)``. Each training candidate contributes itself and as many
copies shifted and turned by small random amounts (drawn once, seeded) as it takes to reach
``min_train_patches``, so the set has a fixed, countable size. Patches are cut inside the jit-compiled step from images that stay on the
device: 40,000 cached float32 patches would take 18 GB, and cutting a batch of 64 costs far less
than the step itself. Train/validation is a split of candidates (not of patches), so augmented
copies of one candidate never straddle it.

The loop is plain Python around a compiled step (a ``lax.scan`` over steps measured ~40x slower for
these convolutions on XLA:CPU, and gains nothing measurable on GPU), with a tqdm progress bar, validation loss per epoch, early stopping, and an atomic
checkpoint after every epoch from which ``train_vae(..., resume=True)`` continues.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx
from tqdm.auto import tqdm

from lgps_jax import checkpoint
from lgps_jax.patches import PatchConfig, extract_stack_patches
from lgps_jax.vae import VAE, VAEConfig, init_vae, loss_terms, vae_graphdef

TRAIN_STATE_KIND = "lgps_jax.vae_train_state"
MODEL_KIND = "lgps_jax.vae"


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """How the VAE is trained (the paper: Adam 1e-3, batch 64, 70/30 split).

    ``clip_norm``: when set, each step's gradient is first scaled down to at most this global norm
    (``optax.clip_by_global_norm``): one outlier batch then cannot throw the weights off (the first
    GPU run of the simulation VAE blew up at epoch 9, training loss 1.7e25). None: plain Adam.
    """

    batch_size: int = 64
    learning_rate: float = 1e-3
    clip_norm: float | None = None
    max_epochs: int = 40
    patience: int = 5
    max_seconds: float = float("inf")
    val_fraction: float = 0.3
    min_train_patches: int = 40_000
    shift_std_px: float = 3.0
    rotation_std: float = 0.15
    seed: int = 0


# How long a run may go on is not part of what it trains: a saved state resumes under a longer budget.
_BUDGET_FIELDS = ("max_epochs", "patience", "max_seconds")


def _without_budget(meta: dict) -> dict:
    train = {k: v for k, v in meta["train_config"].items() if k not in _BUDGET_FIELDS}
    return {**meta, "train_config": train}


@dataclasses.dataclass(frozen=True)
class PatchTable:
    """Poses of the training patches: ``poses (P, 4)`` float32 [scene index, x, y, theta]."""

    poses: np.ndarray

    def __len__(self) -> int:
        return len(self.poses)


def build_tables(candidates: np.ndarray, config: TrainConfig) -> tuple[PatchTable, PatchTable]:
    """Candidate poses ``(C, 4)`` [scene, x, y, theta] -> augmented (train, validation) tables.

    The validation table holds only unperturbed candidates (its loss is comparable across epochs);
    the train table holds every training candidate plus jittered copies up to ``min_train_patches``.
    """
    candidates = np.asarray(candidates, np.float32)
    if candidates.ndim != 2 or candidates.shape[1] != 4 or len(candidates) < 2:
        raise ValueError(
            f"build_tables: candidates have shape {candidates.shape}; expected (C >= 2, 4) [scene, x, y, theta]"
        )
    rng = np.random.default_rng(config.seed)
    order = rng.permutation(len(candidates))
    n_val = max(1, int(round(config.val_fraction * len(candidates))))
    val, train = candidates[order[:n_val]], candidates[order[n_val:]]
    copies = [train]
    for _ in range(-(-config.min_train_patches // len(train)) - 1):
        jitter = np.zeros_like(train)
        jitter[:, 1:3] = rng.normal(0.0, config.shift_std_px, (len(train), 2))
        jitter[:, 3] = rng.normal(0.0, config.rotation_std, len(train))
        copies.append(train + jitter)
    return PatchTable(np.concatenate(copies)), PatchTable(val)


def _cut(images: jax.Array, poses: jax.Array, patch_config: PatchConfig) -> jax.Array:
    """Patches ``(B, P, P, C)`` for poses ``(B, 4)`` [scene, x, y, theta] of ``images (S, H, W, C)``."""
    return extract_stack_patches(images, poses[:, 0].astype(jnp.int32), poses[:, 1:], patch_config)


@partial(jax.jit, static_argnames=("graphdef", "optimizer", "vae_config", "patch_config"),
         donate_argnames=("params", "opt_state"))
def _train_step(params, opt_state, images, poses, key, *, graphdef, optimizer, vae_config, patch_config):
    """One optimiser step on the batch at ``poses (B, 4)``; returns params, optimiser state, loss."""
    patches = _cut(images, poses, patch_config)

    def objective(p):
        return loss_terms(graphdef, p, patches, key, vae_config.beta)["loss"]

    loss, grads = jax.value_and_grad(objective)(params)
    updates, opt_state = optimizer.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state, loss


@partial(jax.jit, static_argnames=("graphdef", "vae_config", "patch_config"))
def _eval_batch(params, images, poses, key, *, graphdef, vae_config, patch_config):
    patches = _cut(images, poses, patch_config)
    return loss_terms(graphdef, params, patches, key, vae_config.beta)


def evaluate(params, images, table: PatchTable, vae_config: VAEConfig, patch_config: PatchConfig,
             batch_size: int = 256, seed: int = 0) -> dict[str, float]:
    """Loss terms over a whole table of ``images (S, H, W, 7)`` (a fixed key, so epochs are
    comparable): means, except the ``*_max`` terms, which are maxima."""
    graphdef = vae_graphdef(vae_config)
    sums, maxima = {}, {}
    key = jax.random.key(seed)
    for start in range(0, len(table), batch_size):
        poses = jnp.asarray(table.poses[start : start + batch_size])
        terms = jax.device_get(_eval_batch(params, images, poses, key, graphdef=graphdef,
                                           vae_config=vae_config, patch_config=patch_config))
        for k, v in terms.items():
            if k.endswith("_max"):
                maxima[k] = max(maxima.get(k, -float("inf")), float(v))
            else:
                sums[k] = sums.get(k, 0.0) + float(v) * len(poses)
    return {**{k: v / len(table) for k, v in sums.items()}, **maxima}


def train_vae(
    images: jax.Array,
    candidates: np.ndarray,
    vae_config: VAEConfig,
    train_config: TrainConfig,
    patch_config: PatchConfig = PatchConfig(),
    checkpoint_path: str | Path | None = None,
    resume: bool = True,
    progress: bool = True,
) -> tuple[nnx.State, dict]:
    """Trains a VAE; returns the best parameters (lowest validation loss) and the run's history.

    Training ends at ``max_epochs``, after ``patience`` epochs without a better validation loss,
    past ``max_seconds``, or at the first epoch whose training or validation loss is not finite
    (weights gone to NaN or inf never come back, so further epochs would only cost time); the
    history's ``stop_reason`` says which. A diverged epoch is recorded in the history but never
    saved over the last good training state.

    Args:
      images: ``(S, H, W, 7)`` scene images from ``make_image7``.
      candidates: ``(C, 4)`` [scene index, x, y, theta] candidate poses.
      checkpoint_path: where the training state is saved after every epoch; with ``resume`` an
        existing file there is loaded and training continues from it. Its configs must equal these
        but for the budget (``max_epochs``, ``patience``, ``max_seconds``), so a run can be extended.
    """
    if images.ndim != 4 or images.shape[-1] != vae_config.channels:
        raise ValueError(f"train_vae: images have shape {images.shape}; expected (S, H, W, {vae_config.channels})")
    if patch_config.size != vae_config.patch_size:
        raise ValueError(
            f"train_vae: PatchConfig.size={patch_config.size} differs from VAEConfig.patch_size={vae_config.patch_size}"
        )
    train_table, val_table = build_tables(candidates, train_config)
    if len(train_table) < train_config.batch_size:
        raise ValueError(
            f"train_vae: {len(train_table)} training patches; expected at least one batch of {train_config.batch_size}"
        )
    graphdef, params = init_vae(vae_config, train_config.seed)
    optimizer = optax.adam(train_config.learning_rate)
    if train_config.clip_norm is not None:
        optimizer = optax.chain(optax.clip_by_global_norm(train_config.clip_norm), optimizer)
    opt_state = optimizer.init(params)
    state = {"params": params, "opt_state": opt_state, "best_params": params}
    history = {k: [] for k in ("epoch", "train_loss", "train_loss_max", "val_loss", "val_recon", "val_kl",
                               "val_logvar_max", "val_mean_abs_max", "seconds")}
    start_epoch, best_val, bad_epochs = 0, float("inf"), 0
    meta_expected = {"vae_config": dataclasses.asdict(vae_config), "train_config": dataclasses.asdict(train_config),
                     "patch_config": dataclasses.asdict(patch_config)}
    if checkpoint_path is not None and resume and Path(checkpoint_path).exists():
        state, meta = checkpoint.load(checkpoint_path, TRAIN_STATE_KIND, state)
        saved = {k: meta[k] for k in meta_expected}
        if not json_equal(_without_budget(saved), _without_budget(meta_expected)):
            raise checkpoint.CheckpointError(
                f"checkpoint {checkpoint_path} was written for other configs ({saved}); expected {meta_expected}"
            )
        start_epoch = meta["epoch"] + 1
        # States saved before a history list existed resume with NaN for its earlier epochs.
        history = {k: meta["history"].get(k, [float("nan")] * start_epoch) for k in history} | meta["history"]
        best_val, bad_epochs = meta["best_val"], meta["bad_epochs"]

    images = jnp.asarray(images, jnp.float32)
    n_steps = len(train_table) // train_config.batch_size
    key = jax.random.key(train_config.seed + 1)
    started = time.perf_counter()
    stop_reason = "max_epochs"
    for epoch in range(start_epoch, train_config.max_epochs):
        if bad_epochs >= train_config.patience:
            stop_reason = "patience"
            break
        if time.perf_counter() - started > train_config.max_seconds:
            stop_reason = "max_seconds"
            break
        t0 = time.perf_counter()
        rng = np.random.default_rng((train_config.seed, epoch))
        order = rng.permutation(len(train_table))[: n_steps * train_config.batch_size]
        batches = jnp.asarray(train_table.poses[order].reshape(n_steps, train_config.batch_size, 4))
        params, opt_state = state["params"], state["opt_state"]
        if params is state["best_params"]:  # the step donates its inputs: keep the best ones apart
            params = jax.tree.map(jnp.copy, params)
        losses = []
        bar = tqdm(range(n_steps), desc=f"epoch {epoch}", disable=not progress, leave=False, mininterval=1.0)
        epoch_key = jax.random.fold_in(key, epoch)
        for i in bar:
            params, opt_state, loss = _train_step(
                params, opt_state, images, batches[i], jax.random.fold_in(epoch_key, i),
                graphdef=graphdef, optimizer=optimizer, vae_config=vae_config, patch_config=patch_config)
            losses.append(loss)
            if i % 50 == 0:
                bar.set_postfix(loss=f"{float(loss):.1f}")
        losses = np.asarray(jnp.stack(losses))
        val = evaluate(params, images, val_table, vae_config, patch_config)
        train_loss = float(losses.mean())
        row = {"epoch": epoch, "train_loss": train_loss, "train_loss_max": float(losses.max()),
               **{f"val_{k}": v for k, v in val.items()}, "seconds": time.perf_counter() - t0}
        for k, v in row.items():
            history[k].append(v)
        if not (np.isfinite(train_loss) and np.isfinite(val["loss"])):
            stop_reason = f"non-finite loss at epoch {epoch} (train {train_loss}, validation {val['loss']})"
            warnings.warn(f"train_vae: {stop_reason}; keeping the weights of the best epoch "
                          f"(validation loss {best_val:.2f})", RuntimeWarning, stacklevel=2)
            break
        improved = val["loss"] < best_val
        best_val = min(best_val, val["loss"])
        bad_epochs = 0 if improved else bad_epochs + 1
        state = {"params": params, "opt_state": opt_state,
                 "best_params": params if improved else state["best_params"]}
        if progress:
            tqdm.write(f"epoch {epoch}: train {train_loss:.2f}  val {val['loss']:.2f} "
                       f"(recon {val['recon']:.2f}, kl {val['kl']:.2f})  {history['seconds'][-1]:.1f}s"
                       + ("  *" if improved else ""))
        if checkpoint_path is not None:
            checkpoint.save(checkpoint_path, TRAIN_STATE_KIND, state,
                            {**meta_expected, "history": history, "epoch": epoch, "best_val": best_val,
                             "bad_epochs": bad_epochs})
    history.update(n_train_patches=len(train_table), n_val_patches=len(val_table), best_val_loss=best_val,
                   stop_reason=stop_reason)
    return state["best_params"], history


def json_equal(a, b) -> bool:
    """Compares config dicts after a JSON round trip (tuples come back as lists)."""
    return json.loads(json.dumps(a)) == json.loads(json.dumps(b))


def _config_from_dict(cls, d: dict):
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def save_model(path: str | Path, params: nnx.State, vae_config: VAEConfig, patch_config: PatchConfig,
               meta: dict | None = None) -> None:
    """Writes a trained VAE (parameters + the configs needed to use it) atomically."""
    checkpoint.save(path, MODEL_KIND, params, {"vae_config": dataclasses.asdict(vae_config),
                                               "patch_config": dataclasses.asdict(patch_config), **(meta or {})})


def load_model(path: str | Path) -> tuple[nnx.State, VAEConfig, PatchConfig, dict]:
    """Reads a VAE written by :func:`save_model`: ``(params, vae_config, patch_config, meta)``.

    A missing, corrupt or mismatched file raises ``CheckpointError`` naming it.
    """
    meta = checkpoint.read_meta(path, MODEL_KIND)
    try:
        vae_config = _config_from_dict(VAEConfig, meta["vae_config"])
        patch_config = _config_from_dict(PatchConfig, meta["patch_config"])
    except (KeyError, TypeError, ValueError) as e:
        raise checkpoint.CheckpointError(f"VAE model {path} has unusable configs: {e}") from e
    template = nnx.split(nnx.eval_shape(lambda: VAE(vae_config, rngs=nnx.Rngs(0))))[1]
    params, meta = checkpoint.load(path, MODEL_KIND, template)
    return params, vae_config, patch_config, meta
