"""Implicit negatives: a view's positive labels also say which of its candidates the expert passed over.

An expert who marks two or more grasps on a view as good has shown where on that object the good
grasps lie. The view's other candidates, those that match none of its labelled positives and are
centred well away from each of them, are then grasps the expert would not have picked, and they
train as negatives. Cornell's misses with many labels are of that kind: the camera taken by its
strap, the glasses by a temple arm, a box or the sneaker at a place along it where no positive lies.
No label speaks against those places, and their patches look like other objects' positives.

Budgets still count the labels the expert gave. A view with a single positive label brings none:
one good grasp says nothing about the view's other grasps, which are often as good (Cornell views
have ~5 positives), and with it the sweep lost 2 points at 10 and 20 labels. The defaults are the
measured choice (``experiments/RESULTS.md``, implicit negatives). On Cornell's every-budget sweep
they give 88.8 % at 340 labels against 87.2 % without, and 88.2 % against 85.2 % on average from
110 labels on. Over 30 replicates the mean over budgets 10 ... all is 79.1 % against 77.9 %, and
79.4 % against 77.8 % over 30 other replicates that the settings were not chosen on. They pay from
about 80 labels on, when many views have two labelled positives; with fewer they change little.
On by default (``select.fit_model``, ``lgps fit``, the sweeps); ``--implicit-negatives 0`` or
``implicit=None`` fits on the labels alone.
"""

from __future__ import annotations

import argparse
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.geometry import DEFAULT_HEIGHT
from lgps_jax.metrics import rectangle_match


@dataclasses.dataclass(frozen=True)
class ImplicitNegatives:
    """Which candidates of a labelled view train as negatives.

    Attributes:
      per_positive: negatives drawn per labelled positive of the view (fewer if fewer qualify).
      min_distance: pixels; a candidate qualifies only if centred farther than this from every
        labelled positive's centre, so that a near miss of a labelled grasp is not called bad.
      min_positives: a view brings negatives once it has this many labelled positives.
      seed: seed of the draws.
    """

    per_positive: int = 10
    min_distance: float = 20.0
    min_positives: int = 2
    seed: int = 0

    def __post_init__(self):
        if self.per_positive < 1 or self.min_distance < 0 or self.min_positives < 1:
            raise ValueError(f"ImplicitNegatives: got {self}; expected per_positive >= 1, min_distance >= 0 "
                             "and min_positives >= 1")


def add_arguments(parser: argparse.ArgumentParser, default: ImplicitNegatives = ImplicitNegatives()) -> None:
    """``--implicit-negatives N`` (read back by :func:`from_arguments`)."""
    parser.add_argument("--implicit-negatives", type=int, default=default.per_positive, metavar="N",
                        help="also train on N of a view's candidates per labelled positive that its positives pass "
                             "over, on views with two or more labelled positives; they pay from about 80 labels "
                             f"(lgps_jax.implicit_negatives; default {default.per_positive}, 0: off)")


def from_arguments(args: argparse.Namespace) -> ImplicitNegatives | None:
    """The :class:`ImplicitNegatives` of :func:`add_arguments`' option, seeded by ``args.seed``; ``None`` for 0."""
    if args.implicit_negatives == 0:
        return None
    return ImplicitNegatives(per_positive=args.implicit_negatives, seed=args.seed)


@jax.jit
def matches_each(poses, positives):
    """``(K, C)`` bool: would candidate ``c`` of ``poses (C, 3)``, opened as positive ``k`` of
    ``positives (K, 5)``, match that positive under the rectangle metric?"""
    def one(positive):
        grasps = jnp.concatenate([poses, jnp.broadcast_to(positive[3:4], (poses.shape[0], 1)),
                                  jnp.full((poses.shape[0], 1), DEFAULT_HEIGHT)], axis=1)
        return rectangle_match(grasps, positive[None])
    return jax.vmap(one)(positives)


def qualifying(poses, valid, positives, labelled, matches, config: ImplicitNegatives) -> np.ndarray:
    """``(C,)`` bool: the candidates ``poses (C, 3)`` (``valid (C,)``) of one view that may train as
    negatives, given which of its ``positives (K, 5)`` are ``labelled (K,)`` and their
    :func:`matches_each` ``(K, C)``: none where fewer than ``config.min_positives`` are labelled."""
    labelled = np.asarray(labelled, bool)
    if labelled.sum() < config.min_positives:
        return np.zeros(len(poses), bool)
    gap = np.linalg.norm(np.asarray(poses)[:, None, :2] - np.asarray(positives)[labelled][None, :, :2], axis=-1)
    return np.asarray(valid) & ~np.asarray(matches)[labelled].any(axis=0) & (gap.min(axis=1) > config.min_distance)


def draw(qualified, n_positives: int, rng: np.random.Generator, config: ImplicitNegatives) -> np.ndarray:
    """Indices of ``config.per_positive * n_positives`` qualified candidates (all if fewer), at random."""
    return rng.permutation(np.nonzero(qualified)[0])[: config.per_positive * n_positives]


def negatives(poses, valid, positives, labelled, matches, rng: np.random.Generator,
              config: ImplicitNegatives) -> np.ndarray:
    """Indices of one view's implicit negatives among ``poses (C, 3)``: :func:`qualifying`, then
    :func:`draw` for its labelled positives."""
    labelled = np.asarray(labelled, bool)
    return draw(qualifying(poses, valid, positives, labelled, matches, config), int(labelled.sum()), rng, config)
