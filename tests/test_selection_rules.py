"""The selection-rule comparison: rules on toy scores, and the judge's paired counts."""

from __future__ import annotations

import numpy as np

from experiments.selection_rules import chosen_correct, pool, smoothed


def test_smoothing_averages_near_candidates_only():
    poses = np.array([[0, 0, 0], [1, 0, 0], [100, 0, 0], [0, 0, np.pi]], np.float32)  # the last = the first turned
    scores = np.array([1.0, 0.0, 5.0, 3.0])
    valid = np.ones(4, bool)
    tiny = smoothed(scores, poses, valid, radius=1e-3)
    np.testing.assert_allclose(tiny, [2.0, 0.0, 5.0, 2.0], atol=1e-6)  # theta and theta + pi are one grasp
    wide = smoothed(scores, poses, valid, radius=4.0)
    assert wide[2] == 5.0 and 0.0 < wide[1] < 2.0  # the far one alone; the near ones mix
    masked = smoothed(scores, poses, np.array([True, True, True, False]), radius=1e-3)
    np.testing.assert_allclose(masked[0], 1.0)  # an invalid candidate never contributes


def test_chosen_correct_ignores_padding():
    scores = np.array([[0.1, 0.9, 5.0]])
    correct = np.array([[False, True, False]])
    assert chosen_correct(scores, correct, np.array([[True, True, False]])).tolist() == [True]
    assert chosen_correct(scores, correct, np.array([[True, True, True]])).tolist() == [False]


def test_pooling_runs_on_other_seeds_adds_their_replicates_and_pairs():
    def run(scores, gained, lost):
        return {"lcb 2": {"budgets": {"10": {"scores": scores}}, "gained": gained, "lost": lost}}

    pooled = pool([run([80.0, 60.0], 3, 1), run([100.0], 4, 0)])["lcb 2"]
    assert pooled["budgets"]["10"]["scores"] == [80.0, 60.0, 100.0]
    assert pooled["budgets"]["10"]["mean"] == 80.0 and pooled["mean_over_budgets"] == 80.0
    assert (pooled["gained"], pooled["lost"]) == (7, 1)
    assert abs(pooled["p"] - 0.0703125) < 1e-9  # exact two-sided sign test, 7 of 8
