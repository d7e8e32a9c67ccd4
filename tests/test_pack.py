"""Scene packs: a lossless-RGB, quantised-depth archive of scenes, and merging packs shipped in parts."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from lgps_jax.data.errors import DataError
from lgps_jax.data.pack import load_pack, merge_packs, pack_scenes
from lgps_jax.data.scene import Scene


def _scene(i: int) -> Scene:
    rng = np.random.default_rng(i)
    rect = rng.uniform(0, 60, (2, 4, 2)).astype(np.float32)
    return Scene(scene_id=f"pcd{i:04d}", object_id=i % 3, rgb=rng.integers(0, 256, (48, 64, 3), dtype=np.uint8),
                 depth=rng.uniform(0.03, 2.04, (48, 64)).astype(np.float32), positive_rects=rect,
                 negative_rects=rect[:1] + 1, path=Path(f"/data/01/pcd{i:04d}r.png"))


def _assert_same(got: Scene, want: Scene, depth_step: float = 1e-4):
    assert (got.scene_id, got.object_id, got.path) == (want.scene_id, want.object_id, want.path)
    np.testing.assert_array_equal(got.rgb, want.rgb)  # lossless WebP
    np.testing.assert_allclose(got.depth, want.depth, atol=depth_step / 2 + 1e-6)
    np.testing.assert_array_equal(got.positive_rects, want.positive_rects)
    np.testing.assert_array_equal(got.negative_rects, want.negative_rects)


def test_pack_round_trip_keeps_rgb_labels_and_paths_exactly_and_depth_to_its_step(tmp_path):
    scenes = [_scene(i) for i in range(3)]
    pack_scenes(scenes, tmp_path / "p.npz")
    for got, want in zip(load_pack(tmp_path / "p.npz"), scenes, strict=True):
        _assert_same(got, want)


def test_merged_parts_equal_the_whole_pack(tmp_path):
    scenes = [_scene(i) for i in range(5)]
    pack_scenes(scenes[:2], tmp_path / "a.npz")
    pack_scenes(scenes[2:], tmp_path / "b.npz")
    merge_packs([tmp_path / "a.npz", tmp_path / "b.npz"], tmp_path / "all.npz")
    for got, want in zip(load_pack(tmp_path / "all.npz"), scenes, strict=True):
        _assert_same(got, want)


def test_parts_with_different_depth_steps_do_not_merge(tmp_path):
    pack_scenes([_scene(0)], tmp_path / "a.npz")
    pack_scenes([_scene(1)], tmp_path / "b.npz", depth_step=1e-3)
    with pytest.raises(DataError, match=r"^merge_packs: .*b\.npz has depth_step 0\.001.*expected one depth step"):
        merge_packs([tmp_path / "a.npz", tmp_path / "b.npz"], tmp_path / "all.npz")


def test_depth_beyond_16_bits_and_broken_files_are_named(tmp_path):
    deep = _scene(0)
    deep.depth[0, 0] = 7.0
    with pytest.raises(DataError, match=r"pcd0000 depth spans .*7.*expected 0\.\.6\.5535"):
        pack_scenes([deep], tmp_path / "deep.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    np.save(tmp_path / "array.npy", np.zeros(3))
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    for name, reason in (("bad.npz", "cannot be read"), ("array.npy", "cannot be read .*holds one ndarray"),
                         ("other.npz", "is corrupt or not a scene pack: 'meta"), ("missing.npz", "no such file")):
        for call in (lambda: load_pack(tmp_path / name), lambda: merge_packs([tmp_path / name], tmp_path / "x.npz")):
            with pytest.raises(DataError, match=rf"^scene pack .*{re.escape(name)}:? {reason}"):
                call()


def test_lossy_rgb_is_smaller_and_close(tmp_path):
    # Smooth texture, as in camera images: lossy WebP is then much smaller and close.
    scenes = [_scene(i) for i in range(2)]
    for i, s in enumerate(scenes):
        noise = np.random.default_rng(i).integers(0, 256, s.rgb.shape).astype(np.float32)
        s.rgb[:] = np.clip((cv2.GaussianBlur(noise, (0, 0), 3) - 128) * 6 + 128, 0, 255).astype(np.uint8)
    pack_scenes(scenes, tmp_path / "exact.npz")
    pack_scenes(scenes, tmp_path / "lossy.npz", rgb_quality=90)
    rgb_bytes = {name: sum(f[k].nbytes for k in f.files if k.startswith("rgb"))
                 for name in ("exact", "lossy") for f in [np.load(tmp_path / f"{name}.npz")]}
    assert rgb_bytes["lossy"] < 0.5 * rgb_bytes["exact"]
    for got, want in zip(load_pack(tmp_path / "lossy.npz"), scenes, strict=True):
        assert 0 < np.abs(got.rgb.astype(int) - want.rgb).mean() < 6.0
        np.testing.assert_array_equal(got.positive_rects, want.positive_rects)
