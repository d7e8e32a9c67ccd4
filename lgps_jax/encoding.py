"""Latent codes of many grasps over many scenes, batched to a fixed size (one compiled encoder)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from lgps_jax.data import label_pool
from lgps_jax.patches import make_image7
from lgps_jax.select import Encoder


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


def encode_label_pool(encoder: Encoder, scenes) -> np.ndarray:
    """Codes ``(L, D)`` of every label of ``label_pool(scenes, all scenes)``, in the pool's order
    (the ``label_codes`` of ``lgps_jax.sweep.build_problem``)."""
    pool = label_pool(scenes, np.arange(len(scenes)))
    per_scene = encode_scene_grasps(encoder, scenes, [pool.grasps[pool.scene_index == i] for i in range(len(scenes))])
    # label_pool orders labels scene by scene, so concatenating per-scene codes keeps its order.
    return np.concatenate(per_scene)
