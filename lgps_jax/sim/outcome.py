"""Whether an executed grasp held its object, read from the joint trajectory ``(B, T, nq)``."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from lgps_jax.sim.scene import SimScene


@dataclasses.dataclass(frozen=True)
class OutcomeConfig:
    """Success criteria.

    Attributes:
      success_height: the object must end at least this far (m) above where it rested.
      min_finger_gap: and the fingers at least this far apart (m), i.e. closed on something.
    """

    success_height: float = 0.10
    min_finger_gap: float = 0.002


@functools.partial(
    jax.tree_util.register_dataclass, data_fields=["success", "height", "max_tilt", "finger_gap"], meta_fields=[]
)
@dataclasses.dataclass(frozen=True)
class Outcome:
    """Per grasp, all ``(B,)``.

    Attributes:
      success: the object ends lifted between the fingers.
      height: the object's final rise (m) above its resting height.
      max_tilt: the largest rotation (rad) of the object, during lift and hold, away from its
        orientation when the grip closed; a hammer held far from its head swings.
      finger_gap: final distance between the fingers (m).
    """

    success: jax.Array
    height: jax.Array
    max_tilt: jax.Array
    finger_gap: jax.Array


def evaluate(scene: SimScene, qpos0, qpos, lift_step: int, config: OutcomeConfig = OutcomeConfig()) -> Outcome:
    """Scores trajectories ``qpos`` ``(B, T, nq)`` started from ``qpos0`` ``(nq,)``.

    ``lift_step``: the first step of the lift (:attr:`lgps_jax.sim.plan.Planner.lift_step`).
    """
    qpos = jnp.asarray(qpos)
    if qpos.ndim != 3 or qpos.shape[-1] != scene.model.nq or not 0 < lift_step < qpos.shape[1]:
        raise ValueError(
            f"trajectory of shape {qpos.shape} with lift at step {lift_step}; "
            f"expected (B, T, {scene.model.nq}) with 0 < lift_step < T"
        )
    start_z = jnp.asarray(qpos0)[scene.object_qpos[2]]
    obj = qpos[..., scene.object_qpos]  # (B, T, 7)
    height = obj[:, -1, 2] - start_z
    quat = obj[:, lift_step - 1 :, 3:]
    quat = quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)
    cos_half = jnp.abs(jnp.sum(quat * quat[:, :1], axis=-1)).clip(0.0, 1.0)
    max_tilt = (2 * jnp.arccos(cos_half)).max(axis=1)
    finger_gap = qpos[:, -1, scene.finger_qpos].sum(axis=-1)
    success = (height >= config.success_height) & (finger_gap >= config.min_finger_gap)
    return Outcome(success=success, height=height, max_tilt=max_tilt, finger_gap=finger_gap)
