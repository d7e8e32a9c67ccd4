"""The failure report: which wrong choices a positive's opening would have fixed, and how far off they are."""

from __future__ import annotations

import numpy as np

from experiments.failure_report import miss_geometry, opening_fixable, report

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
