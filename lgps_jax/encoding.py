"""A sweep's problem with its latent codes: every candidate and label of many scenes, encoded in
fixed-size batches (``lgps_jax.select.encode_scene_grasps``: one compiled encoder)."""

from __future__ import annotations

import time

import numpy as np

from lgps_jax.data import label_pool
from lgps_jax.label_jitter import LabelJitter, jitter_grasps
from lgps_jax.select import Encoder, encode_scene_grasps
from lgps_jax.sweep import SweepProblem, build_problem, with_label_copies


def encode_problem(encoder: Encoder, scenes, candidates, budgets, n_replicates: int, seed: int = 0,
                   jitter: LabelJitter = LabelJitter()) -> tuple[SweepProblem, float]:
    """A sweep's problem (``lgps_jax.sweep.build_problem``) with codes from ``encoder``: every scene's
    candidates ``candidates[i] (C_i, 3)`` and every label of ``label_pool(scenes, all scenes)`` with
    its ``jitter`` copies (the label itself first).

    Returns the problem and the seconds spent encoding.
    """
    t0 = time.perf_counter()
    pool = label_pool(scenes, np.arange(len(scenes)))
    copies = jitter_grasps(pool.grasps, jitter)  # (L, K, 5)
    n_copies = copies.shape[1]
    # One pass per scene over its candidates and its labels' copies: one image7 and one padded tail.
    grasps = [np.concatenate([np.asarray(c, np.float32)[:, :3], copies[pool.scene_index == i].reshape(-1, 5)[:, :3]])
              for i, c in enumerate(candidates)]
    codes = encode_scene_grasps(encoder, scenes, grasps)
    cand_codes = [z[: len(c)] for z, c in zip(codes, candidates)]
    # label_pool orders labels scene by scene, so concatenating per-scene codes keeps its order.
    copy_codes = np.concatenate([z[len(c):] for z, c in zip(codes, candidates)]).reshape(len(pool.grasps), n_copies, -1)
    seconds = time.perf_counter() - t0
    problem = build_problem(scenes, candidates, cand_codes, copy_codes[:, 0], budgets, n_replicates, seed)
    return with_label_copies(problem, copy_codes), seconds
