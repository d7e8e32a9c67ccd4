"""Executing planned grasps on either back end and scoring them: controls ``(B, T, nu)`` -> :class:`Outcome`."""

from __future__ import annotations

import mujoco

from lgps_jax.sim.outcome import Outcome, OutcomeConfig, evaluate
from lgps_jax.sim.plan import Planner
from lgps_jax.sim.rollout import rollout_c, rollout_mjx
from lgps_jax.sim.scene import SimScene


def execute_c(
    scene: SimScene,
    planner: Planner,
    data0: mujoco.MjData,
    controls,
    config: OutcomeConfig = OutcomeConfig(),
    nthread: int | None = None,
) -> Outcome:
    """Runs ``controls`` (from :func:`lgps_jax.sim.plan.plan_grasp`) in C MuJoCo from ``data0``."""
    qpos = rollout_c(scene.model, data0, controls, nthread)
    return evaluate(scene, data0.qpos, qpos, planner.lift_step, config)


def execute_mjx(
    run, scene: SimScene, planner: Planner, data0: mujoco.MjData, controls, config: OutcomeConfig = OutcomeConfig()
) -> Outcome:
    """Same on MJX; ``run`` from :func:`lgps_jax.sim.rollout.make_rollout_mjx` on ``scene.model``."""
    qpos = rollout_mjx(run, data0, controls)
    return evaluate(scene, data0.qpos, qpos, planner.lift_step, config)
