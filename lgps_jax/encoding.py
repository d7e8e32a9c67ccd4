"""Latent codes of many grasps over many scenes, batched to a fixed size (one compiled encoder)."""

from __future__ import annotations

import dataclasses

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


@dataclasses.dataclass(frozen=True)
class LabelJitter:
    """Extra training codes per label: its rectangle moved by a small random shift and turn.

    Both stay far inside the rectangle metric's tolerance (IoU > 0.25, 30 degrees), so each copy is
    the same grasp to the expert.

    Attributes:
      copies: copies per label besides the label itself (0: none).
      shift: x and y each move by U(-shift, shift) pixels.
      turn_std: the angle moves by N(0, turn_std) radians.
      seed: seed of the draws.
    """

    copies: int = 0
    shift: float = 3.0
    turn_std: float = 0.1
    seed: int = 0

    def __post_init__(self):
        if self.copies < 0 or self.shift < 0 or self.turn_std < 0:
            raise ValueError(f"LabelJitter: got {self}; expected copies, shift and turn_std >= 0")


def jitter_grasps(grasps, jitter: LabelJitter) -> np.ndarray:
    """Grasps ``(L, 5)`` -> ``(L, 1 + copies, 5)``: each grasp itself, then its jittered copies."""
    grasps = np.asarray(grasps, np.float32)
    rng = np.random.default_rng(jitter.seed)
    copies = np.repeat(grasps[:, None], jitter.copies, axis=1)
    copies[..., :2] += rng.uniform(-jitter.shift, jitter.shift, copies.shape[:2] + (2,))
    copies[..., 2] += rng.normal(0.0, jitter.turn_std, copies.shape[:2])
    return np.concatenate([grasps[:, None], copies], axis=1)


def encode_label_pool(encoder: Encoder, scenes) -> np.ndarray:
    """Codes ``(L, D)`` of every label of ``label_pool(scenes, all scenes)``, in the pool's order
    (the ``label_codes`` of ``lgps_jax.sweep.build_problem``)."""
    return encode_label_copies(encoder, scenes, LabelJitter())[:, 0]


def encode_label_copies(encoder: Encoder, scenes, jitter: LabelJitter) -> np.ndarray:
    """Codes ``(L, 1 + copies, D)`` of every label of ``label_pool(scenes, all scenes)`` and of its
    jittered copies, in the pool's order (for ``lgps_jax.sweep.with_label_copies``)."""
    pool = label_pool(scenes, np.arange(len(scenes)))
    grasps = jitter_grasps(pool.grasps, jitter)
    k = grasps.shape[1]
    per_scene = encode_scene_grasps(
        encoder, scenes, [grasps[pool.scene_index == i].reshape(-1, 5) for i in range(len(scenes))])
    # label_pool orders labels scene by scene, so concatenating per-scene codes keeps its order.
    return np.concatenate(per_scene).reshape(len(pool.grasps), k, -1)
