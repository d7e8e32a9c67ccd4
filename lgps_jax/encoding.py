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


def encode_scene_grasps(encoder: Encoder, scenes, grasps_per_scene, batch: int = 64) -> list[np.ndarray]:
    """Codes ``[(K_i, D)]`` of ``grasps_per_scene[i] (K_i, 3 or 5)`` on ``scenes[i]``.

    Grasps are encoded in batches of ``batch`` (the last one padded), so the encoder compiles once.
    64 is the fastest per patch on a CPU (measured: 257 patches/s against 215 at 256) and pads a
    scene's last batch less.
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
