"""Simulated preference objects and grasp execution: MuJoCo Panda work cell, C MuJoCo and MJX back ends.

Typical use::

    scene = build_scene(make_object("hammer", 0))
    data0 = drop_object(scene, seed=0)
    frame = render(scene, data0)                       # rgb, depth (m), parts
    grasps = image_to_world(scene.camera, image_grasps, depth_at(frame.depth, image_grasps))
    planner = make_planner(scene)
    controls = batch_planner(planner)(grasps)          # (B, T, nu)
    outcome = execute_c(scene, planner, data0, controls)
"""

# First: it sets MUJOCO_GL before anything imports mujoco.
from lgps_jax.sim.render import Frame, render  # isort: skip

from lgps_jax.sim.camera import Camera, deproject, project
from lgps_jax.sim.dataset import DatasetConfig, SimView, make_view, write_dataset
from lgps_jax.sim.drop import DropConfig, drop_object, drop_pose, settle
from lgps_jax.sim.execute import execute_c, execute_mjx
from lgps_jax.sim.grasps import WorldGrasp, depth_at, image_to_world, world_to_image
from lgps_jax.sim.ik import IKConfig, arm_chain, forward, grasp_rotation, solve_ik
from lgps_jax.sim.objects import ObjectSpec, Part, make_object, object_library
from lgps_jax.sim.outcome import Outcome, OutcomeConfig, evaluate
from lgps_jax.sim.plan import KNOT_NAMES, PlanConfig, Planner, batch_planner, make_planner, plan_grasp
from lgps_jax.sim.rollout import make_rollout_mjx, rollout_c, rollout_mjx
from lgps_jax.sim.rules import RULES, LabelConfig, Rule, label_object, rule_for
from lgps_jax.sim.scene import SceneConfig, SimScene, build_scene, reset_data

__all__ = [
    "Camera", "DatasetConfig", "DropConfig", "Frame", "IKConfig", "KNOT_NAMES", "LabelConfig", "ObjectSpec",
    "Outcome", "OutcomeConfig", "Part", "PlanConfig", "Planner", "RULES", "Rule", "SceneConfig", "SimScene", "SimView",
    "WorldGrasp", "arm_chain", "batch_planner", "build_scene", "deproject", "depth_at", "drop_object",
    "drop_pose", "evaluate", "execute_c", "execute_mjx", "forward", "grasp_rotation", "image_to_world",
    "label_object", "make_object", "make_planner", "make_rollout_mjx", "make_view", "object_library",
    "plan_grasp", "project", "render", "reset_data", "rollout_c", "rollout_mjx", "rule_for", "settle",
    "solve_ik", "world_to_image", "write_dataset",
]
