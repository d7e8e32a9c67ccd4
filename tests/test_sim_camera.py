"""Camera model and image <-> world grasp conversions (no MuJoCo needed)."""

import lgps_jax  # noqa: F401

import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax.sim.camera import Camera, deproject, project, to_metres, to_pixels
from lgps_jax.sim.grasps import depth_at, image_to_world, world_to_image


def test_project_deproject_round_trip():
    cam = Camera()
    rng = np.random.default_rng(0)
    points = np.stack([rng.uniform(0.3, 0.7, 50), rng.uniform(-0.2, 0.2, 50), rng.uniform(0.0, 0.2, 50)], -1)
    uv, depth = project(cam, points)
    np.testing.assert_allclose(depth, cam.position[2] - points[:, 2])
    np.testing.assert_allclose(deproject(cam, uv, depth), points, atol=1e-12)
    pixels = rng.uniform([0, 0], [639, 479], size=(50, 2))
    back, d = project(cam, deproject(cam, pixels, 0.6))
    np.testing.assert_allclose(back, pixels, atol=1e-9)
    np.testing.assert_allclose(d, 0.6)


def test_axes_and_principal_point():
    cam = Camera()
    (u0, v0), _ = project(cam, np.array([*cam.position[:2], 0.0]))
    assert (u0, v0) == (pytest.approx(319.5), pytest.approx(239.5))
    # world +x is image right, world +y is image up
    (u1, v1), _ = project(cam, np.array([cam.position[0] + 0.1, cam.position[1] + 0.1, 0.0]))
    assert u1 - u0 == pytest.approx(615 * 0.1 / 0.65) and v0 - v1 == pytest.approx(615 * 0.1 / 0.65)
    assert to_metres(cam, to_pixels(cam, 0.05, 0.6), 0.6) == pytest.approx(0.05)


def test_grasp_round_trip_and_angle_convention():
    cam = Camera()
    grasps = jnp.array([[300.0, 200.0, 0.3, 60.0, 20.0], [400.0, 260.0, -1.2, 45.0, 20.0]])
    depth = jnp.array([0.62, 0.6])
    world = image_to_world(cam, grasps, depth)
    back, d = world_to_image(cam, world, height=20.0)
    np.testing.assert_allclose(back, grasps, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(d, depth, rtol=1e-6)
    np.testing.assert_allclose(world.opening, grasps[:, 3] * depth / cam.focal, rtol=1e-6)
    # The image closing axis (cos t, -sin t) maps to the world direction (cos t, sin t): both jaw
    # contact points, deprojected, lie along the world yaw.
    t = 0.3
    ends = grasps[0, :2] + jnp.array([[1.0], [-1.0]]) * 30 * jnp.array([np.cos(t), -np.sin(t)])
    p = deproject(cam, ends, 0.62)
    np.testing.assert_allclose(np.arctan2(*(p[0, 1::-1] - p[1, 1::-1])), world.yaw[0], atol=1e-5)


def test_camera_json_round_trip():
    cam = Camera(focal=600.0, position=(0.45, 0.02, 0.7))
    assert Camera.from_json(cam.to_json()) == cam
    assert cam.to_dict()["fx"] == 600.0


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="above the table"):
        Camera(position=(0.5, 0.0, -0.1))
    depth = np.full((480, 640), 0.65, np.float32)
    depth[10, 10] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        depth_at(depth, np.array([[100.0, 100.0, 0.0, 40.0, 20.0]]))
    with pytest.raises(ValueError, match=r"expected \(H, W\)"):
        depth_at(np.zeros(5), np.zeros((1, 5)))


def test_depth_at_takes_nearest_surface():
    depth = np.full((48, 64), 0.65, np.float32)
    depth[20, 30] = 0.6
    assert depth_at(depth, np.array([[31.0, 21.0, 0, 10, 5]]), window=2)[0] == pytest.approx(0.6)
    assert depth_at(depth, np.array([[40.0, 21.0, 0, 10, 5]]), window=2)[0] == pytest.approx(0.65)


def test_table_pixel_size_is_table_depth_over_focal_length():
    assert Camera().table_pixel_size == pytest.approx(1.0569e-3, rel=1e-3)  # 0.65 m over 615 px
    assert Camera(position=(0.0, 0.0, 1.3), focal=307.5).table_pixel_size == pytest.approx(1.3 / 307.5)
