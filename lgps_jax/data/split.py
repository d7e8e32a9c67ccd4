"""The paper's object-wise evaluation split and the random label draws of a budget sweep.

Pure numpy with explicit integer seeds: the same seed gives the same split and the same draws
on every machine (``numpy.random.default_rng``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from lgps_jax.data.scene import Scene


@dataclasses.dataclass(frozen=True, eq=False)
class Split:
    """Indices into the scene list.

    Attributes:
      test_indices: ``(n_objects,)`` one held-out scene per object, in increasing object id.
      pool_indices: ``(n_scenes - n_objects,)`` every other scene, increasing; labels come from these.
    """

    test_indices: np.ndarray
    pool_indices: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class LabelPool:
    """Every labelled rectangle of the pool scenes, as one flat table of ``P`` labels.

    Attributes:
      grasps: ``(P, 5)`` float32 [x, y, theta, width, height].
      is_positive: ``(P,)`` bool.
      scene_index: ``(P,)`` int, index of the label's scene in the full scene list.
    """

    grasps: np.ndarray
    is_positive: np.ndarray
    scene_index: np.ndarray


@dataclasses.dataclass(frozen=True, eq=False)
class LabelSets:
    """Padded label draws of a sweep over budgets and replicates.

    Attributes:
      indices: ``(n_budgets, n_replicates, max_budget)`` int indices into the label pool. Slots
        beyond a budget hold the replicate's next draws (valid, distinct indices), so a gather
        never goes out of bounds; ``mask`` says which count.
      mask: ``(n_budgets, n_replicates, max_budget)`` bool, ``True`` for the first ``budget`` slots.
    """

    indices: np.ndarray
    mask: np.ndarray


def object_split(scenes: Sequence[Scene], seed: int) -> Split:
    """Holds out one scene per object, chosen uniformly at random among its views."""
    missing = [s.scene_id for s in scenes if s.object_id is None]
    if missing:
        raise ValueError(
            f"scenes {missing[:5]}{' ...' if len(missing) > 5 else ''} have no object_id; "
            "expected every scene to name its object (Cornell: objects.csv next to the numbered folders)"
        )
    if not scenes:
        raise ValueError("no scenes given; expected at least one scene to split")
    objects = np.array([s.object_id for s in scenes])
    # Sorting by (object, random key) puts a uniformly random view of each object first in its run.
    order = np.lexsort((np.random.default_rng(seed).random(len(objects)), objects))
    _, first = np.unique(objects[order], return_index=True)
    test = order[first]
    return Split(test_indices=test, pool_indices=np.setdiff1d(np.arange(len(scenes)), test))


def label_pool(scenes: Sequence[Scene], pool_indices: np.ndarray) -> LabelPool:
    """Gathers the positives then the negatives of each pool scene, in ``pool_indices`` order."""
    pool_indices = np.asarray(pool_indices, dtype=np.int64).reshape(-1)
    pool_scenes = [scenes[i] for i in pool_indices]
    counts = np.array([(len(s.positive_rects), len(s.negative_rects)) for s in pool_scenes], np.int64)
    counts = counts.reshape(-1, 2)  # keeps the (n, 2) shape for an empty pool
    grasps = [g for s in pool_scenes for g in (s.positives, s.negatives)]
    return LabelPool(
        grasps=np.concatenate([np.zeros((0, 5), np.float32), *grasps]).astype(np.float32),
        is_positive=np.repeat(np.tile([True, False], len(pool_scenes)), counts.reshape(-1)),
        scene_index=np.repeat(pool_indices, counts.sum(axis=1)),
    )


def draw_labels(pool_size: int, budget: int, seed: int) -> np.ndarray:
    """Draws ``budget`` distinct label indices ``(budget,)`` from ``range(pool_size)``.

    The draw is the first ``budget`` entries of one seeded permutation, so a larger budget with
    the same seed extends a smaller one.
    """
    _check_budgets(pool_size, [budget])
    return np.random.default_rng(seed).permutation(pool_size)[:budget]


def draw_label_sets(pool_size: int, budgets: Sequence[int], n_replicates: int, seed: int) -> LabelSets:
    """Draws nested label sets for every (budget, replicate) of a sweep.

    Each replicate is one permutation of the pool and budget ``n`` takes its first ``n``
    entries, so within a replicate the budget-20 set extends the budget-10 set.
    """
    budgets = _check_budgets(pool_size, budgets)
    if n_replicates < 1:
        raise ValueError(f"n_replicates = {n_replicates}; expected at least 1")
    max_budget = int(budgets.max())
    rng = np.random.default_rng(seed)
    perms = rng.permuted(np.broadcast_to(np.arange(pool_size), (n_replicates, pool_size)), axis=1)
    indices = np.broadcast_to(perms[:, :max_budget], (len(budgets), n_replicates, max_budget))
    mask = np.arange(max_budget) < budgets[:, None, None]
    return LabelSets(indices=indices.copy(), mask=np.broadcast_to(mask, indices.shape).copy())


def _check_budgets(pool_size: int, budgets: Sequence[int]) -> np.ndarray:
    budgets = np.asarray(budgets)
    if budgets.ndim != 1 or budgets.size == 0 or budgets.dtype.kind not in "iu":
        raise ValueError(f"budgets = {budgets.tolist()}; expected a non-empty sequence of integers")
    bad = budgets[(budgets < 1) | (budgets > pool_size)]
    if bad.size:
        raise ValueError(
            f"budget {int(bad[0])} for a pool of {pool_size} labels; expected 1 <= budget <= {pool_size} "
            "(labels are drawn without replacement)"
        )
    return budgets
