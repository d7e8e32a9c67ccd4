"""A top-down grasp as an open-loop control sequence ``(T, nu)`` for the Panda's position actuators.

Phases: move from home to 10 cm above the grasp, settle, descend, settle, close, lift 15 cm, hold.
Arm targets are IK solutions at the phase ends, interpolated linearly in joint space; the gripper
actuator is held at half the opening, then commanded shut (it is force-limited, so it squeezes what
it holds). The position servos trail a moving target (17 mm at the end of the approach, 3-8 mm at
the end of the descent, measured with gravity compensation); the settles let them catch up, so
the descent starts above the grasp and the jaws close where the plan put them.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.sim.grasps import WorldGrasp
from lgps_jax.sim.ik import Chain, IKConfig, arm_chain, grasp_rotation, solve_ik
from lgps_jax.sim.scene import FINGER_OPEN, HOME_ARM, SimScene


# What the plan has done at each of Planner.knots.
KNOT_NAMES = ("start", "above the grasp", "settled above", "at the grasp", "settled at the grasp", "gripper closed",
              "lifted", "held")
# The jaws are open until this knot and shut from it on.
_CLOSING = KNOT_NAMES.index("settled at the grasp")


@dataclasses.dataclass(frozen=True)
class PlanConfig:
    """Grasp plan.

    Attributes:
      pregrasp_height: start of the descent above the grasp (m).
      lift_height: how far the hand rises after closing (m).
      grasp_depth: how far below the seen surface the gripper site (the fingertip centre) goes (m).
      min_height: lowest gripper site height above the table (m); the pads reach 12 mm below it.
      approach_time, descend_time, close_time, lift_time, hold_time: phase durations (s).
      settle_time: hold (s) at the pre-grasp and again at the grasp before the jaws close.
      ik: the IK solver.
    """

    pregrasp_height: float = 0.10
    lift_height: float = 0.15
    grasp_depth: float = 0.015
    min_height: float = 0.014
    approach_time: float = 1.0
    settle_time: float = 0.3
    descend_time: float = 0.8
    close_time: float = 0.5
    lift_time: float = 1.0
    hold_time: float = 0.5
    ik: IKConfig = IKConfig()


@dataclasses.dataclass(frozen=True, eq=False)
class Planner:
    """What planning needs from a scene, closed over by jit.

    Attributes:
      chain: the arm's kinematic chain.
      home: ``(7,)`` arm angles at the start of every plan.
      timestep: physics step (s).
      config: the plan.
    """

    chain: Chain
    home: np.ndarray
    timestep: float
    config: PlanConfig

    @property
    def knots(self) -> np.ndarray:
        """Phase end times ``(8,)`` (s), one per :data:`KNOT_NAMES`."""
        c = self.config
        return np.cumsum([0.0, c.approach_time, c.settle_time, c.descend_time, c.settle_time, c.close_time,
                          c.lift_time, c.hold_time])

    def knot_step(self, name: str) -> int:
        """The step at which the plan reaches the knot ``name`` (one of :data:`KNOT_NAMES`)."""
        return int(round(self.knots[KNOT_NAMES.index(name)] / self.timestep))

    @property
    def n_steps(self) -> int:
        return self.knot_step("held")

    @property
    def lift_step(self) -> int:
        """First step of the lift: the grip is closed by then."""
        return self.knot_step("gripper closed")


def make_planner(scene: SimScene, config: PlanConfig = PlanConfig()) -> Planner:
    """The planner of ``scene``'s arm: its kinematic chain, the home pose and the model's timestep."""
    return Planner(arm_chain(scene), np.asarray(HOME_ARM), float(scene.model.opt.timestep), config)


def grasp_targets(planner: Planner, grasp: WorldGrasp):
    """Arm angles ``(3, 7)`` at the pre-grasp, grasp and lifted poses of one :class:`WorldGrasp`."""
    c = planner.config
    pos = jnp.asarray(grasp.position)
    site = pos.at[2].set(jnp.maximum(pos[2] - c.grasp_depth, c.min_height))
    rot = grasp_rotation(grasp.yaw)
    up = jnp.array([0.0, 0.0, 1.0], dtype=site.dtype)
    targets = site + jnp.array([c.pregrasp_height, 0.0, c.lift_height], dtype=site.dtype)[:, None] * up
    # All three from home at once (one IK trace, a third of the compile time); the targets lie on
    # one vertical line, so the solutions stay on one branch.
    home = jnp.asarray(planner.home, dtype=site.dtype)
    return jax.vmap(lambda p: solve_ik(planner.chain, home, p, rot, c.ik))(targets)


def plan_grasp(planner: Planner, grasp: WorldGrasp):
    """Controls ``(T, nu)`` (7 arm targets + gripper) executing one grasp; vmap over grasps."""
    q_pre, q_grasp, q_lift = grasp_targets(planner, grasp)
    home = jnp.asarray(planner.home, dtype=q_pre.dtype)
    # (8, 7): one row per KNOT_NAMES, at planner.knots
    arm_knots = jnp.stack([home, q_pre, q_pre, q_grasp, q_grasp, q_grasp, q_lift, q_lift])
    opening = jnp.clip(grasp.opening / 2, 0.0, FINGER_OPEN).astype(q_pre.dtype)
    closed = jnp.zeros_like(opening)
    finger = jnp.stack([opening] * _CLOSING + [closed] * (len(KNOT_NAMES) - 1 - _CLOSING))  # one value per phase
    times = jnp.asarray(planner.knots, dtype=q_pre.dtype)
    # Control k acts during step k, which ends at (k + 1) dt.
    t = (jnp.arange(planner.n_steps, dtype=q_pre.dtype) + 1) * planner.timestep
    arm = jax.vmap(lambda v: jnp.interp(t, times, v), in_axes=1, out_axes=1)(arm_knots)
    # The gripper switches (shuts at once) rather than ramping: its actuator limits the force anyway.
    phase = jnp.clip(jnp.searchsorted(times, t, side="left") - 1, 0, len(finger) - 1)
    return jnp.concatenate([arm, finger[phase, None]], axis=1)


def batch_planner(planner: Planner):
    """``grasps -> controls (B, T, nu)``: :func:`plan_grasp` jitted (planner closed over) and vmapped."""
    return jax.jit(jax.vmap(lambda g: plan_grasp(planner, g)))
