"""Inverse kinematics of the Panda's gripper site: damped least squares in JAX.

Forward kinematics is the serial chain read off the ``MjModel`` (body offsets and hinge axes from
the world to the gripper site), written in jnp: it matches ``mujoco.mj_kinematics`` to float
precision (tests check it), compiles in about a second where ``mjx.kinematics`` takes ~9 s on CPU,
and vmaps over grasps. The Jacobian is ``jax.jacfwd`` of it.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.scipy.spatial.transform import Rotation

from lgps_jax.sim.scene import ARM_JOINTS, SimScene


@functools.partial(
    jax.tree_util.register_dataclass,
    data_fields=["body_pos", "body_quat", "joint_pos", "joint_axis", "site_pos", "site_quat", "lower", "upper"],
    meta_fields=[],
)
@dataclasses.dataclass(frozen=True)
class Chain:
    """The arm as a serial chain of B bodies, each with one hinge (joint ``i`` in body ``i``).

    Attributes:
      body_pos, body_quat: ``(B, 3)``, ``(B, 4)`` (w x y z) body offsets from their parent;
        bodies without a joint are folded into the next one's offset by :func:`arm_chain`.
      joint_pos, joint_axis: ``(B, 3)`` hinge anchor and axis in the body frame.
      site_pos, site_quat: the gripper site in the last body's frame.
      lower, upper: ``(B,)`` joint limits (rad).
    """

    body_pos: jax.Array
    body_quat: jax.Array
    joint_pos: jax.Array
    joint_axis: jax.Array
    site_pos: jax.Array
    site_quat: jax.Array
    lower: jax.Array
    upper: jax.Array


def _pose(pos, quat_wxyz):
    return np.asarray(pos, float), np.asarray(quat_wxyz, float)


def _compose(a, b):
    """(pos, quat) a then b, as MuJoCo composes frames."""
    pos, quat = np.zeros(3), np.zeros(4)
    mujoco.mju_rotVecQuat(pos, b[0], a[1])
    mujoco.mju_mulQuat(quat, a[1], b[1])
    return pos + a[0], quat


def arm_chain(scene: SimScene) -> Chain:
    """Reads the world -> gripper-site chain of the seven arm hinges from ``scene.model``."""
    model = scene.model
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    path, b = [], int(model.site_bodyid[scene.gripper_site])
    while b != 0:
        path.append(b)
        b = int(model.body_parentid[b])
    path.reverse()
    offsets, pending = [], _pose([0, 0, 0], [1, 0, 0, 0])
    for body in path:
        pending = _compose(pending, _pose(model.body_pos[body], model.body_quat[body]))
        n = model.body_jntnum[body]
        if n == 0:
            continue
        if n != 1 or model.body_jntadr[body] != joint_ids[len(offsets)]:
            raise ValueError(f"body {model.body(body).name!r} on the arm chain: expected exactly joint {ARM_JOINTS[len(offsets)]}")
        offsets.append(pending)
        pending = _pose([0, 0, 0], [1, 0, 0, 0])
    site = _compose(pending, _pose(model.site_pos[scene.gripper_site], model.site_quat[scene.gripper_site]))
    return Chain(
        body_pos=jnp.asarray(np.stack([o[0] for o in offsets])),
        body_quat=jnp.asarray(np.stack([o[1] for o in offsets])),
        joint_pos=jnp.asarray(model.jnt_pos[joint_ids]),
        joint_axis=jnp.asarray(model.jnt_axis[joint_ids]),
        site_pos=jnp.asarray(site[0]),
        site_quat=jnp.asarray(site[1]),
        lower=jnp.asarray(model.jnt_range[joint_ids, 0]),
        upper=jnp.asarray(model.jnt_range[joint_ids, 1]),
    )


def _matrix(quat_wxyz):
    return Rotation.from_quat(jnp.roll(quat_wxyz, -1, axis=-1)).as_matrix()


def _hinge(axis, angle):
    """Rotation ``(3, 3)`` by ``angle`` about unit ``axis`` (Rodrigues; smooth at 0, unlike a rotvec's norm)."""
    k = jnp.cross(jnp.eye(3, dtype=angle.dtype), axis)  # cross-product matrix of axis
    return jnp.eye(3, dtype=angle.dtype) + jnp.sin(angle) * k + (1 - jnp.cos(angle)) * k @ k


def forward(chain: Chain, q):
    """Gripper site pose for joint angles ``q`` ``(7,)``: (position ``(3,)``, rotation ``(3, 3)``)."""
    offsets = _matrix(chain.body_quat)  # (B, 3, 3)
    hinges = jax.vmap(_hinge)(chain.joint_axis.astype(q.dtype), q)
    pos, rot = jnp.zeros(3, q.dtype), jnp.eye(3, dtype=q.dtype)
    for i in range(q.shape[0]):  # the chain's 7 links, unrolled at trace time
        pos = pos + rot @ chain.body_pos[i]
        rot = rot @ offsets[i]
        anchor = rot @ chain.joint_pos[i]
        rot = rot @ hinges[i]
        pos = pos + anchor - rot @ chain.joint_pos[i]
    return pos + rot @ chain.site_pos, rot @ _matrix(chain.site_quat)


def grasp_rotation(yaw):
    """Gripper site rotation ``(3, 3)`` pointing straight down, closing axis (site y) at world ``yaw``."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero = jnp.zeros_like(c)
    x = jnp.stack([-s, c, zero])
    y = jnp.stack([c, s, zero])
    z = jnp.stack([zero, zero, -jnp.ones_like(c)])
    return jnp.stack([x, y, z], axis=-1)


@dataclasses.dataclass(frozen=True)
class IKConfig:
    """Damped least squares.

    Attributes:
      iterations: fixed number of steps (jit- and vmap-friendly; no early exit).
      damping: lambda in ``J^T (J J^T + lambda^2 I)^-1 e``.
      max_step: largest joint step (rad, max norm) per iteration.
      rotation_weight: metres per radian of orientation error in the residual.
    """

    iterations: int = 60
    damping: float = 0.02
    max_step: float = 0.25
    rotation_weight: float = 0.2


def pose_error(chain: Chain, q, target_pos, target_rot, rotation_weight: float = 1.0):
    """Residual ``(6,)``: position error (m), then weighted orientation error (axis-angle-like)."""
    pos, rot = forward(chain, q)
    rot_err = 0.5 * jnp.cross(rot, target_rot, axis=0).sum(axis=1)
    return jnp.concatenate([target_pos - pos, rotation_weight * rot_err])


def solve_ik(chain: Chain, q0, target_pos, target_rot, config: IKConfig = IKConfig()):
    """Joint angles ``(7,)`` putting the gripper site at ``target_pos`` ``(3,)`` with ``target_rot`` ``(3, 3)``.

    Starts from ``q0`` ``(7,)`` and stays within the joint limits. Pure; jit and vmap it.
    """
    residual = functools.partial(
        pose_error, chain, target_pos=target_pos, target_rot=target_rot, rotation_weight=config.rotation_weight
    )

    def step(_, q):
        e = residual(q)
        jac = jax.jacfwd(residual)(q)  # (6, 7), d residual / d q
        gram = jac @ jac.T + config.damping**2 * jnp.eye(6, dtype=q.dtype)
        dq = -jac.T @ jnp.linalg.solve(gram, e)
        dq = dq * jnp.minimum(1.0, config.max_step / (jnp.abs(dq).max() + 1e-12))
        return jnp.clip(q + dq, chain.lower, chain.upper)

    return jax.lax.fori_loop(0, config.iterations, step, jnp.asarray(q0, dtype=jnp.result_type(target_pos)))
