"""beta-VAE: shapes, a few-step loss decrease, checkpoints that survive crashes and refuse bad files."""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx, serialization

from lgps_jax import checkpoint, vae_training
from lgps_jax.patches import PatchConfig, extract_patches
from lgps_jax.vae import VAEConfig, encode, init_vae, loss_terms, reconstruct
from lgps_jax.vae_training import PatchTable, TrainConfig, evaluate, load_model, save_model, train_vae, _cut

TINY = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)
TINY_PATCH = PatchConfig(size=16, scale=2.0)


def _data(seed=0, n=240):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:48, 0:64]
    images = np.stack([np.sin(xx / (4 + s) + c) * np.cos(yy / (5 + c)) for s in range(2) for c in range(1)])
    images = np.repeat(images[..., None], 7, -1).astype(np.float32) * 0.8
    cands = np.c_[rng.integers(0, 2, n), rng.uniform(8, 56, n), rng.uniform(8, 40, n), rng.uniform(-1.5, 1.5, n)]
    return jnp.asarray(images), cands.astype(np.float32)


def test_shapes_and_ranges():
    config = VAEConfig()
    _, params = init_vae(config)
    x = jax.random.uniform(jax.random.key(0), (3, 128, 128, 7), minval=-1, maxval=1)
    assert encode(params, x, config).shape == (3, 32)
    out = reconstruct(params, x, config)
    assert out.shape == (3, 128, 128, 7)
    assert float(jnp.abs(out).max()) <= 1.0  # tanh output
    with pytest.raises(ValueError, match=r"\(N, 128, 128, 7\)"):
        encode(params, jnp.zeros((3, 64, 64, 7)), config)


def test_config_rejects_patch_size_not_divisible():
    with pytest.raises(ValueError, match="divisible"):
        VAEConfig(patch_size=100, widths=(8, 16, 32))


def test_encode_is_per_candidate():
    _, params = init_vae(TINY)
    x = jax.random.uniform(jax.random.key(1), (5, 16, 16, 7), minval=-1, maxval=1)
    batched = encode(params, x, TINY)
    single = jnp.concatenate([encode(params, x[i : i + 1], TINY) for i in range(5)])
    np.testing.assert_allclose(batched, single, atol=1e-5)


def test_stacked_cut_equals_per_scene_extraction():
    images, cands = _data()
    got = _cut(images, jnp.asarray(cands[:20]), TINY_PATCH)
    want = jnp.concatenate([extract_patches(images[int(c[0])], c[None, 1:], TINY_PATCH) for c in cands[:20]])
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_training_decreases_validation_loss_and_resumes(tmp_path):
    images, cands = _data()
    ck = tmp_path / "state.msgpack"
    config = TrainConfig(batch_size=16, max_epochs=3, min_train_patches=320, patience=10)
    params, history = train_vae(images, cands, TINY, config, TINY_PATCH, checkpoint_path=ck, progress=False)
    assert history["n_train_patches"] >= 320
    assert history["val_loss"][-1] < history["val_loss"][0]
    assert history["epoch"] == [0, 1, 2]
    _, again = train_vae(images, cands, TINY, config, TINY_PATCH, checkpoint_path=ck, progress=False)
    assert again["epoch"] == [0, 1, 2]  # nothing left to do: the saved history comes back
    # Another learning rate would train another model: refused.
    other = TrainConfig(**{**config.__dict__, "learning_rate": 3e-4})
    with pytest.raises(checkpoint.CheckpointError, match="other configs"):
        train_vae(images, cands, TINY, other, TINY_PATCH, checkpoint_path=ck, progress=False)
    # A longer budget continues from the saved state instead of starting over.
    more = TrainConfig(**{**config.__dict__, "max_epochs": 4, "patience": 20, "max_seconds": 1e6})
    _, resumed = train_vae(images, cands, TINY, more, TINY_PATCH, checkpoint_path=ck, progress=False)
    assert resumed["epoch"] == [0, 1, 2, 3]
    assert resumed["val_loss"][:3] == history["val_loss"]


def test_a_state_saved_before_the_extremes_were_recorded_still_resumes(tmp_path):
    images, cands = _data()
    ck = tmp_path / "state.msgpack"
    config = TrainConfig(batch_size=16, max_epochs=2, min_train_patches=320, patience=10)
    first = TrainConfig(**{**config.__dict__, "max_epochs": 1})
    train_vae(images, cands, TINY, first, TINY_PATCH, checkpoint_path=ck, progress=False)
    # Rewrite its meta as an older version wrote it: no extremes, no train_loss_max.
    payload = serialization.msgpack_restore(ck.read_bytes())
    meta = json.loads(payload["meta"])
    old = {k: meta["history"][k] for k in ("epoch", "train_loss", "val_loss", "val_recon", "val_kl", "seconds")}
    payload["meta"] = json.dumps({**meta, "history": old, "train_config": {**meta["train_config"], "max_epochs": 2}})
    ck.write_bytes(serialization.msgpack_serialize(payload))
    _, history = train_vae(images, cands, TINY, config, TINY_PATCH, checkpoint_path=ck, progress=False)
    assert history["epoch"] == [0, 1]
    assert np.isnan(history["train_loss_max"][0]) and np.isfinite(history["train_loss_max"][1])
    assert history["train_loss"][0] == old["train_loss"][0]


def test_gradient_clipping_is_a_no_op_above_the_norm_and_still_trains_below_it():
    images, cands = _data()
    plain = TrainConfig(batch_size=16, max_epochs=2, min_train_patches=320, patience=10)
    params, _ = train_vae(images, cands, TINY, plain, TINY_PATCH, progress=False)
    loose, _ = train_vae(images, cands, TINY, TrainConfig(**{**plain.__dict__, "clip_norm": 1e12}), TINY_PATCH,
                         progress=False)
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(loose)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    # Clipped far below the gradients' norm, every step is rescaled: Adam still descends.
    _, tight = train_vae(images, cands, TINY, TrainConfig(**{**plain.__dict__, "clip_norm": 1.0}), TINY_PATCH,
                         progress=False)
    assert tight["val_loss"][-1] < tight["val_loss"][0]


def test_a_diverged_run_stops_at_once_and_keeps_finite_weights():
    images, cands = _data()
    config = TrainConfig(batch_size=16, max_epochs=4, min_train_patches=320, patience=10, learning_rate=1e3)
    with pytest.warns(RuntimeWarning, match="non-finite loss at epoch 0"):
        params, history = train_vae(images, cands, TINY, config, TINY_PATCH, progress=False)
    assert history["epoch"] == [0] and np.isnan(history["train_loss"][0])  # not 4 epochs of NaN
    assert history["stop_reason"].startswith("non-finite loss at epoch 0")
    _, init = init_vae(TINY, config.seed)  # no epoch was good: the weights it started from
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(init)):
        np.testing.assert_array_equal(a, b)


def test_a_diverged_epoch_never_overwrites_the_last_good_checkpoint(tmp_path, monkeypatch):
    images, cands = _data()
    real, calls = vae_training.evaluate, []

    def nan_from_the_second_epoch(*args, **kwargs):
        calls.append(1)
        terms = real(*args, **kwargs)
        return terms if len(calls) == 1 else {k: float("nan") for k in terms}

    monkeypatch.setattr(vae_training, "evaluate", nan_from_the_second_epoch)
    ck = tmp_path / "state.msgpack"
    config = TrainConfig(batch_size=16, max_epochs=4, min_train_patches=320, patience=10)
    with pytest.warns(RuntimeWarning, match="epoch 1"):
        params, history = train_vae(images, cands, TINY, config, TINY_PATCH, checkpoint_path=ck, progress=False)
    assert history["epoch"] == [0, 1] and np.isfinite(history["val_loss"][0]) and np.isnan(history["val_loss"][1])
    assert history["best_val_loss"] == history["val_loss"][0]
    meta = checkpoint.read_meta(ck, vae_training.TRAIN_STATE_KIND)
    assert meta["epoch"] == 0 and meta["history"]["epoch"] == [0]  # epoch 1's state was not saved
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(params))
    monkeypatch.setattr(vae_training, "evaluate", real)
    _, plain = train_vae(images, cands, TINY, config, TINY_PATCH, progress=False)
    assert plain["stop_reason"] == "max_epochs" and plain["epoch"] == [0, 1, 2, 3]


def test_posterior_extremes_are_reported_per_batch_and_as_maxima_over_a_table():
    """What tells a drifting posterior from a calm one spiking in single steps (GPU.md)."""
    images, cands = _data()
    graphdef, params = init_vae(TINY)
    table = PatchTable(cands[:40])
    patches = _cut(images, jnp.asarray(table.poses), TINY_PATCH)
    mean, logvar = nnx.merge(graphdef, params).encoder(patches)
    whole = loss_terms(graphdef, params, patches, jax.random.key(0), 1.0)
    assert float(whole["logvar_max"]) == pytest.approx(float(logvar.max()), rel=1e-5)
    assert float(whole["mean_abs_max"]) == pytest.approx(float(jnp.abs(mean).max()), rel=1e-5)
    # Over a table in batches: maxima stay maxima, the loss terms are means.
    batched = evaluate(params, images, table, TINY, TINY_PATCH, batch_size=16)
    assert batched["logvar_max"] == pytest.approx(float(logvar.max()), rel=1e-5)
    assert batched["mean_abs_max"] == pytest.approx(float(jnp.abs(mean).max()), rel=1e-5)
    assert batched["kl"] < batched["loss"]  # a mean of per-patch terms, not a sum over batches
    config = TrainConfig(batch_size=16, max_epochs=2, min_train_patches=320, patience=10)
    _, history = train_vae(images, cands, TINY, config, TINY_PATCH, progress=False)
    assert all(m >= t for m, t in zip(history["train_loss_max"], history["train_loss"]))
    assert len(history["val_logvar_max"]) == len(history["val_mean_abs_max"]) == 2


def test_model_round_trip_and_bad_files(tmp_path):
    _, params = init_vae(TINY)
    path = tmp_path / "vae.msgpack"
    save_model(path, params, TINY, TINY_PATCH, {"note": "x"})
    loaded, vae_config, patch_config, meta = load_model(path)
    assert vae_config == TINY and patch_config == TINY_PATCH and meta["note"] == "x"
    x = jax.random.uniform(jax.random.key(2), (2, 16, 16, 7))
    np.testing.assert_array_equal(encode(loaded, x, TINY), encode(params, x, TINY))

    corrupt = tmp_path / "corrupt.msgpack"
    corrupt.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(checkpoint.CheckpointError, match="corrupt"):
        load_model(corrupt)
    with pytest.raises(checkpoint.CheckpointError, match="does not exist"):
        load_model(tmp_path / "missing.msgpack")
    _, other = init_vae(VAEConfig(patch_size=16, widths=(8, 16), hidden=64, latent_dim=4))
    with pytest.raises(checkpoint.CheckpointError, match="shape"):
        checkpoint.load(path, "lgps_jax.vae", other)
    with pytest.raises(checkpoint.CheckpointError, match="holds a"):
        checkpoint.load(path, "lgps_jax.vae_train_state", params)


def test_crash_mid_write_keeps_last_good_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "ck.msgpack"
    checkpoint.save(path, "k", {"a": np.arange(3)}, {"v": 1})

    def crash(*_):
        raise OSError("disk died")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk died"):
        checkpoint.save(path, "k", {"a": np.arange(3) + 10}, {"v": 2})
    monkeypatch.undo()
    tree, meta = checkpoint.load(path, "k", {"a": np.zeros(3, int)})
    assert meta == {"v": 1} and tree["a"].tolist() == [0, 1, 2]
    assert [p.name for p in tmp_path.iterdir()] == ["ck.msgpack"]  # no temporary file left behind
