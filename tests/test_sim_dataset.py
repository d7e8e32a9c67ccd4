"""The simulated dataset in the Cornell layout, read back through lgps_jax.data.load_cornell."""

import lgps_jax  # noqa: F401
import lgps_jax.sim  # noqa: F401  (sets MUJOCO_GL before mujoco loads)

import csv
import json

import cv2
import numpy as np
import pytest
import tifffile

from lgps_jax.data import load_cornell
from lgps_jax.geometry import rect_to_grasp
from lgps_jax.sim.camera import Camera
from lgps_jax.sim.dataset import DatasetConfig, scene_id, views_per_object, write_dataset
from lgps_jax.sim.drop import DropConfig
from lgps_jax.sim.objects import make_object
from lgps_jax.sim.rules import rule_for


@pytest.fixture(scope="module")
def tiny(menagerie_root, tmp_path_factory):
    root = tmp_path_factory.mktemp("sim_dataset")
    objects = (make_object("hammer", 0), make_object("mug", 1))
    config = DatasetConfig(n_scenes=3, drop=DropConfig(settle_time=0.5))
    ids = write_dataset(root, config, objects, menagerie_root=menagerie_root)
    return root, ids, objects


def test_layout_and_objects_csv(tiny):
    root, ids, objects = tiny
    assert ids == ["pcd0100", "pcd0101", "pcd0102"]
    for sid in ids:
        for suffix in ("r.png", "d.tiff", "cpos.txt", "cneg.txt", "sim.json", "parts.png"):
            assert (root / "01" / f"{sid}{suffix}").is_file()
    with (root / "objects.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [(r["scene"], r["object_id"], r["object_name"]) for r in rows] == [
        ("pcd0100", "0", "hammer_0"), ("pcd0101", "0", "hammer_0"), ("pcd0102", "1", "mug_1")]


def test_round_trip_through_the_cornell_loader(tiny):
    root, ids, objects = tiny
    scenes = load_cornell(root)
    assert [s.scene_id for s in scenes] == ids
    assert [s.object_id for s in scenes] == [0, 0, 1]
    for s in scenes:
        meta = json.loads((root / "01" / f"{s.scene_id}sim.json").read_text())
        assert Camera.from_dict(meta["camera"]) == Camera()
        depth = tifffile.imread(root / "01" / f"{s.scene_id}d.tiff")
        assert depth.dtype == np.float32
        np.testing.assert_array_equal(s.depth, depth)
        assert 0.5 < s.depth.min() < 0.65 and s.depth.max() == pytest.approx(0.65, abs=1e-4)
        assert s.rgb.shape == (480, 640, 3) and s.rgb.std() > 5
        assert len(s.positives) > 0 and len(s.negatives) > 0
        # positives sit on the rule's allowed parts, negatives on its forbidden ones
        parts = cv2.imread(str(root / "01" / f"{s.scene_id}parts.png"), cv2.IMREAD_UNCHANGED).astype(int) - 1
        names = [p["name"] for p in meta["parts"]]
        rule = meta["rule"]
        for grasps, allowed in ((s.positives, rule["grasp"]), (s.negatives, rule["avoid"])):
            under = parts[np.rint(grasps[:, 1]).astype(int), np.rint(grasps[:, 0]).astype(int)]
            assert {names[i] for i in under} <= set(allowed)
        assert rule == {"grasp": list(rule_for(objects[s.object_id]).grasp),
                        "avoid": list(rule_for(objects[s.object_id]).avoid)}
        # rectangles survive the text format to 0.01 px
        np.testing.assert_allclose(rect_to_grasp(s.positive_rects)[:, 3], s.positives[:, 3])


def test_deterministic(tiny, menagerie_root, tmp_path):
    root, ids, objects = tiny
    write_dataset(tmp_path, DatasetConfig(n_scenes=1, drop=DropConfig(settle_time=0.5)), objects[:1],
                  menagerie_root=menagerie_root)
    assert (tmp_path / "01" / "pcd0100cpos.txt").read_text() == (root / "01" / "pcd0100cpos.txt").read_text()


def test_numbering_and_spread():
    assert scene_id(123) == ("01", "pcd0123") and scene_id(205) == ("02", "pcd0205")
    assert views_per_object(28, 91) == [4] * 7 + [3] * 21
    with pytest.raises(ValueError, match="at least one view per object"):
        views_per_object(28, 10)


def test_baselines_join_the_sim_sweep_judged_by_the_part_rule(tiny, tmp_path):
    """A baselines run added to the sim sweep's results: each choice judged by the part rule, the
    per-replicate mean as for the sweep's own methods, its earlier lines replaced, other methods kept."""
    from experiments.sim_sweep import add_baselines

    root, ids, _ = tiny
    scenes = load_cornell(root)
    test_scenes = [[0, 2], [1, 2]]  # (R, T) scene indices
    sweep, base = tmp_path / "sweep", tmp_path / "base"
    sweep.mkdir(), base.mkdir()
    lgps_line = json.dumps({"method": "LGPS", "budget": "4", "replicate": 0, "scene": ids[0]}) + "\n"
    (sweep / "sim_predictions.jsonl").write_text(lgps_line + json.dumps({"method": "GG-CNN", "old": True}) + "\n")
    (sweep / "sim_sweep.json").write_text(json.dumps({"LGPS": {"4": {"mean": 50.0, "std": 0.0, "n_labels": [4, 4],
                                                                            "part_rule_mean": 50.0, "part_rule_std": 0.0}},
                                                      "_meta": {"test_scenes": test_scenes, "vae": "v.msgpack"}}))
    # replicate 0 picks a positive on both scenes, replicate 1 a negative on its first scene only
    picks = {(0, 0): scenes[0].positives[0], (0, 1): scenes[2].positives[0],
             (1, 0): scenes[1].negatives[0], (1, 1): scenes[2].positives[0]}
    lines = [json.dumps({"method": "GG-CNN", "budget": "4", "n_labels": 4, "replicate": r,
                         "scene": ids[test_scenes[r][t]], **dict(zip(("x", "y", "theta", "width", "height"),
                                                                     map(float, g))), "correct": True})
             for (r, t), g in picks.items()]
    (base / "baselines_predictions.jsonl").write_text("\n".join(lines) + "\n")
    (base / "baselines_sweep.json").write_text(json.dumps({
        "GG-CNN": {"4": {"mean": 100.0, "std": 0.0, "n_labels": [4, 4]}},
        "_meta": {"test_scenes": test_scenes, "budgets": ["4"], "machine": {"backend": "gpu"}}}))

    summary = add_baselines(base, sweep, "sim", scenes)
    assert summary["GG-CNN"]["4"]["part_rule_mean"] == pytest.approx(75.0)  # replicates 100 % and 50 %
    assert summary["GG-CNN"]["4"]["part_rule_std"] == pytest.approx(25.0)
    stored = json.loads((sweep / "sim_sweep.json").read_text())
    assert stored["LGPS"]["4"]["mean"] == 50.0 and stored["_meta"]["baselines"]["machine"] == {"backend": "gpu"}
    rows = [json.loads(line) for line in (sweep / "sim_predictions.jsonl").read_text().splitlines()]
    assert rows[0] == json.loads(lgps_line) and not any(r.get("old") for r in rows)
    assert [r["on_rule"] for r in rows[1:]] == [True, True, False, True]
    assert (sweep / "sim_sweep.png").stat().st_size > 0

    (base / "baselines_sweep.json").write_text(json.dumps({"GG-CNN": {}, "_meta": {"test_scenes": [[0, 1], [1, 2]]}}))
    with pytest.raises(SystemExit, match="test scenes are not those of"):
        add_baselines(base, sweep, "sim", scenes)
