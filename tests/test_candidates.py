"""The CV grasp-candidate generator: segmentation, candidate geometry, errors, one real scene."""

from __future__ import annotations

import dataclasses
import re

import cv2
import numpy as np
import pytest

from lgps_jax.candidates import (
    CandidateConfig,
    EdgeSkeletonGenerator,
    NoObjectError,
    UniformMaskSampler,
    cornell_background_dir,
    generate,
    segment,
)
from lgps_jax.candidates.points import thin
from lgps_jax.geometry import closing_axis, wrap_angle

H, W = 240, 320
CENTRE = np.array([160.0, 120.0])
LENGTH, THICKNESS = 140.0, 26.0
# Direction of the bar's long axis, counter-clockwise from x with y up (geometry's convention).
ALPHA = np.deg2rad(30.0)
TABLE = (232, 228, 222)


def empty_table(seed: int = 0) -> np.ndarray:
    """``(H, W, 3)`` uint8 white-ish table with sensor-like noise."""
    rng = np.random.default_rng(seed)
    return np.clip(np.array(TABLE) + rng.normal(0, 2.0, (H, W, 3)), 0, 255).astype(np.uint8)


def bar_corners() -> np.ndarray:
    """``(4, 2)`` corners (x, y) of the bar."""
    along = closing_axis(np.array(ALPHA))  # unit vector of the long axis in image (x, y)
    across = np.array([-along[1], along[0]])
    half_l, half_t = LENGTH / 2 * along, THICKNESS / 2 * across
    return np.stack([CENTRE - half_l - half_t, CENTRE + half_l - half_t, CENTRE + half_l + half_t, CENTRE - half_l + half_t])


def bar_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A blue rotated bar on the table: ``rgb (H, W, 3)``, ``depth (H, W)``, true mask ``(H, W)``."""
    truth = np.zeros((H, W), np.uint8)
    cv2.fillPoly(truth, [np.round(bar_corners()).astype(np.int32)], 1)
    rgb = empty_table()
    rgb[truth > 0] = (40, 70, 190)
    depth = np.ones((H, W), np.float32)
    return rgb, depth, truth > 0


def bar_coordinates(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(N, 2)`` -> their coordinates along and across the bar, from its centre."""
    along = closing_axis(np.array(ALPHA))
    across = np.array([-along[1], along[0]])
    d = xy - CENTRE
    return d @ along, d @ across


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_votes_give_grabcuts_four_classes():
    from lgps_jax.candidates.segmentation import vote_seeds

    # Pixels seen by 0, 1, 2, 3 of three cues, and one outside the region of interest.
    votes = np.array([[0, 1, 1, 1, 1], [0, 0, 1, 1, 1], [0, 0, 0, 1, 1]], bool)[:, None, :]
    roi = np.array([[True, True, True, True, False]])
    expected = [cv2.GC_BGD, cv2.GC_PR_BGD, cv2.GC_PR_FGD, cv2.GC_FGD, cv2.GC_BGD]
    np.testing.assert_array_equal(vote_seeds(votes, roi)[0], expected)
    # Two cues that disagree: a tie leans to "probably object".
    two = np.array([[0, 1, 1], [0, 0, 1]], bool)[:, None, :]
    np.testing.assert_array_equal(vote_seeds(two, np.ones((1, 3), bool))[0], [cv2.GC_BGD, cv2.GC_PR_FGD, cv2.GC_FGD])


def test_segment_finds_the_bar():
    rgb, depth, truth = bar_scene()
    mask = segment(rgb, depth, CandidateConfig())
    assert mask.shape == (H, W) and mask.dtype == bool
    assert iou(mask, truth) > 0.9


def test_segment_prefers_the_object_on_the_table_over_a_shadow_at_its_rim():
    rgb, depth, truth = bar_scene()
    rgb[:, :24] = (60, 50, 45)  # dark floor along the left side
    rgb[:70, 24:110] = (150, 146, 140)  # a large grey shadow on the table, touching the floor
    mask = segment(rgb, depth, CandidateConfig())
    assert iou(mask, truth) > 0.9


def test_segment_with_a_background_model(tmp_path):
    rgb, depth, truth = bar_scene()
    assert cornell_background_dir(tmp_path) is None
    folder = tmp_path / "backgrounds"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"pcdb{i:04d}r.png"), cv2.cvtColor(empty_table(seed=10 + i), cv2.COLOR_RGB2BGR))
    assert cornell_background_dir(tmp_path) == folder
    config = CandidateConfig(background_dir=str(folder))
    assert iou(segment(rgb, depth, config), truth) > 0.9


def test_candidates_lie_on_or_in_the_bar():
    rgb, depth, truth = bar_scene()
    poses = generate(rgb, depth)
    assert poses.dtype == np.float32 and poses.ndim == 2 and poses.shape[1] == 3
    assert 60 <= len(poses) <= 400
    along, across = bar_coordinates(poses[:, :2].astype(np.float64))
    # On the outline (allowing the segmentation's pixel of slack) or inside.
    assert np.all(np.abs(along) <= LENGTH / 2 + 2.5)
    assert np.all(np.abs(across) <= THICKNESS / 2 + 2.5)
    assert np.all((poses[:, 2] >= -np.pi / 2) & (poses[:, 2] < np.pi / 2))


def test_long_side_and_skeleton_grasps_close_across_the_bar():
    rgb, depth, _ = bar_scene()
    poses = generate(rgb, depth, CandidateConfig(angle_jitter=0.0))
    along, across = bar_coordinates(poses[:, :2].astype(np.float64))
    # Away from the ends (where the outline turns), on a long side or on the skeleton.
    middle = np.abs(along) < LENGTH / 2 - 10
    long_side = middle & (np.abs(np.abs(across) - THICKNESS / 2) < 2.5)
    skeleton = middle & (np.abs(across) < 2.5)
    assert long_side.sum() >= 2 * (LENGTH - 20) / 4 * 0.8  # both sides, one every ~4 px
    assert skeleton.sum() >= (LENGTH - 20) / 4 * 0.5
    error = np.abs(wrap_angle(poses[:, 2] - (ALPHA + np.pi / 2)))
    assert np.median(error[long_side]) < np.deg2rad(5)
    assert np.max(error[long_side]) < np.deg2rad(15)
    assert np.max(error[skeleton]) < np.deg2rad(15)


def test_jitter_has_the_configured_spread():
    rgb, depth, _ = bar_scene()
    exact = generate(rgb, depth, CandidateConfig(angle_jitter=0.0), seed=3)
    jittered = generate(rgb, depth, CandidateConfig(angle_jitter=0.4), seed=3)
    np.testing.assert_array_equal(exact[:, :2], jittered[:, :2])
    noise = wrap_angle(jittered[:, 2].astype(np.float64) - exact[:, 2])
    assert abs(np.std(noise) - 0.4) < 0.08
    assert abs(np.mean(noise)) < 0.1


def test_thin_keeps_points_at_least_spacing_apart_in_walking_order():
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.integers(-1, 2, (500, 2)), axis=0)
    kept = thin(walk, 4.0)
    assert kept[0] == 0 and np.all(np.diff(kept) > 0)
    pairwise = np.linalg.norm(walk[kept][:, None] - walk[kept][None], axis=-1)
    assert np.all(pairwise[np.triu_indices(len(kept), 1)] >= 4.0)
    # Every skipped point lies within the spacing of a point kept before it (none skipped needlessly).
    for i in np.setdiff1d(np.arange(len(walk)), kept):
        earlier = walk[kept[kept < i]]
        assert np.min(np.linalg.norm(earlier - walk[i], axis=1)) < 4.0


def test_generated_candidates_respect_spacing():
    rgb, depth, _ = bar_scene()
    config = CandidateConfig(spacing=6.0)
    poses = generate(rgb, depth, config)
    gaps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    # Edges and skeleton are two walks: only where one hands over to the other may a gap be short.
    assert np.count_nonzero(gaps < config.spacing) <= 1
    assert len(poses) < len(generate(rgb, depth, CandidateConfig(spacing=3.0)))


def test_seeds_are_deterministic_and_distinct():
    rgb, depth, _ = bar_scene()
    np.testing.assert_array_equal(generate(rgb, depth, seed=1), generate(rgb, depth, seed=1))
    assert not np.array_equal(generate(rgb, depth, seed=1), generate(rgb, depth, seed=2))


def test_max_candidates_caps_with_a_subset():
    rgb, depth, _ = bar_scene()
    full = generate(rgb, depth, CandidateConfig(angle_jitter=0.0))
    capped = generate(rgb, depth, CandidateConfig(angle_jitter=0.0, max_candidates=20))
    assert len(capped) == 20
    assert {tuple(p) for p in capped.tolist()} <= {tuple(p) for p in full.tolist()}


def test_uniform_sampler_stays_in_the_mask():
    rgb, depth, _ = bar_scene()
    config = CandidateConfig(uniform_count=500)
    poses = UniformMaskSampler(config)(rgb, depth, seed=0)
    mask = segment(rgb, depth, config)
    assert poses.shape == (500, 3) and poses.dtype == np.float32
    pixels = np.round(poses[:, :2]).astype(int)
    assert mask[pixels[:, 1], pixels[:, 0]].all()
    # Angles uniform on [-pi/2, pi/2): mean ~0, std ~pi/sqrt(12).
    assert abs(poses[:, 2].mean()) < 0.15
    assert abs(poses[:, 2].std() - np.pi / np.sqrt(12)) < 0.1
    assert not np.array_equal(poses, UniformMaskSampler(config)(rgb, depth, seed=1))


def test_a_channel_flipped_view_is_accepted():
    rgb, depth, _ = bar_scene()
    view = np.ascontiguousarray(rgb[..., ::-1])[..., ::-1]  # same colours, negative strides
    assert not view.flags.c_contiguous
    np.testing.assert_array_equal(generate(view, depth), generate(rgb, depth))


def test_generators_follow_the_protocol():
    rgb, depth, _ = bar_scene()
    config = CandidateConfig()
    np.testing.assert_array_equal(EdgeSkeletonGenerator(config)(rgb, depth, 0), generate(rgb, depth, config, seed=0))


@pytest.mark.parametrize("image", ["table", "black"])
def test_no_object_raises(image):
    rgb = empty_table() if image == "table" else np.zeros((H, W, 3), np.uint8)
    with pytest.raises(NoObjectError, match="no object found"):
        generate(rgb, np.ones((H, W), np.float32))


def test_a_speck_is_no_object():
    rgb = empty_table()
    rgb[100:104, 100:104] = (40, 70, 190)
    with pytest.raises(NoObjectError, match="min_object_area"):
        segment(rgb, np.ones((H, W), np.float32))


@pytest.mark.parametrize(
    "rgb, depth, message",
    [
        (np.zeros((H, W), np.uint8), np.ones((H, W), np.float32), r"rgb must have shape \(H, W, 3\)"),
        (np.zeros((H, W, 3), np.float32), np.ones((H, W), np.float32), "rgb must be uint8"),
        (np.zeros((H, W, 3), np.uint8), np.ones((H, W + 1), np.float32), r"depth must have shape \(240, 320\)"),
        (np.zeros((H, W, 3), np.uint8), np.ones((H, W), np.int32), "depth must be a float"),
        (np.zeros((H, W, 3), np.uint8), np.full((H, W), np.nan, np.float32), "non-finite"),
        (np.zeros((H, W, 3), np.uint8), np.zeros((H, W), np.float32), f"and {H * W} at or below 0"),
    ],
)
def test_bad_input_raises_value_error(rgb, depth, message):
    with pytest.raises(ValueError, match=message):
        generate(rgb, depth)


def test_bad_background_images_are_named(tmp_path):
    rgb, depth, _ = bar_scene()
    (tmp_path / "pcdb0001r.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="pcdb0001r.png could not be read"):
        segment(rgb, depth, CandidateConfig(background_dir=str(tmp_path)))
    (tmp_path / "pcdb0001r.png").unlink()
    cv2.imwrite(str(tmp_path / "pcdb0002r.png"), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="is 10x10, expected the scene's 320x240"):
        segment(rgb, depth, CandidateConfig(background_dir=str(tmp_path)))
    with pytest.raises(ValueError, match="expected a folder of empty-table"):
        segment(rgb, depth, CandidateConfig(background_dir=str(tmp_path / "missing")))


def test_config_is_frozen_and_checked():
    with pytest.raises(dataclasses.FrozenInstanceError):
        CandidateConfig().spacing = 2.0
    with pytest.raises(ValueError, match=r"spacing must be > 0, got 0.0"):
        CandidateConfig(spacing=0.0)
    with pytest.raises(ValueError, match=r"angle_jitter must be >= 0, got -0.1"):
        CandidateConfig(angle_jitter=-0.1)


def test_real_cornell_scene(cornell_root):
    from lgps_jax.data import load_cornell_scene

    scene = load_cornell_scene(cornell_root / "01" / "pcd0100r.png")
    background = cornell_background_dir(cornell_root)
    assert background == cornell_root / "backgrounds"
    poses = generate(scene.rgb, scene.depth, CandidateConfig(background_dir=str(background)))
    assert 50 <= len(poses) <= 2000
    # Most candidates lie where the labels are: within 25 px of the box around the positive rectangles.
    corners = scene.positive_rects.reshape(-1, 2)
    low, high = corners.min(axis=0) - 25, corners.max(axis=0) + 25
    inside = np.all((poses[:, :2] >= low) & (poses[:, :2] <= high), axis=1)
    assert inside.mean() > 0.9


def test_experiment_candidates_do_not_depend_on_earlier_grabcut_calls(cornell_root, monkeypatch):
    """GrabCut draws from OpenCV's process-wide RNG; the experiments' candidate sets reset it."""
    from experiments._common import scene_candidates
    from lgps_jax.data import load_cornell_scene

    scenes = [load_cornell_scene(cornell_root / "01" / f"pcd0{i}r.png") for i in (100, 146)]
    image = np.random.default_rng(0).integers(0, 255, (60, 80, 3), dtype=np.uint8)

    def other_grabcuts():  # unrelated calls that move the shared RNG on
        for _ in range(3):
            mask = np.full((60, 80), cv2.GC_PR_FGD, np.uint8)
            mask[:, :20] = cv2.GC_BGD
            cv2.grabCut(image, mask, None, np.zeros((1, 65)), np.zeros((1, 65)), 1, cv2.GC_INIT_WITH_MASK)

    first = scene_candidates(scenes, None, cornell_root)
    other_grabcuts()
    assert all(np.array_equal(a, b) for a, b in zip(first, scene_candidates(scenes, None, cornell_root)))
    # Without the reset the same calls change them.
    monkeypatch.setattr(cv2, "setRNGSeed", lambda seed: None)
    other_grabcuts()
    assert not all(np.array_equal(a, b) for a, b in zip(first, scene_candidates(scenes, None, cornell_root)))


def test_experiment_candidate_cache_is_read_back_and_a_broken_one_is_named(cornell_root, tmp_path, monkeypatch):
    import lgps_jax.candidates
    from experiments._common import scene_candidates
    from lgps_jax.data import DataError, load_cornell_scene

    scenes = [load_cornell_scene(cornell_root / "01" / "pcd0100r.png")]
    cache = tmp_path / "cache" / "candidates.npz"
    made = scene_candidates(scenes, cache, cornell_root)
    assert cache.is_file() and len(made[0]) > 0

    def no_generator(*args, **kwargs):
        raise AssertionError("the cache holds every scene asked for, so nothing is generated")

    monkeypatch.setattr(lgps_jax.candidates, "generate", no_generator)
    np.testing.assert_array_equal(scene_candidates(scenes, cache, cornell_root)[0], made[0])
    cache.write_bytes(cache.read_bytes()[:100])
    with pytest.raises(DataError, match=rf"^candidate cache {re.escape(str(cache))} cannot be read .*delete it"):
        scene_candidates(scenes, cache, cornell_root)
