"""select() end to end on real Cornell scenes with a tiny (untrained) VAE."""

from __future__ import annotations

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax import gp
from lgps_jax.data import load_cornell
from lgps_jax.geometry import closing_axis
from lgps_jax.label_jitter import LabelJitter, jitter_grasps
from lgps_jax.patches import PatchConfig, make_image7
from lgps_jax.select import Encoder, choose_from_codes, fit_model, grasp_height, select
from lgps_jax.vae import VAEConfig, init_vae

TINY = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)


@pytest.fixture(scope="module")
def scenes(cornell_root):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_cornell(cornell_root, scene_ids=["pcd0100", "pcd0101"])


@pytest.fixture(scope="module")
def encoder():
    _, params = init_vae(TINY)
    return Encoder(params=params, vae_config=TINY, patch_config=PatchConfig(size=16, scale=8.0))


def test_select_end_to_end(scenes, encoder):
    train, test = scenes
    model = fit_model(encoder, [train], [np.concatenate([train.positives, train.negatives])],
                      [np.r_[np.ones(len(train.positives), bool), np.zeros(len(train.negatives), bool)]],
                      gp.GPConfig(num_inducing=16, steps=50))
    sel = select(test, model, seed=0)
    n = len(sel.candidates)
    assert sel.scores.shape == (n,) and n > 10
    assert np.all((sel.scores >= 0) & (sel.scores <= 1))
    # The choice follows the model's selection rule (default: the lower confidence bound), the
    # returned scores are probabilities either way.
    codes = model.encoder(make_image7(test.rgb, test.depth, encoder.patch_config), jnp.asarray(sel.candidates))
    _, mean, var = gp.predict(model.classifier, codes)
    assert model.gp_config.selection == "lcb"
    assert sel.index == int(np.argmax(mean - model.gp_config.lcb_sd * np.sqrt(var)))
    # The GP query alone, on those codes, is the compiled selection's second half.
    n_pad = len(codes)
    grasp, z, index, scores = choose_from_codes(model, codes, jnp.asarray(test.depth, jnp.float32),
                                                jnp.asarray(sel.candidates), jnp.ones(n_pad, bool), jax.random.key(0))
    assert int(index) == sel.index and float(z) == pytest.approx(sel.z, abs=1e-5)
    np.testing.assert_allclose(np.asarray(grasp), sel.grasp, atol=1e-4)
    np.testing.assert_allclose(np.asarray(scores), sel.scores, atol=1e-5)
    by_probability = dataclasses.replace(model, gp_config=dataclasses.replace(model.gp_config, selection="probability"))
    assert select(test, by_probability, seed=0).index == int(np.argmax(sel.scores))
    np.testing.assert_allclose(sel.grasp[:3], sel.candidates[sel.index], atol=1e-5)
    assert sel.grasp[4] == 38.0
    assert 5.0 < sel.grasp[3] < 200.0  # an opening from the positives' regression
    # z: the closest depth in the opening x 5 px crop, against a brute-force scan of that crop.
    x, y, theta, width = sel.grasp[:4]
    along = np.asarray(closing_axis(np.float32(theta)))
    across = np.array([-along[1], along[0]])
    pts = [(x, y) + u * along + v * across for u in np.linspace(-width / 2, width / 2, 200) for v in range(-2, 3)]
    brute = min(test.depth[int(round(py)), int(round(px))] for px, py in pts)
    assert sel.z == pytest.approx(brute, abs=0.02)
    assert sel.z <= float(test.depth[int(round(y)), int(round(x))]) + 1e-3


def test_zero_labels_select_random_candidates(scenes, encoder):
    model = fit_model(encoder, [], [], [], gp.GPConfig(num_inducing=8, steps=5))
    picks = {select(scenes[1], model, seed=s).index for s in range(6)}
    assert len(picks) > 1  # a seeded random choice, not always the first candidate
    assert select(scenes[1], model, seed=3).index == select(scenes[1], model, seed=3).index
    np.testing.assert_allclose(select(scenes[1], model).grasp[3], gp.GPConfig().default_opening)


def test_grasp_height_on_a_step():
    depth = jnp.ones((40, 60), jnp.float32).at[:, 30:].set(0.5)
    assert float(grasp_height(depth, jnp.array([20.0, 20.0, 0.0, 30.0, 38.0]))) == pytest.approx(0.5, abs=1e-5)
    assert float(grasp_height(depth, jnp.array([10.0, 20.0, 0.0, 10.0, 38.0]))) == pytest.approx(1.0, abs=1e-5)


def test_fit_model_rejects_malformed_labels(scenes, encoder):
    with pytest.raises(ValueError, match=r"pcd0100 has 3 grasps but labels of shape \(2,\)"):
        fit_model(encoder, [scenes[0]], [scenes[0].positives[:3]], [np.ones(2, bool)])
    grasps = scenes[0].positives[:3]
    for bad, message in ((grasps[:, :3], r"are float32 \(3, 3\); expected finite \(K, 5\)"),
                         (grasps * np.nan, r"are float32 \(3, 5\) with non-finite values")):
        with pytest.raises(ValueError, match=rf"fit_model: the grasps of scene pcd0100 {message}"):
            fit_model(encoder, [scenes[0]], [bad], [np.ones(3, bool)])
    with pytest.raises(ValueError, match=r"the labels of scene pcd0100 hold \[0, 2\]; expected bool"):
        fit_model(encoder, [scenes[0]], [grasps], [np.array([0, 2, 2])])
    with pytest.raises(ValueError, match="1 scenes, 0 grasp arrays and 0 label arrays"):
        fit_model(encoder, [scenes[0]], [], [])


def test_fit_model_pads_labels_to_a_power_of_two_and_fits_as_unpadded(scenes, encoder):
    config = gp.GPConfig(num_inducing=16, steps=30)
    train = scenes[0]
    alone = LabelJitter.off()  # each label its one training code

    def labels(k):
        return [np.concatenate([train.positives[:k], train.negatives[:1]])], [np.r_[np.ones(k, bool), False]]

    fits_before = gp.fit._cache_size()
    model = fit_model(encoder, [train], *labels(3), config, jitter=alone, implicit=None)
    fit_model(encoder, [train], *labels(4), config, jitter=alone, implicit=None)
    # 4 and 5 labels pad to the same 64 rows: one compiled fit for both.
    assert gp.fit._cache_size() - fits_before <= 1
    grasps, y = labels(3)
    image7 = make_image7(train.rgb, train.depth, encoder.patch_config)
    codes = encoder(image7, jnp.asarray(jitter_grasps(grasps[0], alone).reshape(-1, 5)))
    unpadded = gp.fit(codes, y[0].astype(np.float32), np.ones(len(codes), bool), jax.random.key(0), config)
    query = encoder(make_image7(scenes[1].rgb, scenes[1].depth, encoder.patch_config), jnp.asarray(scenes[1].positives))
    np.testing.assert_allclose(gp.predict(model.classifier, query)[0], gp.predict(unpadded, query)[0], atol=1e-4)


def test_fit_model_trains_on_the_implicit_negatives_of_scenes_with_two_positives(scenes, encoder):
    import cv2

    from lgps_jax.candidates import NoObjectError, generate
    from lgps_jax.implicit_negatives import ImplicitNegatives, draw, matches_each, qualifying

    config, alone, implicit = gp.GPConfig(num_inducing=16, steps=30), LabelJitter.off(), ImplicitNegatives(per_positive=2)
    train = scenes[0]
    grasps = np.concatenate([train.positives[:3], train.negatives[:1]])
    y = np.r_[np.ones(3, bool), False]
    rng = np.random.default_rng(1)
    poses = np.c_[rng.uniform(200, 440, 40), rng.uniform(150, 330, 40), rng.uniform(-1.5, 1.5, 40)].astype(np.float32)
    poses[:3] = train.positives[:3, :3]  # on the positives: never negatives
    model = fit_model(encoder, [train], [grasps], [y], config, jitter=alone, implicit=implicit, candidates=[poses])
    # The same fit by hand: the labels' codes, then the drawn candidates' codes as negatives.
    passed = qualifying(poses, np.ones(40, bool), grasps[:3], np.ones(3, bool),
                        np.asarray(matches_each(jnp.asarray(poses), jnp.asarray(grasps[:3]))), implicit)
    picked = draw(passed, 3, np.random.default_rng(implicit.seed), implicit)
    assert len(picked) == 6 and not set(picked.tolist()) & {0, 1, 2}
    image7 = make_image7(train.rgb, train.depth, encoder.patch_config)
    codes = encoder(image7, jnp.asarray(np.concatenate([grasps[:, :3], poses[picked]])))
    by_hand = gp.fit(codes, np.r_[y, np.zeros(6)].astype(np.float32), np.ones(10, bool), jax.random.key(0), config)
    query = encoder(make_image7(scenes[1].rgb, scenes[1].depth, encoder.patch_config), jnp.asarray(scenes[1].positives))
    np.testing.assert_allclose(gp.predict(model.classifier, query)[0], gp.predict(by_hand, query)[0], atol=1e-4)
    # One positive says nothing about the scene's other candidates: the plain fit.
    one = [grasps[2:]], [y[2:]]
    np.testing.assert_array_equal(
        gp.predict(fit_model(encoder, [train], *one, config, jitter=alone, implicit=implicit, candidates=[poses]).classifier, query)[0],
        gp.predict(fit_model(encoder, [train], *one, config, jitter=alone, implicit=None).classifier, query)[0])
    # Without candidates given (the default), the generator's, made as select makes them (GrabCut
    # draws from OpenCV's process-wide RNG: both start from the same state).
    cv2.setRNGSeed(0)
    made = generate(train.rgb, train.depth, seed=0)
    cv2.setRNGSeed(0)
    np.testing.assert_array_equal(
        gp.predict(fit_model(encoder, [train], [grasps], [y], config, jitter=alone, implicit=implicit).classifier, query)[0],
        gp.predict(fit_model(encoder, [train], [grasps], [y], config, jitter=alone, implicit=implicit,
                             candidates=[made]).classifier, query)[0])
    # A labelled scene where the generator finds no object: the error names it and the way out.
    blank = dataclasses.replace(train, rgb=np.zeros_like(train.rgb))
    with pytest.raises(NoObjectError, match=r"fit_model: scene pcd0100 \(.*pcd0100r.png\): no object found.*implicit=None"):
        fit_model(encoder, [blank], [grasps], [y], config, jitter=alone, implicit=implicit)
    with pytest.raises(ValueError, match="2 candidate arrays for 1 scenes; expected one per scene"):
        fit_model(encoder, [train], [grasps], [y], config, implicit=implicit, candidates=[poses, poses])
    with pytest.raises(ValueError, match=r"candidates of scene pcd0100 have shape \(40, 2\); expected \(C, 3\)"):
        fit_model(encoder, [train], [grasps], [y], config, implicit=implicit, candidates=[poses[:, :2]])
