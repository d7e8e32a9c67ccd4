"""Ours-CNN (the CNN-classifier ablation) and the baselines' label-budget sweep script."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from lgps_jax.baselines import Labels
from lgps_jax.baselines.cnn_ablation import (CNNConfig, PatchClassifier, PoseLabels, fit_and_select, split_labels,
                                             train_classifiers)
from lgps_jax.geometry import DEFAULT_HEIGHT
from lgps_jax.patches import PatchConfig, make_image7
from lgps_jax.vae import VAEConfig

TINY_VAE = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)
TINY = CNNConfig(vae=TINY_VAE, patch=PatchConfig(size=16, scale=2.0), steps=60, batch=16, lr=3e-3, eval_every=20,
                 patience=10, score_batch=32, shift=1.0, rotation=0.05)
SIZE, SIDE = 96, 12


def synthetic_scene(rng, n_squares: int = 2):
    """A grey table with ``n_squares`` white, nearer squares: positives on them, negatives on the table.

    Returns rgb ``(96, 96, 3)``, depth ``(96, 96)``, positives ``(n, 5)``, negatives ``(n, 5)``.
    """
    rgb = np.full((SIZE, SIZE, 3), 90, np.uint8)
    depth = np.full((SIZE, SIZE), 1.2, np.float32)
    cells = rng.choice(9, n_squares, replace=False)
    centres = np.stack([16 + 32 * (cells % 3), 16 + 32 * (cells // 3)], axis=1).astype(np.float32)
    for cx, cy in centres.astype(int):
        rgb[cy - SIDE // 2 : cy + SIDE // 2, cx - SIDE // 2 : cx + SIDE // 2] = 250
        depth[cy - SIDE // 2 : cy + SIDE // 2, cx - SIDE // 2 : cx + SIDE // 2] = 1.0
    free = np.setdiff1d(np.arange(9), cells)[:n_squares]
    table = np.stack([16 + 32 * (free % 3), 16 + 32 * (free // 3)], axis=1).astype(np.float32)

    def grasps(xy, opening):
        theta = rng.uniform(-np.pi / 2, np.pi / 2, len(xy))
        return np.column_stack([xy, theta, np.full(len(xy), opening), np.full(len(xy), DEFAULT_HEIGHT)]).astype(np.float32)

    return rgb, depth, grasps(centres, 30.0), grasps(table, 70.0)


def test_classifier_gives_one_logit_per_patch_and_depends_on_it():
    model = PatchClassifier(TINY_VAE, rngs=nnx.Rngs(0))
    x = jax.random.normal(jax.random.key(1), (3, 16, 16, 7))
    logits = nnx.jit(lambda m, v: m(v))(model, x)
    assert logits.shape == (3,)
    assert np.isfinite(np.asarray(logits)).all()
    assert float(jnp.abs(logits[0] - logits[1])) > 1e-5


def test_a_few_steps_lower_the_training_and_validation_loss():
    rng = np.random.default_rng(0)
    scenes = [synthetic_scene(rng, 3) for _ in range(2)]
    images7 = jnp.stack([make_image7(rgb, depth, TINY.patch) for rgb, depth, _, _ in scenes])
    scene = np.concatenate([np.full(len(p) + len(n), i) for i, (_, _, p, n) in enumerate(scenes)])
    grasp = np.concatenate([g for _, _, p, n in scenes for g in (p, n)])
    y = np.concatenate([np.r_[np.ones(len(p)), np.zeros(len(n))] for _, _, p, n in scenes])
    labels = PoseLabels(jnp.asarray(scene[None], jnp.int32), jnp.asarray(grasp[None, :, :3]),
                        jnp.asarray(y[None], jnp.float32), jnp.ones((1, len(y)), bool))
    trained = train_classifiers(TINY, images7, labels, labels, jax.random.key(0))
    assert trained.train_loss.shape == (3, 1) and trained.val_history.shape == (3, 1)
    # Chance level of the balanced labels is log 2 = 0.69; both losses must fall well below it.
    assert trained.train_loss[-1, 0] < 0.7 * trained.train_loss[0, 0]
    assert np.nanmin(trained.val_history) < 0.35
    assert trained.best_step[0] == 20 * (1 + int(np.argmin(trained.val_history[:, 0])))


def test_selection_picks_the_candidate_that_looks_like_the_positives():
    rng = np.random.default_rng(1)
    train = [synthetic_scene(rng, 3) for _ in range(3)]
    rgb, depth = np.stack([s[0] for s in train]), np.stack([s[1] for s in train])
    scene = np.concatenate([np.full(6, i) for i in range(3)])
    grasp = np.concatenate([g for _, _, p, n in train for g in (p, n)])
    positive = np.tile(np.r_[np.ones(3, bool), np.zeros(3, bool)], 3)
    test_rgb, test_depth, test_pos, _ = synthetic_scene(np.random.default_rng(7), 1)
    # One candidate per cell of the 3 x 3 layout: exactly one of them lies on the square.
    cells = np.arange(9)
    candidates = np.column_stack([16 + 32 * (cells % 3), 16 + 32 * (cells // 3), np.linspace(-1.2, 1.2, 9)])
    square = int(np.flatnonzero((candidates[:, :2] == test_pos[0, :2]).all(1))[0])
    labels = [Labels(scene, grasp, positive), Labels(scene[:0], grasp[:0], positive[:0])]
    out = fit_and_select(TINY, rgb, depth, labels, test_rgb[None], test_depth[None], [candidates], seed=0)
    assert out.grasp.shape == (2, 1, 5) and out.score.shape == (2, 1) and out.best_step[1] == -1
    assert out.best_step[0] > 0 and out.best_step[0] % TINY.eval_every == 0
    np.testing.assert_allclose(out.grasp[0, 0], [*candidates[square], 30.0, DEFAULT_HEIGHT])
    # No labels: every candidate scores 0 and the opening is LGPS's default.
    assert out.score[1, 0] == 0.0 and out.grasp[1, 0, 3] == TINY.default_opening


def test_a_run_does_not_depend_on_the_other_runs_of_its_call():
    rng = np.random.default_rng(2)
    train = [synthetic_scene(rng, 2) for _ in range(3)]
    rgb, depth = np.stack([s[0] for s in train]), np.stack([s[1] for s in train])
    grasp = np.concatenate([g for _, _, p, n in train for g in (p, n)])
    scene = np.repeat(np.arange(3), 4)
    positive = np.tile(np.r_[np.ones(2, bool), np.zeros(2, bool)], 3)
    first = Labels(scene[4:], grasp[4:], positive[4:])  # scenes 1 and 2
    other = Labels(scene[:8], grasp[:8], positive[:8])  # scenes 0 and 1: the stack of used scenes changes
    test_rgb, test_depth, test_pos, test_neg = synthetic_scene(np.random.default_rng(8), 2)
    candidates = np.concatenate([test_pos, test_neg])[:, :3]
    config = dataclasses.replace(TINY, steps=40)
    alone = fit_and_select(config, rgb, depth, [first], test_rgb[None], test_depth[None], [candidates], seed=3)
    both = fit_and_select(config, rgb, depth, [first, other], test_rgb[None], test_depth[None], [candidates], seed=3)
    # Same folds, weights, augmentation and patches, so the same numbers, not merely close ones.
    np.testing.assert_array_equal(both.score[0], alone.score[0])
    np.testing.assert_array_equal(both.grasp[0], alone.grasp[0])
    assert both.best_step[0] == alone.best_step[0]


def test_label_split_is_five_folds_and_none_for_one_label():
    train, val = split_labels(TINY, 12, seed=0, run=3)
    assert sorted(np.r_[train, val]) == list(range(12)) and len(val) == 3
    train, val = split_labels(TINY, 1, seed=0, run=0)
    assert train.tolist() == [0] and len(val) == 0


def test_bad_inputs_are_reported():
    rgb, depth, pos, _ = synthetic_scene(np.random.default_rng(0), 1)
    good = [Labels(np.zeros(1, int), pos, np.ones(1, bool))]
    with pytest.raises(ValueError, match="test scene 0 has candidates of shape"):
        fit_and_select(TINY, rgb[None], depth[None], good, rgb[None], depth[None], [np.zeros((0, 3))], 0)
    with pytest.raises(ValueError, match="scene index 4"):
        fit_and_select(TINY, rgb[None], depth[None], [Labels(np.array([4]), pos, np.ones(1, bool))],
                       rgb[None], depth[None], [pos[:, :3]], 0)
    with pytest.raises(ValueError, match="non-finite"):
        fit_and_select(TINY, rgb[None], depth[None], [Labels(np.zeros(1, int), pos * np.nan, np.ones(1, bool))],
                       rgb[None], depth[None], [pos[:, :3]], 0)
    with pytest.raises(ValueError, match="patch_size is 16 but patch.size is 128"):
        CNNConfig(vae=TINY_VAE)


@pytest.mark.slow
def test_tiny_sweep_writes_all_methods_for_every_budget(cornell_root, tmp_path):
    from experiments.baselines_sweep import METHODS, main

    main(["--tiny", "--root", str(cornell_root), "--out", str(tmp_path)])
    payload = json.loads((tmp_path / "baselines_sweep.json").read_text())
    assert payload["_meta"]["draws_match_cornell_sweep"] is True
    n_test = len(payload["_meta"]["test_scenes"][0])
    for method in METHODS:
        assert set(payload[method]) == {"0", "10"}
        for budget, row in payload[method].items():
            assert row["n_labels"] == [int(budget)] and 0 <= row["mean"] <= 100 and len(row["scores"]) == 1
            # Budget 0 trains nothing; with labels the kept weights are from a validated step.
            assert row["best_step"] == [-1] if budget == "0" else row["best_step"][0] > 0
    lines = [json.loads(line) for line in (tmp_path / "baselines_predictions.jsonl").read_text().splitlines()]
    assert len(lines) == len(METHODS) * 2 * n_test
    for method in METHODS:
        mine = [l for l in lines if l["method"] == method and l["budget"] == "10"]
        assert 100 * np.mean([l["correct"] for l in mine]) == pytest.approx(payload[method]["10"]["mean"])
    assert all(l["height"] == DEFAULT_HEIGHT for l in lines)
    assert (tmp_path / "baselines_sweep.png").stat().st_size > 10_000

    # A call that runs one method into the same folder replaces it and keeps the others.
    main(["--tiny", "--root", str(cornell_root), "--out", str(tmp_path), "--methods", "GG-CNN"])
    merged = json.loads((tmp_path / "baselines_sweep.json").read_text())
    assert {m: merged[m] for m in METHODS if m != "GG-CNN"} == {m: payload[m] for m in METHODS if m != "GG-CNN"}
    assert set(merged["_meta"]["timings"]) == set(METHODS)
    again = [json.loads(line) for line in (tmp_path / "baselines_predictions.jsonl").read_text().splitlines()]
    assert sorted(map(json.dumps, again)) == sorted(map(json.dumps, lines))  # tiny GG-CNN is seeded: same lines
