"""Data loaders (Cornell, Jacquard), their error paths, and the object-wise split with label draws."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image

from lgps_jax.data import (
    DataError,
    DataWarning,
    Scene,
    draw_label_sets,
    draw_labels,
    label_pool,
    load_cornell,
    load_cornell_scene,
    load_jacquard,
    object_split,
)
from lgps_jax.data.readers import fill_depth_holes, read_depth
from lgps_jax.geometry import rect_to_grasp, wrap_angle

# --------------------------------------------------------------------------------------------- Cornell


@pytest.fixture(scope="module")
def cornell(cornell_root):
    """(scenes, warning messages) of the real folder 01."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scenes = load_cornell(cornell_root)
    return scenes, [str(w.message) for w in caught if issubclass(w.category, DataWarning)]


def _raw_rect_counts(folder: Path, suffix: str) -> tuple[int, int]:
    """(all rectangles, rectangles with a non-finite corner) over every ``*{suffix}`` file, read by numpy."""
    total = bad = 0
    for path in folder.glob(f"*{suffix}"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy warns about the empty pcd0154cneg.txt
            corners = np.loadtxt(path, ndmin=2).reshape(-1, 4, 2)
        total += len(corners)
        bad += int((~np.isfinite(corners).all(axis=(1, 2))).sum())
    return total, bad


def test_cornell_scenes_ids_shapes_dtypes(cornell, cornell_root):
    scenes, _ = cornell
    assert len(scenes) == 100
    assert [s.scene_id for s in scenes] == sorted(p.name[:7] for p in (cornell_root / "01").glob("pcd*r.png"))
    assert scenes[0].scene_id == "pcd0100" and scenes[-1].scene_id == "pcd0199"
    for s in scenes:
        assert s.rgb.shape == (480, 640, 3) and s.rgb.dtype == np.uint8
        assert s.depth.shape == (480, 640) and s.depth.dtype == np.float32
        assert np.isfinite(s.depth).all()
        for rects in (s.positive_rects, s.negative_rects):
            assert rects.dtype == np.float32 and rects.ndim == 3 and rects.shape[1:] == (4, 2)
            assert np.isfinite(rects).all()
        assert s.path == cornell_root / "01" / f"{s.scene_id}r.png"
    # The empty negative file of the original data gives an empty (0, 4, 2) array.
    assert (cornell_root / "01" / "pcd0154cneg.txt").read_text().strip() == ""
    assert scenes[54].scene_id == "pcd0154" and scenes[54].negative_rects.shape == (0, 4, 2)


def test_cornell_rgb_is_rgb_order_and_depth_matches_file(cornell, cornell_root):
    scene = cornell[0][7]
    # Pillow decodes independently of OpenCV and returns RGB; equality proves the BGR -> RGB swap.
    np.testing.assert_array_equal(scene.rgb, np.asarray(Image.open(scene.path).convert("RGB")))
    depth_path = cornell_root / "01" / f"{scene.scene_id}d.tiff"
    np.testing.assert_array_equal(scene.depth, tifffile.imread(depth_path))
    # Channels differ somewhere, so a missing swap could not pass by accident.
    assert (scene.rgb[..., 0] != scene.rgb[..., 2]).any()


def test_cornell_counts_are_readme_minus_skipped_nan_rectangles(cornell, cornell_root):
    scenes, messages = cornell
    n_pos, bad_pos = _raw_rect_counts(cornell_root / "01", "cpos.txt")
    n_neg, bad_neg = _raw_rect_counts(cornell_root / "01", "cneg.txt")
    assert (n_pos, n_neg) == (476, 292)  # the README's counts
    assert bad_pos > 0
    assert sum(len(s.positive_rects) for s in scenes) == 476 - bad_pos
    assert sum(len(s.negative_rects) for s in scenes) == 292 - bad_neg
    assert len(messages) == bad_pos + bad_neg
    assert {m.split(":")[0].rsplit("/", 1)[-1] for m in messages} == {"pcd0132cpos.txt", "pcd0165cpos.txt"}
    assert all("rectangle" in m and "skipped" in m for m in messages)
    # The index each warning names is the NaN rectangle's index in its file.
    for m in messages:
        path = Path(m.split(":")[0])
        index = int(m.split("rectangle ")[1].split()[0])
        assert not np.isfinite(np.loadtxt(path).reshape(-1, 4, 2)[index]).all()


def test_cornell_object_ids_from_csv(cornell, cornell_root):
    scenes, _ = cornell
    rows = [line.split(",") for line in (cornell_root / "objects.csv").read_text().splitlines()[1:]]
    expected = {scene: int(obj) for scene, obj, _ in rows}
    assert {s.scene_id: s.object_id for s in scenes} == expected
    assert len({s.object_id for s in scenes}) == 25


def test_cornell_subset_and_numbered_folder_root(cornell, cornell_root):
    by_id = {s.scene_id: s for s in cornell[0]}
    with pytest.warns(DataWarning, match="pcd0132cpos.txt"):
        subset = load_cornell(cornell_root / "01", scene_ids=["pcd0132", "pcd0101"])
    assert [s.scene_id for s in subset] == ["pcd0101", "pcd0132"]
    for s in subset:
        assert s.object_id == by_id[s.scene_id].object_id  # objects.csv found one level up
        np.testing.assert_array_equal(s.positive_rects, by_id[s.scene_id].positive_rects)
        np.testing.assert_array_equal(s.rgb, by_id[s.scene_id].rgb)
    one = load_cornell_scene(cornell_root / "01" / "pcd0101r.png")
    assert one.object_id is None
    np.testing.assert_array_equal(one.negative_rects, by_id["pcd0101"].negative_rects)
    with pytest.raises(DataError, match="pcd9999"):
        load_cornell(cornell_root, scene_ids=["pcd9999"])
    with pytest.raises(TypeError, match="expected a collection of ids"):
        load_cornell(cornell_root, scene_ids="pcd0100")


# ------------------------------------------------------------------------------------ Cornell errors


@pytest.fixture()
def cornell_copy(cornell_root, tmp_path):
    """A one-scene copy (pcd0100) in tmp_path/01, without objects.csv."""
    folder = tmp_path / "01"
    folder.mkdir()
    for suffix in ("r.png", "d.tiff", "cpos.txt", "cneg.txt"):
        shutil.copy(cornell_root / "01" / f"pcd0100{suffix}", folder)
    return folder


def test_cornell_copy_loads_without_objects_csv(cornell_copy):
    (scene,) = load_cornell(cornell_copy.parent)
    assert scene.scene_id == "pcd0100" and scene.object_id is None
    with pytest.raises(ValueError, match="pcd0100.*object_id"):
        object_split([scene], seed=0)
    (cornell_copy.parent / "objects.csv").write_text("scene,object_id,object_name\npcd0100,seven,mug\n")
    with pytest.raises(DataError, match=r"objects\.csv, line 2: object_id 'seven'; expected an integer"):
        load_cornell(cornell_copy.parent)
    (cornell_copy.parent / "objects.csv").write_text("scene,object_id,object_name\npcd0100,7,mug\n")
    assert load_cornell(cornell_copy)[0].object_id == 7  # numbered folder as root: csv one level up


def test_cornell_missing_depth(cornell_copy):
    (cornell_copy / "pcd0100d.tiff").unlink()
    with pytest.raises(DataError, match=r"pcd0100d\.tiff: file not found"):
        load_cornell(cornell_copy.parent)


def test_cornell_missing_rgb_is_reported(cornell_copy):
    (cornell_copy / "pcd0100r.png").unlink()
    with pytest.raises(DataError, match=r"pcd0100r\.png: file not found"):
        load_cornell(cornell_copy.parent)


def test_cornell_truncated_label_file(cornell_copy):
    path = cornell_copy / "pcd0100cpos.txt"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")
    expected = rf"pcd0100cpos\.txt: {len(lines) - 1} corner lines; expected a multiple of 4"
    with pytest.raises(DataError, match=expected):
        load_cornell(cornell_copy.parent)


def test_cornell_unparsable_label_line(cornell_copy):
    path = cornell_copy / "pcd0100cneg.txt"
    lines = path.read_text().splitlines()
    lines[2] = "12.5 abc"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"pcd0100cneg\.txt, line 3: '12\.5 abc'; expected 2 numbers"):
        load_cornell(cornell_copy.parent)


def test_cornell_corrupt_png(cornell_copy):
    path = cornell_copy / "pcd0100r.png"
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(DataError, match=r"pcd0100r\.png: OpenCV could not decode"):
        load_cornell(cornell_copy.parent)


def test_cornell_wrong_image_shape(cornell_copy):
    cv2.imwrite(str(cornell_copy / "pcd0100r.png"), np.zeros((240, 320, 3), np.uint8))
    expected = r"pcd0100r\.png: image shape \(240, 320, 3\); expected \(480, 640, 3\)"
    with pytest.raises(DataError, match=expected):
        load_cornell(cornell_copy.parent)
    cv2.imwrite(str(cornell_copy / "pcd0100r.png"), np.zeros((480, 640), np.uint8))
    with pytest.raises(DataError, match=r"pcd0100r\.png: image is uint8 of shape \(480, 640\)"):
        load_cornell(cornell_copy.parent)


def test_cornell_nan_depth(cornell_copy):
    path = cornell_copy / "pcd0100d.tiff"
    depth = tifffile.imread(path)
    depth[10, 20] = np.nan
    tifffile.imwrite(path, depth)
    expected = r"pcd0100d\.tiff: depth has 1 non-finite values and 0 at or below 0 \(first nan at row 10, column 20\)"
    with pytest.raises(DataError, match=expected):
        load_cornell(cornell_copy.parent)
    depth[10, 20] = 1.0
    depth[30:32, 40] = 0.0  # a sensor's other code for no depth
    tifffile.imwrite(path, depth)
    expected = r"pcd0100d\.tiff: depth has 0 non-finite values and 2 at or below 0 \(first 0\.0 at row 30, column 40\)"
    with pytest.raises(DataError, match=expected + ".*--fill-depth-holes"):
        load_cornell(cornell_copy.parent)


def test_fill_depth_holes_inpaints_a_sensor_s_holes_and_keeps_the_rest(cornell_copy):
    path = cornell_copy / "pcd0100d.tiff"
    depth = tifffile.imread(path)
    holes = np.zeros(depth.shape, bool)
    holes[200:240, 300:360] = True  # a block on the object, as a shiny surface leaves
    holes[0, :] = True  # a border row
    holes[np.random.default_rng(0).random(depth.shape) < 0.05] = True  # speckle
    holey = depth.copy()
    holey[holes] = np.nan
    holey[holes & (np.arange(depth.shape[1]) % 3 == 1)] = 0.0  # sensors also write zeros
    holey[holes & (np.arange(depth.shape[1]) % 3 == 2)] = np.inf
    tifffile.imwrite(path, holey)

    filled = read_depth(path, fill_holes=True)
    assert filled.dtype == np.float32 and filled.shape == depth.shape
    np.testing.assert_array_equal(filled[~holes], depth[~holes])  # measured depth untouched
    error = np.abs(filled[holes] - depth[holes])
    assert np.isfinite(filled).all() and error.mean() < 0.01 and error.max() < 0.25, (error.mean(), error.max())
    assert depth[~holes].min() <= filled.min() and filled.max() <= depth[~holes].max()
    np.testing.assert_array_equal(fill_depth_holes(holey), filled)
    np.testing.assert_array_equal(fill_depth_holes(depth), depth)  # nothing to fill

    refused = r"pcd0100d\.tiff: depth has \d+ non-finite values and \d+ at or below 0.*fill_holes=True"
    with pytest.raises(DataError, match=refused):
        read_depth(path)  # the strict default still refuses holes
    with pytest.raises(DataError, match=r"cam\.tiff: every one of the 12 depth values is a hole"):
        fill_depth_holes(np.zeros((3, 4), np.float32), source="cam.tiff")
    with pytest.raises(DataError, match=r"depth of shape \(3, 4, 2\); expected \(H, W\)"):
        fill_depth_holes(np.ones((3, 4, 2), np.float32))


def test_cornell_corrupt_tiff_and_empty_root(cornell_copy, tmp_path):
    (cornell_copy / "pcd0100d.tiff").write_bytes(b"not a tiff at all")
    with pytest.raises(DataError, match=r"pcd0100d\.tiff: could not read the TIFF"):
        load_cornell(cornell_copy.parent)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataError, match="no Cornell scenes found"):
        load_cornell(empty)
    with pytest.raises(DataError, match="folder not found"):
        load_cornell(tmp_path / "absent")


# --------------------------------------------------------------------------------------------- Jacquard

# x; y; theta (degrees, image coordinates); opening; jaw size
_JACQUARD_LINES = ["30.5;20.0;30.0;12.0;5.0", "10.0;25.0;-75.0;8.0;3.0", "20.0;15.0;90.0;10.0;4.0"]


def _write_jacquard_view(folder: Path, i: int, depth_kind: str, depth_value: float, lines: list[str]):
    name = folder.name
    folder.mkdir(exist_ok=True)
    rgb = np.zeros((32, 48, 3), np.uint8)
    rgb[..., 0] = 200  # red in RGB order
    cv2.imwrite(str(folder / f"{i}_{name}_RGB.png"), rgb[..., ::-1])
    depth = np.full((32, 48), depth_value, np.float32)
    tifffile.imwrite(folder / f"{i}_{name}_{depth_kind}_depth.tiff", depth)
    (folder / f"{i}_{name}_grasps.txt").write_text("\n".join(lines) + "\n")


def test_jacquard_round_trip(tmp_path):
    _write_jacquard_view(tmp_path / "b_obj", 0, "perfect", 1.5, _JACQUARD_LINES)
    _write_jacquard_view(tmp_path / "b_obj", 0, "stereo", 9.0, _JACQUARD_LINES)  # perfect wins
    _write_jacquard_view(tmp_path / "a_obj", 1, "stereo", 2.5, _JACQUARD_LINES[:1])
    _write_jacquard_view(tmp_path / "a_obj", 0, "stereo", 2.5, _JACQUARD_LINES[1:])
    scenes = load_jacquard(tmp_path)
    assert [(s.scene_id, s.object_id) for s in scenes] == [("0_a_obj", 0), ("1_a_obj", 0), ("0_b_obj", 1)]
    assert [float(s.depth[0, 0]) for s in scenes] == [2.5, 2.5, 1.5]
    scene = scenes[2]
    assert scene.rgb.shape == (32, 48, 3)
    assert (scene.rgb[..., 0] == 200).all() and (scene.rgb[..., 2] == 0).all()
    assert scene.negative_rects.shape == (0, 4, 2) and scene.positive_rects.shape == (3, 4, 2)

    raw = np.array([[float(v) for v in line.split(";")] for line in _JACQUARD_LINES])
    grasps = rect_to_grasp(scene.positive_rects)
    np.testing.assert_allclose(grasps[:, [0, 1, 3, 4]], raw[:, [0, 1, 3, 4]], atol=1e-4)
    np.testing.assert_allclose(grasps[:, 2], wrap_angle(-np.deg2rad(raw[:, 2])), atol=1e-5)
    # Jacquard's angle is in image coordinates (y down): the closing edge p0 -> p1 runs along
    # (cos theta, sin theta) on screen, up to the half-turn symmetry of a grasp.
    edge = scene.positive_rects[:, 1] - scene.positive_rects[:, 0]
    edge /= np.linalg.norm(edge, axis=1, keepdims=True)
    on_screen = np.stack([np.cos(np.deg2rad(raw[:, 2])), np.sin(np.deg2rad(raw[:, 2]))], axis=1)
    np.testing.assert_allclose(np.abs((edge * on_screen).sum(axis=1)), 1.0, atol=1e-5)
    # And the jaw edge p1 -> p2 is perpendicular to it.
    jaw = scene.positive_rects[:, 2] - scene.positive_rects[:, 1]
    np.testing.assert_allclose((jaw * edge).sum(axis=1), 0.0, atol=1e-4)


def test_jacquard_errors(tmp_path):
    folder = tmp_path / "obj"
    _write_jacquard_view(folder, 0, "perfect", 1.0, _JACQUARD_LINES[:1] + ["1;2;3;4"])
    expected = r"0_obj_grasps\.txt, line 2: '1;2;3;4'; expected 5 numbers separated by ';'"
    with pytest.raises(DataError, match=expected):
        load_jacquard(tmp_path)
    (folder / "0_obj_grasps.txt").write_text("1;2;nan;4;5\n" + _JACQUARD_LINES[0] + "\n")
    with pytest.warns(DataWarning, match=r"0_obj_grasps\.txt: grasp 0"):
        (scene,) = load_jacquard(tmp_path)
    assert scene.positive_rects.shape == (1, 4, 2)
    (folder / "0_obj_perfect_depth.tiff").unlink()
    expected = r"0_obj_perfect_depth\.tiff: file not found \(nor 0_obj_stereo_depth\.tiff\)"
    with pytest.raises(DataError, match=expected):
        load_jacquard(tmp_path)
    tifffile.imwrite(folder / "0_obj_stereo_depth.tiff", np.ones((16, 48), np.float32))
    expected = r"0_obj_stereo_depth\.tiff: depth shape \(16, 48\); expected \(32, 48\)"
    with pytest.raises(DataError, match=expected):
        load_jacquard(tmp_path)


# ------------------------------------------------------------------------------------------------ split


def _toy_scene(scene_id: str, object_id: int | None, n_pos: int = 2, n_neg: int = 1) -> Scene:
    rng = np.random.default_rng(list(scene_id.encode()))
    return Scene(
        scene_id=scene_id,
        object_id=object_id,
        rgb=np.zeros((4, 4, 3), np.uint8),
        depth=np.zeros((4, 4), np.float32),
        positive_rects=rng.uniform(0, 100, (n_pos, 4, 2)).astype(np.float32),
        negative_rects=rng.uniform(0, 100, (n_neg, 4, 2)).astype(np.float32),
    )


def test_object_split_on_cornell(cornell):
    scenes, _ = cornell
    objects = np.array([s.object_id for s in scenes])
    split = object_split(scenes, seed=0)
    assert split.test_indices.shape == (25,)
    np.testing.assert_array_equal(objects[split.test_indices], np.unique(objects))  # one per object, in order
    assert np.intersect1d(split.test_indices, split.pool_indices).size == 0
    np.testing.assert_array_equal(np.union1d(split.test_indices, split.pool_indices), np.arange(100))
    again = object_split(scenes, seed=0)
    np.testing.assert_array_equal(again.test_indices, split.test_indices)
    np.testing.assert_array_equal(again.pool_indices, split.pool_indices)
    others = [object_split(scenes, seed=s).test_indices for s in range(1, 4)]
    assert all(not np.array_equal(o, split.test_indices) for o in others)


def test_object_split_is_uniform_over_views():
    scenes = [_toy_scene(f"s{i}", object_id=0) for i in range(4)] + [_toy_scene("t", object_id=1)]
    picks = np.array([object_split(scenes, seed=s).test_indices for s in range(2000)])
    np.testing.assert_array_equal(picks[:, 1], 4)  # the single-view object always goes to test
    freq = np.bincount(picks[:, 0], minlength=4) / len(picks)
    np.testing.assert_allclose(freq, 0.25, atol=0.04)  # ~5 standard deviations


def test_object_split_errors():
    with pytest.raises(ValueError, match=r"\['b'\] have no object_id"):
        object_split([_toy_scene("a", 0), _toy_scene("b", None)], seed=0)
    with pytest.raises(ValueError, match="no scenes"):
        object_split([], seed=0)


def test_label_pool_gathers_every_rectangle_of_the_pool():
    scenes = [_toy_scene("a", 0, 2, 1), _toy_scene("b", 0, 0, 3), _toy_scene("c", 1, 4, 0)]
    pool = label_pool(scenes, np.array([2, 0]))
    assert pool.grasps.shape == (7, 5) and pool.grasps.dtype == np.float32
    np.testing.assert_array_equal(pool.scene_index, [2, 2, 2, 2, 0, 0, 0])
    np.testing.assert_array_equal(pool.is_positive, [True] * 4 + [True, True, False])
    np.testing.assert_allclose(pool.grasps[:4], scenes[2].positives)
    np.testing.assert_allclose(pool.grasps[4:6], scenes[0].positives)
    np.testing.assert_allclose(pool.grasps[6:], scenes[0].negatives)
    empty = label_pool(scenes, np.array([], int))
    assert empty.grasps.shape == (0, 5)
    assert empty.is_positive.shape == empty.scene_index.shape == (0,)


def test_label_pool_on_cornell_split(cornell):
    scenes, _ = cornell
    split = object_split(scenes, seed=3)
    pool = label_pool(scenes, split.pool_indices)
    pool_scenes = [scenes[i] for i in split.pool_indices]
    assert pool.is_positive.sum() == sum(len(s.positive_rects) for s in pool_scenes)
    assert (~pool.is_positive).sum() == sum(len(s.negative_rects) for s in pool_scenes)
    assert np.isin(pool.scene_index, split.pool_indices).all()
    assert not np.isin(pool.scene_index, split.test_indices).any()
    assert (pool.grasps[:, 3] > 0).all() and (np.abs(pool.grasps[:, 2]) <= np.pi / 2).all()


def test_draw_labels():
    draw = draw_labels(50, 20, seed=7)
    assert draw.shape == (20,) and len(np.unique(draw)) == 20 and draw.min() >= 0 and draw.max() < 50
    np.testing.assert_array_equal(draw, draw_labels(50, 20, seed=7))
    assert not np.array_equal(draw, draw_labels(50, 20, seed=8))
    np.testing.assert_array_equal(draw_labels(50, 10, seed=7), draw[:10])  # nested
    assert sorted(draw_labels(50, 50, seed=1)) == list(range(50))
    with pytest.raises(ValueError, match="budget 51 for a pool of 50 labels"):
        draw_labels(50, 51, seed=0)
    with pytest.raises(ValueError, match="budget 0"):
        draw_labels(50, 0, seed=0)


def test_draw_label_sets_are_nested_padded_and_masked():
    budgets = [5, 10, 20]
    sets = draw_label_sets(30, budgets, n_replicates=4, seed=11)
    assert sets.indices.shape == sets.mask.shape == (3, 4, 20)
    np.testing.assert_array_equal(sets.mask.sum(axis=-1), np.repeat(np.array(budgets)[:, None], 4, axis=1))
    assert sets.mask[:, :, 0].all() and not sets.mask[0, :, 5:].any()
    assert ((sets.indices >= 0) & (sets.indices < 30)).all()  # padding is gatherable
    for b, n in enumerate(budgets):
        for r in range(4):
            chosen = sets.indices[b, r][sets.mask[b, r]]
            assert len(np.unique(chosen)) == n
            np.testing.assert_array_equal(chosen, sets.indices[-1, r, :n])  # nested in the largest budget
    assert len({tuple(sets.indices[-1, r]) for r in range(4)}) == 4  # replicates differ
    again = draw_label_sets(30, budgets, n_replicates=4, seed=11)
    np.testing.assert_array_equal(again.indices, sets.indices)
    with pytest.raises(ValueError, match="budget 31 for a pool of 30"):
        draw_label_sets(30, [10, 31], n_replicates=2, seed=0)
    with pytest.raises(ValueError, match="n_replicates = 0"):
        draw_label_sets(30, [10], n_replicates=0, seed=0)
