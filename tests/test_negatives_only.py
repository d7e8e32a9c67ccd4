"""The negatives-only experiment: its draws and how it scores a rule's choice."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from experiments.negatives_only import expected_correct, label_copies, negative_draws
from lgps_jax.sweep import SweepProblem

COPIES = 3


def _problem() -> SweepProblem:
    """6 scenes with 2 labels each (positive, negative), each label 3 rows; 2 replicates testing scenes 0-1 and 2-3."""
    label_y = np.tile([1.0, 0.0], 6)
    label_scene = np.repeat(np.arange(6), 2)
    rows = lambda a: np.repeat(a, COPIES)  # noqa: E731
    index = np.zeros((1, 2, 2 * COPIES), int)
    index[0, 0], index[0, 1] = np.arange(6, 12), np.arange(12, 18)  # budget 2: labels 2-3, then 4-5
    return SweepProblem(
        budgets=np.array([2]), label_codes=np.zeros((12 * COPIES, 4), np.float32), label_y=rows(label_y),
        label_openings=np.full(12 * COPIES, 40.0, np.float32), label_scene=rows(label_scene), label_index=index,
        label_mask=np.ones(index.shape, bool), budget_size=np.full((1, 2), 2), test_scenes=np.array([[0, 1], [2, 3]]),
        cand_codes=np.zeros((6, 5, 4), np.float32), cand_poses=np.zeros((6, 5, 3), np.float32),
        cand_mask=np.ones((6, 5), bool), positives=np.zeros((6, 1, 5), np.float32), positives_mask=np.ones((6, 1), bool))


def test_negative_draws_take_whole_negative_labels_of_each_replicate_s_pool():
    problem = _problem()
    assert label_copies(problem) == COPIES
    drawn = negative_draws(problem, [1, 2], draws=3, seed=0)
    assert drawn.budgets.tolist() == [1, 1, 1, 2, 2, 2]
    assert drawn.label_index.shape == (6, 2, 2 * COPIES)
    assert (drawn.budget_size == drawn.budgets[:, None]).all()
    for b in range(6):
        for r in range(2):
            rows = drawn.label_index[b, r][drawn.label_mask[b, r]]
            assert len(rows) == drawn.budgets[b] * COPIES
            assert (problem.label_y[rows] == 0).all()  # negatives only
            assert not np.isin(problem.label_scene[rows], problem.test_scenes[r]).any()  # from the pool
            labels = rows.reshape(-1, COPIES)
            assert (labels == labels[:, :1] + np.arange(COPIES)).all() and (labels[:, 0] % COPIES == 0).all()
    # Each draw's 2 labels start with its 1 label; the 3 draws of a replicate differ.
    np.testing.assert_array_equal(drawn.label_index[3:, :, :COPIES], drawn.label_index[:3, :, :COPIES])
    assert len({tuple(drawn.label_index[3 + d, 0]) for d in range(3)}) > 1
    with pytest.raises(ValueError, match="replicate 0's pool has 4 negative labels; expected at least 5"):
        negative_draws(problem, [5], draws=1)


def test_label_copies_needs_the_same_rows_per_label():
    problem = _problem()
    mask = problem.label_mask.copy()
    mask[0, 1, -1] = False  # one draw lost a copy
    with pytest.raises(ValueError, match=r"draws of \[2, 2\] labels hold \[6, 5\] rows"):
        label_copies(dataclasses.replace(problem, label_mask=mask))
    with pytest.raises(ValueError, match="draws no label"):
        label_copies(dataclasses.replace(problem, budget_size=np.zeros((1, 2), int)))


def test_a_choice_is_scored_as_choose_breaks_ties():
    correct = np.array([[True, False, True, False]])
    valid = np.array([[True, True, True, False]])
    np.testing.assert_allclose(expected_correct(np.array([[0.0, 0.0, 0.0, 9.0]]), correct, valid), [2 / 3])
    np.testing.assert_allclose(expected_correct(np.array([[0.1, 0.9, 0.5, 9.0]]), correct, valid), [0.0])
