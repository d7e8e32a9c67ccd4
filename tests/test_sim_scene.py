"""Work cell, rendering, drop, expert labels, forward kinematics and IK (C MuJoCo, CPU)."""

import lgps_jax  # noqa: F401
import lgps_jax.sim  # noqa: F401  (sets MUJOCO_GL before mujoco loads)

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from lgps_jax.sim.camera import project
from lgps_jax.sim.drop import drop_object
from lgps_jax.sim.ik import arm_chain, forward, grasp_rotation, solve_ik
from lgps_jax.sim.objects import make_object
from lgps_jax.sim.render import render
from lgps_jax.sim.rules import label_object, rule_for
from lgps_jax.sim.scene import HOME_ARM, build_scene, panda_spec


@pytest.fixture(scope="module")
def hammer(menagerie_root):
    scene = build_scene(make_object("hammer", 1), menagerie_root=menagerie_root)
    data = drop_object(scene, seed=7)
    return scene, data, render(scene, data)


def test_menagerie_through_env_and_clear_error(menagerie_root, monkeypatch, tmp_path):
    monkeypatch.setenv("MENAGERIE_ROOT", str(menagerie_root))
    assert panda_spec().compile().nu == 8
    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="Set MENAGERIE_ROOT="):
        panda_spec()
    with pytest.raises(FileNotFoundError, match="franka_emika_panda/mjx_panda.xml"):
        panda_spec(tmp_path)


def test_object_settles_on_table_in_view(hammer):
    scene, data, frame = hammer
    body = scene.object_body
    assert np.abs(data.qvel[scene.model.body_dofadr[body] + np.arange(6)]).max() < 0.03
    # resting on the table: its lowest collision point touches z = 0
    assert data.ncon > 0
    uv, _ = project(scene.camera, data.xpos[body])
    assert 0 < uv[0] < 640 and 0 < uv[1] < 480
    # the object's mass is the sum of its parts
    assert scene.model.body_mass[body] == pytest.approx(scene.obj.mass)


def test_render_depth_and_parts_match_the_camera_model(hammer):
    scene, data, frame = hammer
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.dtype == np.float32 and np.isfinite(frame.depth).all()
    table = frame.parts < 0
    np.testing.assert_allclose(frame.depth[table], 0.65, atol=1e-4)  # table plane at z = 0, camera 0.65 above
    assert set(np.unique(frame.parts)) == {-1, 0, 1, 2}
    for i, geom in enumerate(scene.visual_geoms):
        mask = frame.parts == i
        rows, cols = np.nonzero(mask)
        # the part's centre, projected, lands inside its mask's bounding box, and depth there is
        # the camera height minus the part's top
        (u, v), _ = project(scene.camera, data.geom_xpos[geom])
        assert cols.min() <= u <= cols.max() and rows.min() <= v <= rows.max()
        assert frame.depth[mask].min() < 0.65 - 0.01


def test_labels_lie_on_allowed_and_forbidden_parts(hammer):
    scene, data, frame = hammer
    rule = rule_for(scene.obj)
    pos, neg = label_object(
        scene.camera, scene.obj, data.geom_xpos[scene.visual_geoms],
        data.geom_xmat[scene.visual_geoms].reshape(-1, 3, 3), frame.parts,
    )
    assert len(pos) >= 3 and len(neg) >= 3
    allowed = {scene.obj.part_index(n) for n in rule.grasp}
    forbidden = {scene.obj.part_index(n) for n in rule.avoid}

    def parts_under(grasps):
        return frame.parts[np.rint(grasps[:, 1]).astype(int), np.rint(grasps[:, 0]).astype(int)]

    assert set(parts_under(pos)) <= allowed and set(parts_under(neg)) <= forbidden
    # positives close across the handle: width fits the handle plus margins, within the Panda's 8 cm
    depth = frame.depth[np.rint(pos[:, 1]).astype(int), np.rint(pos[:, 0]).astype(int)]
    width_m = pos[:, 3] * depth / scene.camera.focal
    radius = scene.obj.parts[scene.obj.part_index("handle_near")].size[0]
    assert np.all(width_m > 2 * radius) and np.all(width_m < 0.08)
    # ... and their closing axis is perpendicular to the handle's axis seen in the image
    axis = data.geom_xmat[scene.visual_geoms[1]].reshape(3, 3)[:, 2]
    image_axis = np.array([axis[0], -axis[1]]) / np.linalg.norm(axis[:2])
    closing = np.stack([np.cos(pos[:, 2]), -np.sin(pos[:, 2])], -1)
    np.testing.assert_allclose(closing @ image_axis, 0, atol=1e-5)


def test_label_errors(hammer):
    scene, data, frame = hammer
    with pytest.raises(ValueError, match="part image of shape"):
        label_object(scene.camera, scene.obj, data.geom_xpos[scene.visual_geoms],
                     data.geom_xmat[scene.visual_geoms].reshape(-1, 3, 3), frame.parts[:10])


def test_forward_kinematics_matches_mujoco(hammer):
    scene, _, _ = hammer
    chain = arm_chain(scene)
    data = mujoco.MjData(scene.model)
    rng = np.random.default_rng(0)
    fk = jax.jit(jax.vmap(lambda q: forward(chain, q)))
    qs = rng.uniform(chain.lower, chain.upper, size=(5, 7))
    pos, rot = fk(jnp.asarray(qs))
    for q, p, r in zip(qs, pos, rot):
        data.qpos[scene.arm_qpos] = q
        mujoco.mj_kinematics(scene.model, data)
        np.testing.assert_allclose(p, data.site_xpos[scene.gripper_site], atol=1e-5)
        np.testing.assert_allclose(r, data.site_xmat[scene.gripper_site].reshape(3, 3), atol=1e-5)


def test_ik_reaches_top_down_poses(hammer):
    scene, _, _ = hammer
    chain = arm_chain(scene)
    rng = np.random.default_rng(1)
    targets = np.stack([rng.uniform(0.4, 0.6, 8), rng.uniform(-0.12, 0.12, 8), rng.uniform(0.015, 0.2, 8)], -1)
    yaws = rng.uniform(-np.pi / 2, np.pi / 2, 8)
    home = jnp.asarray(HOME_ARM)
    qs = jax.jit(jax.vmap(lambda p, y: solve_ik(chain, home, p, grasp_rotation(y))))(
        jnp.asarray(targets, jnp.float32), jnp.asarray(yaws, jnp.float32))
    assert np.all((qs >= chain.lower) & (qs <= chain.upper))
    # checked in C MuJoCo's own kinematics, not ours
    data = mujoco.MjData(scene.model)
    for q, p, y in zip(np.asarray(qs), targets, yaws):
        data.qpos[scene.arm_qpos] = q
        mujoco.mj_kinematics(scene.model, data)
        assert np.linalg.norm(data.site_xpos[scene.gripper_site] - p) < 0.005
        rot = data.site_xmat[scene.gripper_site].reshape(3, 3)
        assert rot[2, 2] < -0.999  # pointing straight down
        assert abs(rot[:2, 1] @ [np.cos(y), np.sin(y)]) > 0.999  # closing axis at the yaw
