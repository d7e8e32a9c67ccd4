"""The paired comparison of two sweeps' predictions: discordant pairs, the sign test and bad input."""

from __future__ import annotations

import gzip
import json
import re

import pytest

from experiments.compare_predictions import Choice, main, paired_counts, read_predictions
from lgps_jax.data.errors import DataError


def _rows(correct: list[bool], budget: str = "10", grasp=(1.0, 2.0, 0.5)) -> dict:
    return {("LGPS", budget, 0, f"s{i}"): Choice(c, grasp) for i, c in enumerate(correct)}


def test_counts_the_discordant_pairs_per_budget_and_tests_their_split():
    a = {**_rows([True, False, False, True, False]), **_rows([False] * 9, "all")}
    b = {**_rows([True, True, False, False, True]), **_rows([True] * 9, "all")}
    c = paired_counts(a, b, ["LGPS"])["LGPS"]
    assert (c["trials"], c["gained"], c["lost"], c["same_grasp"]) == (14, 11, 1, 14)
    assert c["per_budget"]["10"] == {"gained": 2, "lost": 1, "same_grasp": 5, "trials": 5}
    assert c["per_budget"]["all"] == {"gained": 9, "lost": 0, "same_grasp": 9, "trials": 9}
    # Two-sided exact binomial: P(X <= 1 or X >= 11), X ~ B(12, 1/2) = 2 * 13 / 4096.
    assert c["sign_test_p"] == pytest.approx(26 / 4096)
    assert paired_counts(a, a, ["LGPS"])["LGPS"]["sign_test_p"] == 1.0


def test_counts_the_same_grasps_whatever_their_correctness():
    a = {**_rows([True, False]), **_rows([True], "all", grasp=(3.0, 4.0, 0.25))}
    b = {**_rows([True, True]), **_rows([True], "all", grasp=(3.0, 4.0, 0.2500001))}
    c = paired_counts(a, b, ["LGPS"])["LGPS"]
    assert (c["same_grasp"], c["per_budget"]["10"]["same_grasp"], c["per_budget"]["all"]["same_grasp"]) == (2, 2, 0)


def test_pairs_a_method_of_a_with_another_of_b():
    a = _rows([True, False, False, True])
    both = {**a, **{("LGPS-quadratic",) + k[1:]: c._replace(correct=not c.correct) for k, c in a.items()}}
    c = paired_counts(both, both, ["LGPS"], ["LGPS-quadratic"])["LGPS"]
    assert (c["trials"], c["gained"], c["lost"]) == (4, 2, 2)
    with pytest.raises(ValueError, match="expected one per method"):
        paired_counts(both, both, ["LGPS"], [])


def test_different_sweeps_are_refused():
    with pytest.raises(ValueError, match="method LGPS: 5 trials in A and 4 in B"):
        paired_counts(_rows([True] * 5), _rows([True] * 4), ["LGPS"])


def test_reads_gzip_and_names_the_bad_line(tmp_path):
    row = {"method": "LGPS", "budget": "10", "replicate": 0, "scene": "pcd0100", "x": 200, "y": 150.5,
           "theta": 0.25, "correct": True}
    good = tmp_path / "p.jsonl.gz"
    with gzip.open(good, "wt") as f:
        f.write(json.dumps(row) + "\n")
    assert read_predictions(good) == {("LGPS", "10", 0, "pcd0100"): Choice(True, (200.0, 150.5, 0.25))}
    bad = tmp_path / "q.jsonl"
    bad.write_text(json.dumps(row) + "\n" + '{"method": "LGPS"}\n')
    with pytest.raises(ValueError, match=r"q.jsonl:2: not a prediction row"):
        read_predictions(bad)


def test_an_absent_or_truncated_file_is_refused_by_name(tmp_path):
    row = {"method": "LGPS", "budget": "10", "replicate": 0, "scene": "pcd0100", "x": 200, "y": 150.5,
           "theta": 0.25, "correct": True}
    good = tmp_path / "p.jsonl"
    good.write_text(json.dumps(row) + "\n")
    truncated = tmp_path / "t.jsonl.gz"
    truncated.write_bytes(gzip.compress((json.dumps(row) + "\n").encode())[:-12])
    for broken, reason in ((tmp_path / "absent.jsonl", "no such file"), (truncated, "cannot be read")):
        with pytest.raises(DataError, match=f"{re.escape(str(broken))}: {reason}"):
            main([str(good), str(broken)])
