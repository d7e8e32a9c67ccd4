"""encode_problem: every candidate and every label copy gets the code the encoder gives it alone."""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax.data import label_pool, load_cornell
from lgps_jax.encoding import encode_problem
from lgps_jax.label_jitter import LabelJitter, jitter_grasps
from lgps_jax.patches import PatchConfig, make_image7
from lgps_jax.select import Encoder
from lgps_jax.sweep import ALL
from lgps_jax.vae import VAEConfig, init_vae

TINY = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)


@pytest.fixture(scope="module")
def scenes(cornell_root):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_cornell(cornell_root, scene_ids=[f"pcd01{i:02d}" for i in range(0, 8)])


def test_codes_are_the_encoders_grasp_by_grasp(scenes):
    encoder = Encoder(params=init_vae(TINY)[1], vae_config=TINY, patch_config=PatchConfig(size=16, scale=8.0))
    rng = np.random.default_rng(0)
    # Counts that straddle the 64-grasp batches, and one scene with no candidates at all.
    counts = [70, 0, 3, 64, 65, 1, 130, 9]
    candidates = [np.c_[rng.uniform(200, 440, n), rng.uniform(150, 330, n), rng.uniform(-1.5, 1.5, n)].astype(np.float32)
                  for n in counts]
    jitter = LabelJitter(copies=2)
    problem, seconds = encode_problem(encoder, scenes, candidates, [0, 4, ALL], n_replicates=2, seed=0, jitter=jitter)
    assert seconds > 0

    def alone(scene, poses):
        # Padded to one size (one compile); each code depends on its own pose only.
        padded = np.zeros((max(counts), 3), np.float32)
        padded[: len(poses)] = poses[:, :3]
        image7 = make_image7(scene.rgb, scene.depth, encoder.patch_config)
        return np.asarray(encoder(image7, jnp.asarray(padded)))[: len(poses)]

    for i, (scene, c) in enumerate(zip(scenes, candidates)):
        assert problem.cand_mask[i].sum() == len(c)
        np.testing.assert_array_equal(problem.cand_poses[i, : len(c)], c)
        if len(c):
            np.testing.assert_allclose(problem.cand_codes[i, : len(c)], alone(scene, c), atol=1e-5)

    pool = label_pool(scenes, np.arange(len(scenes)))
    copies = jitter_grasps(pool.grasps, jitter)  # (L, K, 5), the label itself first
    k = copies.shape[1]
    assert problem.label_codes.shape == (len(pool.grasps) * k, TINY.latent_dim)
    for label in (0, len(pool.grasps) // 2, len(pool.grasps) - 1):
        scene = scenes[pool.scene_index[label]]
        np.testing.assert_allclose(problem.label_codes[label * k : (label + 1) * k], alone(scene, copies[label]), atol=1e-5)
        assert np.all(problem.label_y[label * k : (label + 1) * k] == pool.is_positive[label])
