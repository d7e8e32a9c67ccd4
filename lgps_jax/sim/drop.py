"""Dropping an object onto the table in a seeded random pose and letting C MuJoCo settle it."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from lgps_jax.sim.objects import bounding_radius
from lgps_jax.sim.scene import SimScene, reset_data


@dataclasses.dataclass(frozen=True)
class DropConfig:
    """How an object is dropped.

    Attributes:
      region: half extent (m) in x and y of the drop area around the camera's foot point (kept well
        inside the view and the Panda's reach).
      clearance: gap (m) between the object's bounding sphere and the table at release.
      max_tilt: largest tilt (rad) of the drop orientation away from the object's resting frame;
        the yaw is uniform and tools land face up or face down with equal chance.
      settle_time: simulated seconds before checking that the object rests.
      max_settle_time: give up (error) if it still moves after this long.
      rest_speed: the object rests when its linear speed (m/s) and angular speed (rad/s) fall below this.
    """

    region: float = 0.07
    clearance: float = 0.005
    max_tilt: float = 0.35
    settle_time: float = 1.0
    max_settle_time: float = 4.0
    rest_speed: float = 0.03


def drop_pose(scene: SimScene, seed: int, config: DropConfig = DropConfig()) -> np.ndarray:
    """A random release pose ``(7,)`` [x y z qw qx qy qz] for ``scene``'s object, deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    cam = scene.camera.position
    xy = np.array(cam[:2]) + rng.uniform(-config.region, config.region, size=2)
    axis = rng.normal(size=3)
    axis[2] = 0
    axis /= np.linalg.norm(axis)
    tilt = rng.uniform(0, config.max_tilt)
    flip = rng.integers(2) * np.pi if scene.obj.category != "mug" else 0.0
    quat = np.zeros(4)
    tilt_q, yaw_q, flip_q = np.zeros(4), np.zeros(4), np.zeros(4)
    mujoco.mju_axisAngle2Quat(tilt_q, axis, tilt)
    mujoco.mju_axisAngle2Quat(yaw_q, [0, 0, 1], rng.uniform(-np.pi, np.pi))
    mujoco.mju_axisAngle2Quat(flip_q, [1, 0, 0], flip)
    mujoco.mju_mulQuat(quat, yaw_q, flip_q)
    mujoco.mju_mulQuat(quat, tilt_q, quat)
    z = bounding_radius(scene.obj) + config.clearance
    return np.concatenate([xy, [z], quat])


def settle(scene: SimScene, data: mujoco.MjData, config: DropConfig = DropConfig()) -> mujoco.MjData:
    """Steps ``data`` (arm held at home) until the object rests; returns it. Raises if it never does."""
    model = scene.model
    data.ctrl[:] = scene.home_ctrl
    steps = int(round(config.settle_time / model.opt.timestep))
    max_steps = int(round(config.max_settle_time / model.opt.timestep))
    dof = model.jnt_dofadr[model.body_jntadr[scene.object_body]] + np.arange(6)
    for step in range(max_steps):
        mujoco.mj_step(model, data)
        if step + 1 >= steps and np.abs(data.qvel[dof]).max() < config.rest_speed:
            return data
    raise RuntimeError(
        f"object {scene.obj.name!r} still moves after {config.max_settle_time} s "
        f"(speed {np.abs(data.qvel[dof]).max():.3g}); expected it to rest below {config.rest_speed}"
    )


def drop_object(scene: SimScene, seed: int, config: DropConfig = DropConfig()) -> mujoco.MjData:
    """``MjData`` with ``scene``'s object dropped from a seeded random pose and settled on the table."""
    return settle(scene, reset_data(scene, drop_pose(scene, seed, config)), config)
