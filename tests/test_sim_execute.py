"""Grasp execution: plans, C MuJoCo outcomes, and C MuJoCo vs MJX on a short rollout."""

import lgps_jax  # noqa: F401
import lgps_jax.sim  # noqa: F401  (sets MUJOCO_GL before mujoco loads)

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lgps_jax.sim.drop import settle
from lgps_jax.sim.execute import execute_c
from lgps_jax.sim.grasps import WorldGrasp, depth_at, image_to_world, world_to_image
from lgps_jax.sim.objects import ObjectSpec, Part
from lgps_jax.sim.plan import batch_planner, grasp_targets, make_planner
from lgps_jax.sim.render import render
from lgps_jax.sim.rollout import make_rollout_mjx, rollout_c, rollout_mjx
from lgps_jax.sim.scene import build_scene, reset_data

BOX_HALF = (0.02, 0.02, 0.025)


@pytest.fixture(scope="module")
def box_scene(menagerie_root):
    box = ObjectSpec("box", "box", (Part("body", "box", BOX_HALF, (0.0, 0.0, 0.0), 0.15, (0.8, 0.2, 0.2, 1.0)),))
    scene = build_scene(box, menagerie_root=menagerie_root)
    data0 = settle(scene, reset_data(scene, [0.5, 0.02, BOX_HALF[2] + 0.002, 1, 0, 0, 0]))
    planner = make_planner(scene)
    return scene, data0, planner, batch_planner(planner)


def test_plan_shape_and_phases(box_scene):
    scene, data0, planner, plan = box_scene
    # batch of 2 throughout this file, so the planner compiles once
    grasp = WorldGrasp(jnp.array([[0.5, 0.02, 0.05]] * 2), jnp.array([0.0, 0.0]), jnp.array([0.07, 0.07]))
    controls = np.asarray(plan(grasp))
    assert controls.shape == (2, planner.n_steps, scene.model.nu) == (2, 880, 8)
    np.testing.assert_allclose(controls[0, 0, :7], planner.home, atol=0.02)  # starts at home
    assert controls[0, planner.lift_step - 150, 7] == pytest.approx(0.035)  # open to half the opening
    assert controls[0, planner.lift_step, 7] == 0.0  # then shut


def test_gripper_settles_on_its_targets(box_scene):
    """Gravity-compensated servos reach each settled pose to within a millimetre (uncompensated they
    hang 14-24 mm off); the object alone stays under gravity."""
    scene, data0, planner, plan = box_scene
    robot = np.arange(1, scene.model.nbody) != scene.object_body
    np.testing.assert_array_equal(scene.model.body_gravcomp[1:], robot.astype(float))
    # in free air, away from the box at (0.5, 0.02)
    grasps = WorldGrasp(jnp.array([[0.42, -0.12, 0.06], [0.58, 0.14, 0.03]]), jnp.array([0.0, 1.2]),
                        jnp.array([0.07, 0.05]))
    qpos = rollout_c(scene.model, data0, np.asarray(plan(grasps)))
    targets = np.asarray(jax.vmap(lambda g: grasp_targets(planner, g))(grasps))  # (2, 3, 7)
    data = mujoco.MjData(scene.model)

    def site(q):
        data.qpos[:] = q
        mujoco.mj_kinematics(scene.model, data)
        return data.site_xpos[scene.gripper_site].copy()

    for knot, target in (("settled above", 0), ("settled at the grasp", 1)):  # targets: pre-grasp, grasp
        step = planner.knot_step(knot) - 1
        for b in range(2):
            planned = qpos[b, step].copy()
            planned[scene.arm_qpos] = targets[b, target]
            assert np.linalg.norm(site(qpos[b, step]) - site(planned)) < 1e-3


def test_centred_grasp_lifts_box_and_beside_fails(box_scene):
    scene, data0, planner, plan = box_scene
    centre = data0.qpos[scene.object_qpos[:3]]
    top = centre + [0.0, 0.0, BOX_HALF[2]]
    # through the camera, as the pipeline does: image grasp + rendered depth -> world grasp
    frame = render(scene, data0)
    image, _ = world_to_image(scene.camera, WorldGrasp(jnp.asarray(top), jnp.asarray(0.0), jnp.asarray(0.07)))
    image = np.stack([np.asarray(image), np.asarray(image) + [0.0, 110.0, 0, 0, 0]])  # the 2nd 11 cm beside
    grasps = image_to_world(scene.camera, image, depth_at(frame.depth, image))
    np.testing.assert_allclose(grasps.position[0], top, atol=0.003)
    outcome = execute_c(scene, planner, data0, np.asarray(plan(grasps)))
    assert outcome.success.tolist() == [True, False]
    assert outcome.height[0] > 0.12 and abs(outcome.height[1]) < 0.005
    assert outcome.finger_gap[0] == pytest.approx(2 * BOX_HALF[0], abs=0.004)  # closed on the box
    assert outcome.finger_gap[1] < 0.002  # closed on nothing
    assert outcome.max_tilt[0] < 0.2


def test_rollout_rejects_bad_controls(box_scene):
    scene, data0, _, _ = box_scene
    with pytest.raises(ValueError, match=r"expected \(B, T, 8\)"):
        rollout_c(scene.model, data0, np.zeros((3, 8)))
    with pytest.raises(ValueError, match="non-finite"):
        rollout_c(scene.model, data0, np.full((1, 3, 8), np.nan))


def test_mjx_agrees_with_c_mujoco_on_a_short_rollout(box_scene):
    """Same MjModel, initial state and controls: 40 steps (0.2 s) of the arm moving, box at rest."""
    scene, data0, planner, plan = box_scene
    grasps = WorldGrasp(jnp.array([[0.5, 0.02, 0.05], [0.45, -0.05, 0.02]]), jnp.array([0.0, 0.8]),
                        jnp.array([0.07, 0.05]))
    controls = np.asarray(plan(grasps))[:, :40]
    q_c = rollout_c(scene.model, data0, controls)
    q_mjx = np.asarray(rollout_mjx(make_rollout_mjx(scene.model), data0, controls))
    moved = np.abs(q_c[:, -1, scene.arm_qpos] - data0.qpos[scene.arm_qpos]).max()
    assert moved > 0.02  # the arm really moved
    np.testing.assert_allclose(q_mjx[..., scene.arm_qpos], q_c[..., scene.arm_qpos], atol=2e-3)
    np.testing.assert_allclose(q_mjx[..., scene.object_qpos[:3]], q_c[..., scene.object_qpos[:3]], atol=1e-3)
