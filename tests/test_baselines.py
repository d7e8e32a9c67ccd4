"""GG-CNN / GR-ConvNet baselines: networks, target maps, decoding, augmentation, training, protocol."""

from __future__ import annotations

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import skimage.filters
from flax import nnx

from lgps_jax.baselines import BaselineConfig, Labels, fallback_grasps, fit_and_predict, make_model, stack_rgbd
from lgps_jax.baselines.augment import crop_transform, make_example, warp
from lgps_jax.baselines.fit import _split_positives, checked_labels
from lgps_jax.baselines.layers import ConvTranspose
from lgps_jax.baselines.maps import decode, gaussian_blur, render_targets, transform_grasps
from lgps_jax.baselines.train import Targets, train
from lgps_jax.geometry import DEFAULT_HEIGHT, grasp_to_rect, wrap_angle

GGCNN = BaselineConfig.ggcnn(input_size=48, batch=4, lr=3e-3)
GRCONV = BaselineConfig.grconvnet(input_size=32, channels=4, n_residual=1, batch=4, lr=3e-3)


@pytest.mark.parametrize("config, channels", [(GGCNN, 1), (GRCONV, 4)])
def test_network_maps_have_input_size(config, channels):
    model = make_model(config, nnx.Rngs(0))
    x = jax.random.normal(jax.random.key(1), (2, config.input_size, config.input_size, channels))
    out = nnx.jit(lambda m, v: m(v))(model, x)
    assert out.shape == (2, config.input_size, config.input_size, 4)
    assert np.isfinite(np.asarray(out)).all()
    # Two different inputs must give two different outputs (the network is not constant).
    assert float(jnp.abs(out[0] - out[1]).max()) > 1e-4


@pytest.mark.parametrize("config, channels", [(GGCNN, 1), (GRCONV, 4)], ids=["ggcnn", "grconvnet"])
def test_bf16_convolutions_keep_float32_weights_and_maps_near_float32(config, channels):
    # Same initial weights (same Rngs): only the convolutions' arithmetic differs.
    full = make_model(config, nnx.Rngs(0))
    half = make_model(BaselineConfig(**{**config.__dict__, "compute_dtype": "bfloat16"}), nnx.Rngs(0))
    assert {leaf.dtype for leaf in jax.tree.leaves(nnx.state(half, nnx.Param))} == {jnp.dtype(jnp.float32)}
    x = jax.random.normal(jax.random.key(1), (2, config.input_size, config.input_size, channels))
    out_full, out_half = full(x), half(x)
    assert out_half.dtype == jnp.float32
    scale = float(jnp.abs(out_full).max())
    # bf16 keeps 8 bits of mantissa (relative step 2^-8 = 0.4 %); a few layers compound it.
    assert 0 < float(jnp.abs(out_half - out_full).max()) < 0.05 * scale


@pytest.mark.parametrize("kernel, stride", [(3, 2), (5, 2), (9, 3), (4, 2), (4, 3), (2, 2), (9, 1)])
def test_subpixel_transposed_convolution_equals_flax_conv_transpose(kernel, stride):
    ours = ConvTranspose(3, 5, kernel, stride, rngs=nnx.Rngs(0))
    ours.bias[...] = jnp.arange(5.0)
    reference = nnx.ConvTranspose(3, 5, (kernel, kernel), strides=stride, padding="SAME", rngs=nnx.Rngs(1))
    reference.kernel[...], reference.bias[...] = ours.kernel[...], ours.bias[...]
    x = jax.random.normal(jax.random.key(2), (2, 7, 6, 3))
    out = ours(x)
    assert out.shape == (2, 7 * stride, 6 * stride, 5)
    np.testing.assert_allclose(out, reference(x), atol=1e-5)
    # Same gradients with respect to the kernel: training sees the same function.
    grad = lambda m: nnx.grad(lambda m: jnp.sum(jnp.sin(m(x))))(m).kernel[...]
    np.testing.assert_allclose(grad(ours), grad(reference), atol=1e-4)


def test_paper_sized_networks_have_the_papers_weight_counts():
    counts = {}
    for config in (BaselineConfig.ggcnn(), BaselineConfig.grconvnet()):
        abstract = nnx.eval_shape(lambda c=config: make_model(c, nnx.Rngs(0)))
        counts[config.arch] = sum(x.size for x in jax.tree.leaves(nnx.state(abstract, nnx.Param)))
    assert counts["ggcnn"] == 62420  # the paper's "62,420 parameters"
    assert 1.85e6 < counts["grconvnet"] < 1.95e6  # the paper's "1.9M parameters"


@pytest.mark.parametrize(
    "overrides, word",
    [({"arch": "ggcnn", "input_size": 224}, "multiple of 12"), ({"input_size": 30}, "multiple of 4"),
     ({"arch": "resnet"}, "arch"), ({"zoom_range": (0.5, 1.5)}, "zoom_range"), ({"steps": 0}, "steps"),
     ({"compute_dtype": "float16"}, "compute_dtype")],
)
def test_config_rejects_bad_values(overrides, word):
    with pytest.raises(ValueError, match=word):
        BaselineConfig(**overrides)


def test_axis_aligned_rectangle_fills_exactly_its_centre_third():
    # Closing axis along x (theta 0): opening 33 -> a third is 11 around x = 30.5, i.e. x in [25, 36];
    # jaw 9 around y = 20, i.e. y in [16, 24].
    grasp = np.array([[30.5, 20.0, 0.0, 33.0, 9.0]], np.float32)
    maps = np.asarray(render_targets(grasp, jnp.array([True]), 48))
    expected = np.zeros((48, 48), bool)
    expected[16:25, 25:37] = True
    np.testing.assert_array_equal(maps[..., 0], expected.astype(np.float32))
    np.testing.assert_allclose(maps[expected, 3], 33.0 / 150.0, rtol=1e-6)
    # Background: angle 0 (cos 1, sin 0) and width 0, as both papers' code leaves it.
    np.testing.assert_allclose(maps[~expected, 1:], np.tile([1.0, 0.0, 0.0], ((~expected).sum(), 1)))

    # Closing axis along y: the third now runs along y, the jaw along x; cos 2t = -1.
    vertical = np.array([[30.0, 20.25, -np.pi / 2, 33.0, 9.0]], np.float32)
    maps = np.asarray(render_targets(vertical, jnp.array([True]), 48))
    expected = np.zeros((48, 48), bool)
    expected[15:26, 26:35] = True
    np.testing.assert_array_equal(maps[..., 0], expected.astype(np.float32))
    np.testing.assert_allclose(maps[expected, 1], -1.0, atol=1e-6)
    np.testing.assert_allclose(maps[expected, 2], 0.0, atol=1e-6)


def test_rotated_rectangle_matches_fillpoly_and_carries_its_angle():
    theta = 0.6
    grasp = np.array([[40.0, 36.0, theta, 60.0, 20.0]], np.float32)
    compact = grasp.copy()
    compact[0, 3] /= 3
    maps = np.asarray(render_targets(grasp, jnp.array([True]), 80))
    reference = np.zeros((80, 80), np.uint8)
    cv2.fillPoly(reference, [np.round(grasp_to_rect(compact)[0] * 16).astype(np.int32)], 1, shift=4)
    inside = maps[..., 0] == 1
    # Same shape up to the boundary pixels each rasteriser rounds its own way.
    assert np.sum(inside != reference.astype(bool)) <= 0.15 * reference.sum()
    np.testing.assert_allclose(maps[inside, 1], np.cos(2 * theta), atol=1e-6)
    np.testing.assert_allclose(maps[inside, 2], np.sin(2 * theta), atol=1e-6)
    # Openings above 150 px are clipped to 1 in the width map.
    wide_grasp = grasp.copy()
    wide_grasp[0, 3] = 200.0
    wide = np.asarray(render_targets(wide_grasp, jnp.array([True]), 80))
    np.testing.assert_allclose(wide[wide[..., 0] == 1, 3], 1.0)


def test_later_rectangles_win_where_they_overlap_and_padding_draws_nothing():
    grasps = np.array([[20.0, 20.0, 0.0, 30.0, 10.0], [22.0, 20.0, -0.3, 45.0, 10.0], [5.0, 5.0, 0.0, 30.0, 10.0]], np.float32)
    maps = np.asarray(render_targets(grasps, jnp.array([True, True, False]), 40))
    assert maps[20, 21, 0] == 1.0
    np.testing.assert_allclose(maps[20, 21, 3], 45.0 / 150.0, rtol=1e-6)
    np.testing.assert_allclose(maps[20, 21, 2], np.sin(-0.6), atol=1e-6)
    assert maps[5, 5, 0] == 0.0  # the masked third grasp
    assert np.asarray(render_targets(grasps, jnp.zeros(3, bool), 40))[..., 0].sum() == 0


@pytest.mark.parametrize("sigma", [1.0, 2.0])
def test_gaussian_blur_matches_skimage(sigma):
    image = np.random.default_rng(0).random((30, 37)).astype(np.float32)
    expected = skimage.filters.gaussian(image, sigma=sigma, preserve_range=True)
    np.testing.assert_allclose(np.asarray(gaussian_blur(jnp.asarray(image), sigma)), expected, atol=1e-5)


def _peak_maps(size, row, col, theta, width):
    maps = np.zeros((size, size, 4), np.float32)
    maps[row, col, 0] = 1.0
    maps[..., 1] = np.cos(2 * theta)
    maps[..., 2] = np.sin(2 * theta)
    maps[..., 3] = width / 150.0
    return jnp.asarray(maps)


def test_decode_reads_the_peak_and_undoes_crop_and_zoom():
    config = BaselineConfig.ggcnn(input_size=48)
    # Crop of a 120 x 160 scene around (100, 80): top-left (76, 56); zoom 0.5 about the input centre 23.5.
    transform = crop_transform(jnp.array([100.0, 80.0]), 0.0, 0.5, (120, 160), 48)
    grasp = np.asarray(decode(config, _peak_maps(48, 20, 30, 0.4, 45.0), transform))
    expected = [76 + 23.5 + (30 - 23.5) * 0.5, 56 + 23.5 + (20 - 23.5) * 0.5, 0.4, 45.0 * 0.5, DEFAULT_HEIGHT]
    np.testing.assert_allclose(grasp, expected, rtol=1e-5, atol=1e-4)

    # A crop clamped at the image border (centre too close to the left/top edge), then a quarter turn.
    transform = crop_transform(jnp.array([10.0, 5.0]), np.pi / 2, 1.0, (120, 160), 48)
    grasp = np.asarray(decode(config, _peak_maps(48, 20, 30, 0.4, 45.0), transform))
    # Input (30, 20) -> un-rotate about (10, 5): rotated point (30, 20) relative (20, 15) turned back by -90 deg.
    offset = np.array([20.0, 15.0])
    back = np.array([[0.0, -1.0], [1.0, 0.0]]) @ offset  # inverse of [[cos, sin], [-sin, cos]] at 90 deg
    np.testing.assert_allclose(grasp[:2], np.array([10.0, 5.0]) + back, atol=1e-4)
    np.testing.assert_allclose(grasp[2], wrap_angle(0.4 - np.pi / 2), atol=1e-5)
    np.testing.assert_allclose(grasp[3], 45.0, rtol=1e-5)


def test_decode_prefers_the_filtered_peak_over_a_lone_spike():
    config = BaselineConfig.ggcnn(input_size=48)
    maps = np.array(_peak_maps(48, 10, 10, 0.0, 30.0))
    maps[10, 10, 0] = 1.2  # a one-pixel spike
    maps[30:36, 30:36, 0] = 1.0  # a broad blob, higher after the 2-pixel Gaussian
    grasp = np.asarray(decode(config, jnp.asarray(maps), jnp.eye(3)))
    assert 30 <= grasp[0] <= 35 and 30 <= grasp[1] <= 35


def _bar_scene(grasp, shape=(96, 128)):
    """A scene whose depth is 1 on the grasp's compact rectangle and 0 elsewhere, textured RGB."""
    compact = np.array(grasp, np.float32)
    compact[3] /= 3
    depth = np.zeros(shape, np.float32)
    cv2.fillPoly(depth, [np.round(grasp_to_rect(compact) * 16).astype(np.int32)], 1.0, shift=4)
    rgb = np.random.default_rng(1).integers(0, 255, (*shape, 3), dtype=np.uint8)
    return stack_rgbd(rgb[None], depth[None])[0]


def test_quarter_turn_moves_image_and_targets_together():
    grasp = np.array([70.0, 40.0, 0.3, 48.0, 14.0], np.float32)
    image = jnp.asarray(_bar_scene(grasp))
    transform = crop_transform(jnp.array([64.0, 48.0]), np.pi / 2, 0.8, image.shape[:2], 48)
    moved = np.asarray(transform_grasps(transform, jnp.asarray(grasp)))
    np.testing.assert_allclose(moved[2], wrap_angle(0.3 + np.pi / 2), atol=1e-6)
    np.testing.assert_allclose(moved[3:], grasp[3:] / 0.8, rtol=1e-5)
    crop = np.asarray(warp(image, transform, 48))
    maps = np.asarray(render_targets(moved[None], jnp.array([True]), 48))
    inside = maps[..., 0] == 1
    assert inside.sum() > 30
    # Quality pixels sit on the (resampled) depth bar, nearly all of them.
    assert np.mean(crop[inside, 3] > 0.5) > 0.9
    assert np.mean(crop[~inside, 3] > 0.5) < 0.05
    # The drawn angle is the turned one; decoding the targets gives back the scene grasp.
    np.testing.assert_allclose(np.arctan2(maps[inside, 2], maps[inside, 1]) / 2, moved[2], atol=1e-5)
    decoded = np.asarray(decode(GGCNN, jnp.asarray(maps), transform))
    np.testing.assert_allclose(decoded[:2], grasp[:2], atol=1.5)
    np.testing.assert_allclose(wrap_angle(decoded[2] - grasp[2]), 0.0, atol=1e-4)
    np.testing.assert_allclose(decoded[3], grasp[3], rtol=0.02)


def test_random_augmentation_keeps_inputs_and_targets_aligned():
    grasp = np.array([70.0, 40.0, -0.7, 48.0, 14.0], np.float32)
    image = jnp.asarray(_bar_scene(grasp))
    keys = jax.random.split(jax.random.key(3), 8)
    example = jax.vmap(lambda k: make_example(GRCONV, image, jnp.asarray(grasp[None]), jnp.array([True]), k))
    inputs, targets = example(keys)
    inside = np.asarray(targets[..., 0]) == 1
    depth = np.asarray(inputs[..., 0])  # normalised: bar above the mean, table below
    for b in range(8):
        assert inside[b].sum() > 0
        assert np.mean(depth[b][inside[b]] > 0) > 0.9
    # Turns of 0/90/180/270 degrees all leave the angle's double-angle encoding on the label's axis set.
    angles = np.arctan2(np.asarray(targets[..., 2])[inside], np.asarray(targets[..., 1])[inside]) / 2
    turns = np.round(wrap_angle(angles - grasp[2]) / (np.pi / 2))
    np.testing.assert_allclose(wrap_angle(angles - grasp[2] - turns * np.pi / 2), 0.0, atol=1e-5)
    # The RGB channels are normalised per crop: scalar mean 0.
    np.testing.assert_allclose(np.asarray(inputs[..., 1:]).mean(axis=(1, 2, 3)), 0.0, atol=1e-5)


def _tiny_problem(n_runs):
    grasps = [np.array([60.0, 44.0, 0.4, 40.0, 12.0]), np.array([66.0, 50.0, -0.9, 36.0, 12.0])]
    images = np.stack([_bar_scene(g) for g in grasps])
    targets = Targets(
        jnp.tile(jnp.arange(2, dtype=jnp.int32), (n_runs, 1)),
        jnp.tile(jnp.asarray(np.stack(grasps), jnp.float32)[:, None], (n_runs, 1, 1, 1)),
        jnp.ones((n_runs, 2, 1), bool),
    )
    return images, targets


@pytest.mark.parametrize("config", [GGCNN, GRCONV], ids=["ggcnn", "grconvnet"])
def test_a_few_steps_decrease_the_loss(config):
    images, targets = _tiny_problem(2)
    config = BaselineConfig(**{**config.__dict__, "steps": 60, "eval_every": 20, "patience": 10})
    trained = train(config, images, targets, targets, jax.random.key(0))
    assert trained.train_loss.shape == (3, 2) and trained.val_history.shape == (3, 2)
    assert np.all(trained.train_loss[-1] < 0.8 * trained.train_loss[0])
    # The kept weights are the best validated ones.
    np.testing.assert_array_equal(trained.best_step, (np.argmin(trained.val_history, axis=0) + 1) * 20)


def test_train_refuses_a_run_without_positives():
    images, targets = _tiny_problem(2)
    empty = targets._replace(mask=targets.mask.at[1].set(False))
    with pytest.raises(ValueError, match=r"runs \[1\] have no positive"):
        train(GGCNN, images, empty, targets, jax.random.key(0))


def test_positives_split_five_ways_and_negatives_are_dropped():
    config = BaselineConfig.ggcnn(input_size=48)
    grasp = np.tile(np.arange(12, dtype=np.float32)[:, None], (1, 5))
    labels = Labels(np.arange(12) % 3, grasp, np.arange(12) % 4 != 3)  # 9 positives
    (train_scene, train_grasp), (val_scene, val_grasp) = _split_positives(config, labels, 3, seed=0, run=0)
    assert len(val_grasp) == 2 and len(train_grasp) == 7  # ceil(9 / 5) validate
    used = np.concatenate([train_grasp[:, 0], val_grasp[:, 0]])
    np.testing.assert_array_equal(np.sort(used), [0, 1, 2, 4, 5, 6, 8, 9, 10])
    np.testing.assert_array_equal(np.concatenate([train_scene, val_scene]), used.astype(int) % 3)
    # One positive: nothing to validate on.
    (_, one), (_, none) = _split_positives(config, Labels(np.array([1]), grasp[:1], np.array([True])), 3, 0, 0)
    assert len(one) == 1 and len(none) == 0


def test_fit_and_predict_falls_back_without_positives_and_learns_with_them():
    grasp = np.array([64.0, 48.0, 0.5, 45.0, 14.0], np.float32)
    scene = _bar_scene(grasp)
    rgb = scene[None, ..., :3].astype(np.uint8).repeat(2, 0)
    depth = scene[None, ..., 3].repeat(2, 0)
    labels = [
        Labels(np.array([0, 1, 1]), np.stack([grasp, grasp, grasp]), np.array([True, True, False])),
        Labels(np.array([0]), grasp[None], np.array([False])),  # negatives only
        Labels(np.zeros(0, int), np.zeros((0, 5), np.float32), np.zeros(0, bool)),  # budget 0
    ]
    config = BaselineConfig.ggcnn(input_size=48, steps=20, eval_every=10, batch=4, lr=3e-3)
    fitted = fit_and_predict(config, rgb, depth, labels, rgb[:1], depth[:1], seed=0)
    out = fitted.grasp
    assert out.shape == (3, 1, 5)
    # The trained run keeps a validated step (20 steps, validated every 10); the others trained nothing.
    assert fitted.best_step[0] in (10, 20) and fitted.best_step[1:].tolist() == [-1, -1]
    np.testing.assert_array_equal(out[1:], np.stack([fallback_grasps(config, (96, 128), 1)] * 2))
    np.testing.assert_allclose(fallback_grasps(config, (96, 128), 1)[0], [64.0, 48.0, 0.0, 60.0, DEFAULT_HEIGHT])
    assert np.isfinite(out[0]).all() and out[0, 0, 4] == DEFAULT_HEIGHT
    # The learned grasp lands inside the 48-pixel crop around the image centre.
    assert abs(out[0, 0, 0] - 64.0) <= 24 and abs(out[0, 0, 1] - 48.0) <= 24


def test_fit_and_predict_names_bad_inputs():
    config = BaselineConfig.ggcnn(input_size=48)
    rgb = np.zeros((2, 96, 128, 3), np.uint8)
    depth = np.ones((2, 96, 128), np.float32)
    good = [Labels(np.array([0]), np.array([[60.0, 40.0, 0.0, 30.0, 10.0]]), np.array([True]))]
    bad_depth = depth.copy()
    bad_depth[1, 3, 4] = np.nan
    with pytest.raises(ValueError, match="depth of scene 1 has 1 non-finite"):
        fit_and_predict(config, rgb, bad_depth, good, rgb, depth, seed=0)
    with pytest.raises(ValueError, match=r"expected rgb \(S, H, W, 3\)"):
        fit_and_predict(config, rgb[0], depth, good, rgb, depth, seed=0)
    with pytest.raises(ValueError, match="scene index 5"):
        fit_and_predict(config, rgb, depth, [good[0]._replace(scene=np.array([5]))], rgb, depth, seed=0)
    with pytest.raises(ValueError, match="non-finite positive grasps"):
        fit_and_predict(config, rgb, depth, [good[0]._replace(grasp=np.full((1, 5), np.nan))], rgb, depth, seed=0)
    with pytest.raises(ValueError, match="one each per label"):
        fit_and_predict(config, rgb, depth, [good[0]._replace(positive=np.array([True, False]))], rgb, depth, seed=0)


def test_label_check_names_caller_run_and_value_and_may_ignore_negatives():
    grasp = np.array([[60.0, 40.0, 0.0, 30.0, 10.0], [np.nan, 40.0, 0.0, 30.0, 10.0]], np.float32)
    labels = Labels(np.array([0, 1]), grasp, np.array([True, False]))
    scene, kept, positive = checked_labels(labels, 2, "caller_x", 3, positives_only=True)
    np.testing.assert_array_equal(scene, [0])
    np.testing.assert_array_equal(kept, grasp[:1])
    assert positive.tolist() == [True]
    with pytest.raises(ValueError, match=r"caller_x: run 3 has non-finite grasps \[\[nan"):
        checked_labels(labels, 2, "caller_x", 3)
    with pytest.raises(ValueError, match=r"caller_x: run 3 labels scene index -1; expected 0 <= index < 2"):
        checked_labels(labels._replace(scene=np.array([1, -1])), 2, "caller_x", 3)


def test_vmapped_runs_train_exactly_like_looped_runs():
    # The accelerator path (vmap over runs) and the CPU path (loop) must be the same computation.
    images, targets = _tiny_problem(2)
    results = []
    for vmap_runs in (True, False):
        config = BaselineConfig.ggcnn(input_size=48, batch=2, steps=2, eval_every=2, vmap_runs=vmap_runs)
        results.append(train(config, images, targets, targets, jax.random.key(5)))
    vmapped, looped = results
    np.testing.assert_allclose(vmapped.train_loss, looped.train_loss, rtol=1e-4)
    np.testing.assert_allclose(vmapped.val_history, looped.val_history, rtol=1e-4)
    for a, b in zip(jax.tree.leaves(vmapped.params), jax.tree.leaves(looped.params)):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-5)
    # Two runs are two different networks (own initialisation and augmentation).
    assert not np.allclose(vmapped.train_loss[:, 0], vmapped.train_loss[:, 1])


@pytest.mark.slow
def test_ggcnn_learns_where_and_at_which_angle_to_grasp_synthetic_bars():
    """From 12 scenes of one bar each, GG-CNN finds the grasp on 16 scenes (4 unseen) after 3000 steps.

    After 600 steps (measured) the peaks already sit on the bars but 12 of 16 angles are still the
    background's 0: the maps learn where before how, which is why the sweep validates with patience.
    """
    rng = np.random.default_rng(0)
    grasps = np.stack([[rng.uniform(70, 122), rng.uniform(50, 94), rng.uniform(-1.5, 1.5), rng.uniform(25, 40), 14.0]
                       for _ in range(16)]).astype(np.float32)
    depth = np.zeros((16, 144, 192), np.float32)
    for d, g in zip(depth, grasps):
        bar = np.array([g[0], g[1], g[2], 0.8 * g[3], 70.0], np.float32)  # long across the closing axis
        cv2.fillPoly(d, [np.round(grasp_to_rect(bar) * 16).astype(np.int32)], 0.2, shift=4)
    rgb = np.full((16, 144, 192, 3), 100, np.uint8)
    config = BaselineConfig.ggcnn(input_size=96, steps=3000, eval_every=100, patience=100)
    labels = [Labels(np.arange(12), grasps[:12], np.ones(12, bool))]
    out = fit_and_predict(config, rgb[:12], depth[:12], labels, rgb, depth, seed=0).grasp[0]
    distance = np.hypot(*(out[:, :2] - grasps[:, :2]).T)
    angle = np.abs(wrap_angle(out[:, 2] - grasps[:, 2]))
    assert np.median(distance) < 8.0
    assert np.sum(angle < np.deg2rad(30)) >= 10
