"""`lgps demo` end to end on the tiny config: labels, selection, physics, PNG, video, JSON, table."""

import lgps_jax  # noqa: F401
import lgps_jax.sim  # noqa: F401  (sets MUJOCO_GL before mujoco loads)

import json

import cv2
import pytest

from lgps_jax import demo


@pytest.fixture(scope="module")
def ran(menagerie_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    result = demo.main(["--tiny", "--views", "1", "--video", "--out", str(out), "--backend", "c",
                        "--menagerie-root", str(menagerie_root)])
    return out, result


def test_demo_writes_consistent_results(ran, capsys):
    out, result = ran
    saved = json.loads((out / "demo.json").read_text())
    assert saved["views"] == 1 == len(saved["views_detail"])
    assert saved["backend"] == "c" and saved["vae"] == "tiny (untrained)"
    assert saved["preferred"] == sum(v["preferred"] for v in saved["views_detail"])
    assert saved["lifted"] == sum(v["success"] for v in saved["views_detail"])
    for v in saved["views_detail"]:
        assert len(v["grasp"]) == 5 and v["part"] in (-1, 0, 1, 2)
        # lifted means lifted: at least the outcome's 10 cm, fingers apart on the handle
        assert v["success"] == (v["height"] >= 0.10 and v["finger_gap"] >= 0.002)
    assert saved["seconds"]["total"] >= saved["seconds"]["physics"] > 0


def test_demo_png_and_video(ran):
    out, result = ran
    sheet = cv2.imread(str(out / "demo.png"))
    # legend strip + one row of 7 crops of 400 x 400 (the labelled view, 1 new view, 5 blanks)
    assert sheet.shape == (28 + 400, 7 * 400, 3)
    video = cv2.VideoCapture(str(out / "demo.mp4"))
    assert video.isOpened()
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == result["video_frames"] == 880 // 8
    ok, frame = video.read()
    assert ok and frame.shape == (480, 640, 3) and frame.std() > 10  # a real picture, not a blank


def test_demo_rejects_bad_arguments(tmp_path):
    with pytest.raises(SystemExit):
        demo.main(["--views", "0"])
    with pytest.raises(SystemExit, match="not found; pass --vae"):
        demo.main(["--vae", str(tmp_path / "missing.msgpack"), "--out", str(tmp_path)])
