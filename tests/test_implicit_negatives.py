"""Implicit negatives: which candidates of a labelled view train as negatives, and how a sweep gets them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lgps_jax.implicit_negatives import ImplicitNegatives, draw, matches_each, qualifying
from lgps_jax.sweep import with_implicit_negatives
from lgps_jax.sweep import ALL, SweepProblem

# One view: two positives at x = 100 and x = 300 (opening 40, jaw 38, angle 0).
POSITIVES = np.array([[100, 200, 0, 40, 38], [300, 200, 0, 40, 38], [0, 0, 0, 0, 0]], np.float32)
POSES = np.array([
    [102, 201, 0.1],   # 0: matches positive 0
    [100, 200, 1.2],   # 1: on positive 0's centre, turned away: no match, but too close to call bad
    [140, 200, 0.0],   # 2: 40 px beside positive 0: qualifies
    [300, 260, 0.0],   # 3: 60 px from positive 1: qualifies
    [303, 198, 0.0],   # 4: matches positive 1
    [500, 100, 0.0],   # 5: far from both: qualifies
    [500, 100, 0.0],   # 6: a padding row (invalid)
], np.float32)
VALID = np.array([True] * 6 + [False])


def test_a_candidate_qualifies_only_away_from_every_labelled_positive():
    matches = np.asarray(matches_each(POSES, POSITIVES))
    assert matches.shape == (3, 7)
    assert matches[0].tolist() == [True, False, False, False, False, False, False]
    assert matches[1, 4] and not matches[1, :4].any()
    config = ImplicitNegatives(per_positive=1, min_distance=20.0, min_positives=2)
    both = np.array([True, True, False])
    assert np.nonzero(qualifying(POSES, VALID, POSITIVES, both, matches, config))[0].tolist() == [2, 3, 5]
    # With only positive 0 labelled the view brings none (min_positives = 2) ...
    one = np.array([True, False, False])
    assert not qualifying(POSES, VALID, POSITIVES, one, matches, config).any()
    # ... and with min_positives = 1 the candidates at positive 1 qualify: it is not labelled.
    alone = qualifying(POSES, VALID, POSITIVES, one, matches, dataclasses.replace(config, min_positives=1))
    assert np.nonzero(alone)[0].tolist() == [2, 3, 4, 5]
    picked = draw(qualifying(POSES, VALID, POSITIVES, both, matches, config), 2, np.random.default_rng(0), config)
    assert len(picked) == 2 and set(picked.tolist()) <= {2, 3, 5}
    assert len(draw(np.ones(3, bool), 2, np.random.default_rng(0), dataclasses.replace(config, per_positive=5))) == 3


@pytest.mark.parametrize("bad", [dict(per_positive=0), dict(min_distance=-1.0), dict(min_positives=0)])
def test_bad_settings_are_refused(bad):
    with pytest.raises(ValueError, match="ImplicitNegatives"):
        ImplicitNegatives(**bad)


def _problem(copies: int) -> SweepProblem:
    """Three scenes with the view above; labels: scene 0's two positives and one negative, scene 1's
    first positive, scene 2's two positives; each label ``copies`` rows (as with_label_copies lays them)."""
    s, c, d = 3, len(POSES), 2
    codes = np.arange(s * c * d, dtype=np.float32).reshape(s, c, d)
    # label_pool's order: each scene's positives, then its negatives.
    scene = np.array([0, 0, 0, 1, 1, 2, 2])
    y = np.array([1, 1, 0, 1, 1, 1, 1], np.float32)
    draws = [[], [0, 1, 2], [0, 1, 2, 3, 5, 6]]  # budget 0, 3 labels, 6 labels
    index = np.zeros((3, 1, 6 * copies), int)
    mask = np.zeros((3, 1, 6 * copies), bool)
    for b, labels in enumerate(draws):
        rows = [copies * l + k for l in labels for k in range(copies)]
        index[b, 0, : len(rows)], mask[b, 0, : len(rows)] = rows, True
    return SweepProblem(
        budgets=np.array([0, 3, ALL]), label_codes=np.zeros((7 * copies, d), np.float32), label_y=np.repeat(y, copies),
        label_openings=np.full(7 * copies, 40.0, np.float32), label_scene=np.repeat(scene, copies),
        label_index=index, label_mask=mask, budget_size=np.array([[0], [3], [6]]), test_scenes=np.array([[2]]),
        cand_codes=codes, cand_poses=np.repeat(POSES[None], s, 0), cand_mask=np.repeat(VALID[None], s, 0),
        positives=np.repeat(POSITIVES[None], s, 0), positives_mask=np.repeat(np.array([[True, True, False]]), s, 0))


@pytest.mark.parametrize("copies", [1, 4])
def test_a_sweep_draw_gains_the_implicit_negatives_of_its_views_with_two_labelled_positives(copies):
    p = _problem(copies)
    q = with_implicit_negatives(p, ImplicitNegatives(per_positive=1))
    n_rows, c = len(p.label_codes), len(POSES)
    np.testing.assert_array_equal(q.budget_size, p.budget_size)  # budgets still count labels
    for b, views in enumerate([[], [0], [0, 2]]):  # scene 1 has one labelled positive: none
        drawn = p.label_index[b, 0][p.label_mask[b, 0]]
        rows = q.label_index[b, 0][q.label_mask[b, 0]]
        assert rows[: len(drawn)].tolist() == drawn.tolist()  # the labels first, as drawn
        extra = rows[len(drawn):] - n_rows
        assert sorted(set((extra // c).tolist())) == views
        assert len(extra) == 2 * len(views)  # 1 per labelled positive, two per view
        assert set((extra % c).tolist()) <= {2, 3, 5}
        np.testing.assert_array_equal(q.label_codes[rows[len(drawn):]], p.cand_codes.reshape(-1, 2)[extra])
        assert (q.label_y[rows[len(drawn):]] == 0).all()
    again = with_implicit_negatives(p, ImplicitNegatives(per_positive=1))
    np.testing.assert_array_equal(again.label_index, q.label_index)  # seeded


def test_a_label_layout_that_does_not_fit_the_positives_is_refused():
    p = _problem(1)
    three = dataclasses.replace(p, label_y=np.array([1, 1, 1, 1, 1, 1, 1], np.float32))  # scene 0's negative as positive
    with pytest.raises(ValueError, match="scene 0 has 3 positive label rows for 2 positives"):
        with_implicit_negatives(three)
