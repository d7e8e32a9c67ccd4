"""Training copies of a label: the same grasp to the expert, seen through a slightly different patch."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class LabelJitter:
    """Extra training codes per label: its rectangle moved by a small random shift and turn, and
    optionally turned by a half turn.

    Shift and turn stay far inside the rectangle metric's tolerance (IoU > 0.25, 30 degrees), and a
    half turn is the same rectangle, so each copy is the same grasp to the expert.

    The defaults (4 copies, half turns: 10 training codes per label) are the measured choice.
    Cornell sweep, 5 replicates, mean over budgets 10..all, committed VAE: 83.4 % against 81.1 %
    with the labels alone (without implicit negatives: ``experiments/results/implicit_negatives/
    former_default_table_sweep.json``, ``cornell_plain_sweep.json``;
    83.0 against 79.0 % with the paper's probability rule). With the earlier half-resolution CPU VAE (``experiments/results/cpu_vae/``): 77.3 % against
    73.3 % (seed 5: 72.9 against 68.6), half turns alone 72.0 %, 2 copies alone 75.1 %; on the
    hammer test 20.8 of 21 views preferred against 16.6 (seeds 100-104: 19.6 against 16.0), half
    turns alone 17.4, 4 copies alone 14.8.
    ``LabelJitter.off()`` trains on the labels alone.

    Attributes:
      copies: copies per label besides the label itself (0: none).
      shift: x and y each move by U(-shift, shift) pixels.
      turn_std: the angle moves by N(0, turn_std) radians.
      half_turn: also every grasp turned by pi. A parallel gripper cannot tell the two apart, but
        their patches are each other rotated by 180 degrees, so a label seen only one way round
        says nothing about an object lying the other way round in a new view.
      seed: seed of the draws.
    """

    copies: int = 4
    shift: float = 3.0
    turn_std: float = 0.1
    half_turn: bool = True
    seed: int = 0

    def __post_init__(self):
        if self.copies < 0 or self.shift < 0 or self.turn_std < 0:
            raise ValueError(f"LabelJitter: got {self}; expected copies, shift and turn_std >= 0")

    @classmethod
    def off(cls) -> "LabelJitter":
        """No copies: each label is one training code."""
        return cls(copies=0, half_turn=False)

    @property
    def codes_per_label(self) -> int:
        return (1 + self.copies) * (2 if self.half_turn else 1)


def add_arguments(parser: argparse.ArgumentParser, default: LabelJitter = LabelJitter()) -> None:
    """``--label-copies N`` and ``--half-turn / --no-half-turn`` (read back by :func:`from_arguments`)."""
    parser.add_argument("--label-copies", type=int, default=default.copies,
                        help=f"jittered training copies per label (lgps_jax.label_jitter; default {default.copies})")
    parser.add_argument("--half-turn", action=argparse.BooleanOptionalAction, default=default.half_turn,
                        help="also train every label and copy turned by pi (LabelJitter.half_turn)")


def from_arguments(args: argparse.Namespace) -> LabelJitter:
    """The :class:`LabelJitter` of :func:`add_arguments`' options, seeded by ``args.seed``."""
    return LabelJitter(copies=args.label_copies, half_turn=args.half_turn, seed=args.seed)


def jitter_grasps(grasps, jitter: LabelJitter) -> np.ndarray:
    """Grasps ``(L, 5)`` -> ``(L, K, 5)``: each grasp itself, then its jittered copies (``K = 1 +
    copies``); with ``half_turn`` then all of these turned by pi (``K = 2 (1 + copies)``), angles
    left unwrapped since the patch is cut at the angle as given."""
    grasps = np.asarray(grasps, np.float32)
    rng = np.random.default_rng(jitter.seed)
    copies = np.repeat(grasps[:, None], jitter.copies, axis=1)
    copies[..., :2] += rng.uniform(-jitter.shift, jitter.shift, copies.shape[:2] + (2,))
    copies[..., 2] += rng.normal(0.0, jitter.turn_std, copies.shape[:2])
    out = np.concatenate([grasps[:, None], copies], axis=1)
    if jitter.half_turn:
        turned = out.copy()
        turned[..., 2] += np.pi
        out = np.concatenate([out, turned], axis=1)
    return out
