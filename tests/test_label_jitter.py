"""Label copies: half turns are the same grasp through a patch turned by 180 degrees."""

from __future__ import annotations

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax import gp
from lgps_jax.data import load_cornell
from lgps_jax.label_jitter import LabelJitter, jitter_grasps
from lgps_jax.patches import PatchConfig, extract_patches, make_image7
from lgps_jax.select import Encoder, fit_model
from lgps_jax.vae import VAEConfig, init_vae

TINY = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)


@pytest.fixture(scope="module")
def scene(cornell_root):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_cornell(cornell_root, scene_ids=["pcd0100"])[0]


def test_half_turn_doubles_every_copy_with_the_angle_plus_pi():
    grasps = np.array([[100.0, 80.0, 0.3, 40.0, 38.0], [50.0, 60.0, -1.2, 25.0, 38.0]], np.float32)
    out = jitter_grasps(grasps, LabelJitter(copies=2, half_turn=True, seed=3))
    assert out.shape == (2, 6, 5)
    np.testing.assert_array_equal(out[:, :3], jitter_grasps(grasps, LabelJitter(copies=2, half_turn=False, seed=3)))
    np.testing.assert_allclose(out[:, 3:, 2] - out[:, :3, 2], np.pi, rtol=1e-6)
    np.testing.assert_array_equal(out[:, 3:, [0, 1, 3, 4]], out[:, :3, [0, 1, 3, 4]])
    assert jitter_grasps(grasps, LabelJitter(copies=0, half_turn=True)).shape == (2, 2, 5)
    np.testing.assert_array_equal(jitter_grasps(grasps, LabelJitter.off()), grasps[:, None])
    assert LabelJitter.off().codes_per_label == 1 and LabelJitter().codes_per_label == 10


def test_a_half_turn_patch_is_the_patch_turned_by_180_degrees(scene):
    config = PatchConfig(size=32, scale=2.0)
    image7 = make_image7(scene.rgb, scene.depth, config)
    pair = jitter_grasps(scene.positives[:3], LabelJitter(copies=0, half_turn=True)).reshape(-1, 5)
    patches = np.asarray(extract_patches(image7, jnp.asarray(pair), config)).reshape(3, 2, 32, 32, 7)
    # Patch offsets are (i - P/2) * scale, so the half turn maps pixel i to P - i: row and column 0
    # have no partner, the rest is the other patch reversed along both axes.
    np.testing.assert_allclose(patches[:, 1, 1:, 1:], patches[:, 0, 1:, 1:][:, ::-1, ::-1], atol=1e-4)
    assert np.abs(patches[:, 1] - patches[:, 0]).max() > 0.1  # and not the same patch


def test_fit_model_with_half_turns_knows_each_label_both_ways_round(scene):
    _, params = init_vae(TINY)
    encoder = Encoder(params=params, vae_config=TINY, patch_config=PatchConfig(size=16, scale=8.0))
    grasps = np.concatenate([scene.positives[:2], scene.negatives[:2]])
    y = np.array([True, True, False, False])
    config = gp.GPConfig(num_inducing=16, steps=50)
    model = fit_model(encoder, [scene], [grasps], [y], config, jitter=LabelJitter(copies=1, half_turn=True))
    # Each label, 1 copy, both turned: the 2 positives are 8 regressors of the opening GP.
    assert int((model.opening.weights != 0).sum()) == 2 * 4
    np.testing.assert_allclose(np.exp(model.opening.log_mean), np.exp(np.log(scene.positives[:2, 3]).mean()), rtol=1e-5)
    turned = grasps.copy()
    turned[:, 2] += np.pi
    image7 = make_image7(scene.rgb, scene.depth, encoder.patch_config)
    for query in (grasps, turned):
        scores = np.asarray(gp.predict(model.classifier, encoder(image7, jnp.asarray(query)))[0])
        assert np.all(scores[:2] > 0.5) and np.all(scores[2:] < 0.5), scores
