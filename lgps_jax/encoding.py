"""Latent codes of many grasps over many scenes, batched to a fixed size (one compiled encoder)."""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from lgps_jax.data import label_pool
from lgps_jax.label_jitter import LabelJitter, jitter_grasps
from lgps_jax.patches import make_image7
from lgps_jax.select import Encoder
from lgps_jax.sweep import SweepProblem, build_problem, with_label_copies


def encode_scene_grasps(encoder: Encoder, scenes, grasps_per_scene, batch: int = 256) -> list[np.ndarray]:
    """Codes ``[(K_i, D)]`` of ``grasps_per_scene[i] (K_i, 3 or 5)`` on ``scenes[i]``.

    Grasps are encoded in batches of ``batch`` (the last one padded), so the encoder compiles once.
    """
    out = []
    for scene, grasps in zip(scenes, grasps_per_scene):
        grasps = np.asarray(grasps, np.float32)[:, :3]
        if len(grasps) == 0:
            out.append(np.zeros((0, encoder.vae_config.latent_dim), np.float32))
            continue
        image7 = make_image7(scene.rgb, scene.depth, encoder.patch_config)
        n = len(grasps)
        padded = np.zeros((-(-n // batch) * batch, 3), np.float32)
        padded[:n] = grasps
        codes = [np.asarray(encoder(image7, jnp.asarray(padded[i : i + batch]))) for i in range(0, len(padded), batch)]
        out.append(np.concatenate(codes)[:n])
    return out


def encode_label_copies(encoder: Encoder, scenes, jitter: LabelJitter) -> np.ndarray:
    """Codes ``(L, K, D)`` of every label of ``label_pool(scenes, all scenes)`` and of its
    jittered copies, in the pool's order (for ``lgps_jax.sweep.with_label_copies``)."""
    pool = label_pool(scenes, np.arange(len(scenes)))
    grasps = jitter_grasps(pool.grasps, jitter)
    k = grasps.shape[1]
    per_scene = encode_scene_grasps(
        encoder, scenes, [grasps[pool.scene_index == i].reshape(-1, 5) for i in range(len(scenes))])
    # label_pool orders labels scene by scene, so concatenating per-scene codes keeps its order.
    return np.concatenate(per_scene).reshape(len(pool.grasps), k, -1)


def encode_problem(encoder: Encoder, scenes, candidates, budgets, n_replicates: int, seed: int = 0,
                   jitter: LabelJitter = LabelJitter()) -> tuple[SweepProblem, float]:
    """A sweep's problem (``lgps_jax.sweep.build_problem``) with codes from ``encoder``: every scene's
    candidates ``candidates[i] (C_i, 3)`` and every label with its ``jitter`` copies.

    Returns the problem and the seconds spent encoding.
    """
    t0 = time.perf_counter()
    cand_codes = encode_scene_grasps(encoder, scenes, candidates)
    copy_codes = encode_label_copies(encoder, scenes, jitter)
    seconds = time.perf_counter() - t0
    problem = build_problem(scenes, candidates, cand_codes, copy_codes[:, 0], budgets, n_replicates, seed)
    return with_label_copies(problem, copy_codes), seconds
