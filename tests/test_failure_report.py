"""The failure report: which wrong choices a positive's opening would have fixed, and how far off they are."""

from __future__ import annotations

import json

import numpy as np
import pytest

from experiments.failure_report import (OPENING_SCALES, accuracy_by_opening_scale, main, miss_geometry, object_names,
                                        opening_fixable, report, wrong_by_object)

POSITIVE = np.array([[320.0, 240.0, 0.0, 40.0, 20.0]], np.float32)


def _row(scene, x, theta, width, correct):
    return {"method": "LGPS", "budget": "10", "scene": scene, "x": x, "y": 240.0, "theta": theta, "width": width,
            "height": 38.0, "correct": correct}


def test_too_wide_on_the_label_is_opening_fixable_and_far_off_is_not():
    too_wide = np.array([320.0, 240.0, 0.0, 160.0, 38.0], np.float32)
    assert opening_fixable(too_wide, POSITIVE)
    beside = np.array([400.0, 240.0, 0.0, 40.0, 38.0], np.float32)
    assert not opening_fixable(beside, POSITIVE)
    crossed = np.array([320.0, 240.0, np.pi / 2, 160.0, 38.0], np.float32)  # right place, wrong axis
    assert not opening_fixable(crossed, POSITIVE)
    d, a = miss_geometry(np.array([323.0, 244.0, np.pi / 3, 40.0, 38.0]), POSITIVE)
    assert abs(d - 5.0) < 1e-4 and abs(a - 60.0) < 1e-3


def test_report_counts_only_wrong_rows_per_cell():
    rows = [_row("a", 320.0, 0.0, 160.0, False), _row("a", 400.0, 0.0, 40.0, False), _row("a", 320.0, 0.0, 40.0, True)]
    cell = report(rows, {"a": POSITIVE})["LGPS"]["10"]
    assert (cell["n"], cell["wrong"], cell["opening_fixable"]) == (3, 2, 1)
    assert cell["distance_px_median"] == 40.0


def test_opening_scale_sweep_rescores_every_prediction_against_its_own_scene():
    # 100 x 38 on a 40 x 20 label: IoU 800 / 3800 = 0.21, a miss; scaled by 0.8, 800 / 3040 = 0.26, a hit.
    # 40 x 38 on it: IoU 0.53, a hit at every scale. A third scene with no positive never matches.
    preds = np.array([[320.0, 240.0, 0.0, 100.0, 38.0], [320.0, 240.0, 0.0, 40.0, 38.0],
                      [320.0, 240.0, 0.0, 40.0, 38.0]], np.float32)
    acc = accuracy_by_opening_scale(preds, [POSITIVE, POSITIVE, POSITIVE[:0]])
    expected = {0.8: 200 / 3, 0.9: 100 / 3, 1.0: 100 / 3, 1.1: 100 / 3, 1.2: 100 / 3}
    np.testing.assert_allclose(acc, [expected[s] for s in OPENING_SCALES], atol=1e-4)
    cell = report([_row("a", 320.0, 0.0, 100.0, False), _row("a", 320.0, 0.0, 40.0, True)], {"a": POSITIVE})["LGPS"]["10"]
    assert cell["accuracy_by_opening_scale"] == {"0.8": 100.0, "0.9": 50.0, "1.0": 50.0, "1.1": 50.0, "1.2": 50.0}


def test_wrong_choices_are_counted_per_test_object_from_the_minimum_budget_on(tmp_path):
    rows = [dict(_row("a", 320.0, 0.0, 40.0, False), budget="100"),  # below the minimum: left out
            dict(_row("a", 320.0, 0.0, 40.0, False), budget="110"),
            dict(_row("b", 320.0, 0.0, 40.0, False), budget="all"),
            dict(_row("b", 320.0, 0.0, 40.0, True), budget="all"),
            dict(_row("c", 320.0, 0.0, 40.0, True), budget="120"),
            dict(_row("c", 320.0, 0.0, 40.0, False), budget="120", method="random")]
    (tmp_path / "objects.csv").write_text("scene,object_id,object_name\na,7,camera\nb,7,camera\nc,2,mug\n")
    (tmp_path / "01").mkdir()
    names = object_names(tmp_path)
    assert names == object_names(tmp_path / "01") == {7: "camera", 2: "mug"}  # the dataset or a numbered folder
    assert object_names(tmp_path / "01" / "nowhere") == {}
    out = wrong_by_object(rows, {"a": 7, "b": 7, "c": 2}, names, min_budget=110)
    assert out["LGPS"] == [
        {"object_id": 7, "object": "camera", "choices": 3, "wrong": 2, "wrong_by_scene": {"a": 1, "b": 1}},
        {"object_id": 2, "object": "mug", "choices": 1, "wrong": 0, "wrong_by_scene": {"c": 0}},
    ]
    assert out["random"] == [{"object_id": 2, "object": "mug", "choices": 1, "wrong": 1, "wrong_by_scene": {"c": 1}}]
    unknown = wrong_by_object(rows, {"a": None, "b": None, "c": 2}, {}, min_budget=110)["LGPS"]
    assert [(o["object_id"], o["object"], o["wrong"]) for o in unknown] == [(None, "None", 2), (2, "2", 0)]


def test_a_method_the_predictions_lack_is_an_error_naming_the_file(tmp_path, capsys):
    path = tmp_path / "p.jsonl"
    row = {"method": "LGPS", "budget": "10", "replicate": 0, "scene": "pcd0100", "x": 1.0, "y": 2.0, "theta": 0.0,
           "width": 30.0, "height": 38.0, "score": 0.5, "correct": True}
    path.write_text(json.dumps(row) + "\n")
    with pytest.raises(SystemExit) as exit_info:
        main(["--predictions", str(path), "--methods", "LGPS,Ours-LR", "--root", str(tmp_path)])
    assert exit_info.value.code == 2
    assert f"--methods: ['Ours-LR'] not in {path}; it holds ['LGPS']" in capsys.readouterr().err
