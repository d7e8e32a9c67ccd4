"""The JSON-lines label store: round trip, atomic appends, malformed lines, duplicates."""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from lgps_jax import labels as store
from lgps_jax.labels import DuplicateLabelError, LabelStoreError, append_label, labels_by_scene, make_label, read_labels


def _label(i: int, scene: str = "a/pcd0100r.png", positive: bool = True):
    return make_label(scene, [100.0 + i, 200.0 - i, 0.1 * (i % 10) - 0.5, 30.0 + i, 38.0], positive, who="t",
                      when="2026-01-01T00:00:00+00:00")


def test_round_trip_keeps_every_field_and_order(tmp_path):
    path = tmp_path / "sub" / "labels.jsonl"
    written = [_label(i, scene=f"s{i % 3}.png", positive=i % 2 == 0) for i in range(7)]
    for label in written:
        append_label(path, label)
    assert read_labels(path) == written
    lines = path.read_text().splitlines()
    assert len(lines) == 7
    assert json.loads(lines[1]) == {"scene": "s1.png", "x": 101.0, "y": 199.0, "theta": pytest.approx(-0.4),
                                    "opening": 31.0, "height": 38.0, "positive": False, "who": "t",
                                    "when": "2026-01-01T00:00:00+00:00"}
    grouped = labels_by_scene(written)
    assert list(grouped) == ["s0.png", "s1.png", "s2.png"]
    grasps, positive = grouped["s1.png"]
    np.testing.assert_allclose(grasps[:, 0], [101.0, 104.0])
    np.testing.assert_array_equal(positive, [False, True])


def test_make_label_wraps_theta_and_rejects_bad_grasps():
    assert make_label("s", [1, 2, np.pi / 2 + 0.1, 3, 4], True).grasp[2] == pytest.approx(-np.pi / 2 + 0.1)
    assert make_label("s", [1, 2, 0, 3, 4], True).when  # defaults to now
    with pytest.raises(LabelStoreError, match="5 finite numbers"):
        make_label("s", [1, 2, float("nan"), 3, 4], True)
    with pytest.raises(LabelStoreError, match="5 finite numbers"):
        make_label("s", [1, 2, 3], True)
    with pytest.raises(LabelStoreError, match="opening and height"):
        make_label("s", [1, 2, 0, 0, 4], True)


@pytest.mark.parametrize("line, message", [
    ("not json\n", "line 2: not valid JSON"),
    ("[1, 2]\n", "line 2: list"),
    ('{"scene": "s"}\n', "line 2: missing fields"),
    (_label(5).to_json().replace('"x": 105.0', '"x": "105"') + "\n", "line 2: field 'x' = '105'"),
    (_label(5).to_json().replace('"positive": true', '"positive": 1') + "\n", "line 2: field 'positive'"),
    (_label(5).to_json().replace('"x": 105.0', '"x": NaN') + "\n", "line 2: field 'x' = nan"),
    (_label(5).to_json(), "line 2: not terminated by a newline"),
])
def test_malformed_lines_are_reported_with_their_number(tmp_path, line, message):
    path = tmp_path / "labels.jsonl"
    append_label(path, _label(0))
    with open(path, "a") as f:
        f.write(line)
    with pytest.raises(LabelStoreError, match=message) as err:
        read_labels(path)
    assert str(path) in str(err.value)
    # Appending to a corrupt store reports the same line instead of burying it.
    with pytest.raises(LabelStoreError, match=message):
        append_label(path, _label(9))
    assert path.read_text().count("\n") == 1 + line.count("\n")


def test_missing_and_non_utf8_store(tmp_path):
    with pytest.raises(LabelStoreError, match="does not exist"):
        read_labels(tmp_path / "none.jsonl")
    with pytest.raises(LabelStoreError, match=r"label store .* is a folder; expected a JSON-lines file"):
        append_label(tmp_path, make_label("s.png", [1, 2, 0, 30, 38], True))
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(b"\xff\xfe\n")
    with pytest.raises(LabelStoreError, match="not UTF-8"):
        read_labels(bad)
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    assert read_labels(empty) == []


def test_duplicates_are_refused_and_detected(tmp_path):
    path = tmp_path / "labels.jsonl"
    append_label(path, _label(0))
    append_label(path, _label(1))
    # The same grasp again (even with the other sign, or theta one half turn away) is a duplicate.
    again = make_label("a/pcd0100r.png", np.add(_label(1).grasp, [1e-4, 0, np.pi, 0, 0]), False)
    with pytest.raises(DuplicateLabelError, match="line 2 already labels this grasp"):
        append_label(path, again)
    assert len(read_labels(path)) == 2
    append_label(path, make_label("b/pcd0101r.png", _label(1).grasp, True))  # another scene: fine
    with open(path, "a") as f:
        f.write(_label(0).to_json() + "\n")
    with pytest.raises(DuplicateLabelError, match="line 4: duplicates line 1"):
        read_labels(path)


def test_failed_write_leaves_the_store_unchanged(tmp_path, monkeypatch):
    path = tmp_path / "labels.jsonl"
    append_label(path, _label(0))
    before = path.read_bytes()
    real_write = os.write

    def torn(fd, data):  # a crash halfway through the line
        return real_write(fd, data[: len(data) // 2])

    monkeypatch.setattr(store.os, "write", torn)
    with pytest.raises(OSError, match="short write"):
        append_label(path, _label(1))
    monkeypatch.setattr(store.os, "write", real_write)
    assert path.read_bytes() == before
    append_label(path, _label(1))
    assert len(read_labels(path)) == 2


def test_concurrent_appends_never_interleave(tmp_path):
    path = tmp_path / "labels.jsonl"
    with ThreadPoolExecutor(4) as pool:
        list(pool.map(lambda i: append_label(path, _label(i, scene=f"s{i % 4}.png")), range(40)))
    got = read_labels(path)
    assert sorted(label.grasp[0] for label in got) == [100.0 + i for i in range(40)]


def test_labeling_view_click_proposes_nearest_and_marks_to_the_store(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from types import SimpleNamespace

    from lgps_jax.labeling import LabelingView

    candidates = np.array([[10, 10, 0.0], [50, 12, 0.5], [52, 40, -0.3], [200, 100, 1.0]], np.float32)
    fig, ax = plt.subplots()
    store_path = tmp_path / "labels.jsonl"
    view = LabelingView(ax, np.zeros((120, 240, 3), np.uint8), "s.png", candidates, store_path, opening=33.0,
                        who="clicker", n_nearest=2)
    with pytest.raises(ValueError, match="click near a grasp first"):
        view.mark(True)
    from matplotlib.backend_bases import MouseEvent

    def press(x, y, button, dblclick=False):  # a mouse event at image point (x, y), through the canvas
        fig.canvas.draw()
        px, py = ax.transData.transform((x, y))
        event = MouseEvent("button_press_event", fig.canvas, px, py, button=button, dblclick=dblclick)
        fig.canvas.callbacks.process(event.name, event)

    # A left click in the axes proposes the 2 nearest, closest first.
    press(48, 20, 1)
    np.testing.assert_array_equal(view.proposed, [1, 2])
    assert view.selected == 1
    view._on_key(SimpleNamespace(key="p"))
    assert view._on_key(SimpleNamespace(key="tab")) is None and view.selected == 2
    view._on_key(SimpleNamespace(key="n"))
    got = read_labels(store_path)
    assert [(g.positive, g.grasp[:2], g.grasp[3], g.who) for g in got] == [
        (True, (50.0, 12.0), 33.0, "clicker"), (False, (52.0, 40.0), 33.0, "clicker")]
    # Marking the same candidate again is refused by the store and reported on the figure, not raised.
    view._on_key(SimpleNamespace(key="n"))
    assert "already labels this grasp" in ax.get_title() and len(read_labels(store_path)) == 2
    # Then a double click marks the candidate nearest to it positive, a right click negative; a middle
    # click does nothing.
    press(198, 103, 1)
    press(198, 103, 1, dblclick=True)
    press(11, 9, 3)
    press(100, 60, 2)
    got = read_labels(store_path)
    assert [(g.positive, g.grasp[:2]) for g in got[2:]] == [(True, (200.0, 100.0)), (False, (10.0, 10.0))]
    assert view.selected == 0 and len(got) == 4
    press(11, 9, 3)  # the same negative again: refused by the store, said on the figure
    assert "already labels this grasp" in ax.get_title() and len(read_labels(store_path)) == 4
    with pytest.raises(ValueError, match="no candidates"):
        LabelingView(ax, np.zeros((8, 8, 3), np.uint8), "s.png", np.zeros((0, 3)), store_path)
    plt.close(fig)
