"""Grasp <-> Cornell rectangle conversions: round trips, the GG-CNN reading, a real Cornell label."""

from __future__ import annotations

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax.geometry import DEFAULT_HEIGHT, closing_axis, grasp_to_rect, rect_to_grasp, wrap_angle, with_size


def random_grasps(rng, n):
    return np.stack(
        [
            rng.uniform(0, 640, n),
            rng.uniform(0, 480, n),
            rng.uniform(-np.pi / 2, np.pi / 2, n),
            rng.uniform(1, 150, n),
            rng.uniform(1, 80, n),
        ],
        axis=-1,
    )


def angle_gap(a, b):
    """Distance between angles modulo pi (the grasp's symmetry)."""
    r = np.mod(np.asarray(a, np.float64) - np.asarray(b, np.float64), np.pi)
    return np.minimum(r, np.pi - r)


def box(p0, p1, height, turn):
    """Rectangle ``(4, 2)`` with edge p0 -> p1 and p1 -> p2 of ``height``, turning by +-90 degrees."""
    p0, p1 = np.asarray(p0, np.float64), np.asarray(p1, np.float64)
    along = (p1 - p0) / np.linalg.norm(p1 - p0)
    across = turn * np.array([-along[1], along[0]]) * height
    return np.stack([p0, p1, p1 + across, p0 + across])


@pytest.mark.parametrize("xp, dtype, tol", [(np, np.float64, 1e-9), (jnp, jnp.float32, 2e-4)])
def test_grasp_rect_grasp_round_trip(xp, dtype, tol):
    rng = np.random.default_rng(0)
    grasps = random_grasps(rng, 500)
    back = rect_to_grasp(grasp_to_rect(xp.asarray(grasps, dtype)))
    assert isinstance(back, type(xp.asarray(grasps, dtype))) and back.dtype == dtype and back.shape == (500, 5)
    back = np.asarray(back, np.float64)
    np.testing.assert_allclose(back[:, [0, 1, 3, 4]], grasps[:, [0, 1, 3, 4]], rtol=tol, atol=tol)
    np.testing.assert_allclose(angle_gap(back[:, 2], grasps[:, 2]), 0.0, atol=tol)
    assert np.all((back[:, 2] >= -np.pi / 2) & (back[:, 2] < np.pi / 2))


@pytest.mark.parametrize(
    "turn, leftwards, order",
    [
        (+1, False, [0, 1, 2, 3]),  # labelled the way grasp_to_rect draws: corners come back as they were
        (+1, True, [2, 3, 0, 1]),  # p0 -> p1 pointing left wraps theta by pi: same loop, from p2
        (-1, False, [3, 2, 1, 0]),  # p1 -> p2 turning the other way: same corners, listed backwards
        (-1, True, [1, 0, 3, 2]),
    ],
)
def test_rect_grasp_rect_round_trip_corner_order(turn, leftwards, order):
    # A grasp holds neither which way p1 -> p2 turns (Cornell files have both) nor which end of the
    # closing axis is p0 (theta is modulo pi): the corners always come back, in the order stated.
    rng = np.random.default_rng(1)
    for _ in range(50):
        p0 = rng.uniform(100, 500, 2)
        step = rng.uniform(5, 80) * np.array([np.cos(a := rng.uniform(-1.5, 1.5)), -np.sin(a)])
        rect = box(p0, p0 - step if leftwards else p0 + step, rng.uniform(5, 60), turn)
        np.testing.assert_allclose(grasp_to_rect(rect_to_grasp(rect)), rect[order], atol=1e-9)


def test_gg_cnn_reading_of_hand_made_rectangles():
    horizontal = np.array([[100, 200], [140, 200], [140, 220], [100, 220]], np.float32)
    np.testing.assert_allclose(rect_to_grasp(horizontal), [120, 210, 0, 40, 20], atol=1e-5)

    # p0 -> p1 going up the image (y decreasing): theta = +pi/2, which wraps to -pi/2.
    up = np.array([[100, 200], [100, 160], [120, 160], [120, 200]], np.float32)
    np.testing.assert_allclose(rect_to_grasp(up), [110, 180, -np.pi / 2, 40, 20], atol=1e-5)

    # Up and to the right in the image is counter-clockwise seen with y up: +45 degrees.
    up_right = box([0, 0], [10, -10], 20, turn=+1)
    np.testing.assert_allclose(rect_to_grasp(up_right)[2:], [np.pi / 4, 10 * np.sqrt(2), 20], atol=1e-9)
    down_right = box([0, 0], [10, 10], 20, turn=+1)
    np.testing.assert_allclose(rect_to_grasp(down_right)[2:], [-np.pi / 4, 10 * np.sqrt(2), 20], atol=1e-9)


def test_grasp_to_rect_puts_the_opening_along_the_closing_axis():
    grasps = np.array([[50, 60, 0, 40, 20], [50, 60, np.pi / 4, 40, 20], [50, 60, -np.pi / 2, 40, 20]])
    rects = grasp_to_rect(grasps)
    np.testing.assert_allclose(rects[:, 1] - rects[:, 0], 40 * closing_axis(grasps[:, 2]), atol=1e-9)
    np.testing.assert_allclose(rects[0, 1] - rects[0, 0], [40, 0], atol=1e-9)
    np.testing.assert_allclose(rects[1, 1] - rects[1, 0], [40 / np.sqrt(2), -40 / np.sqrt(2)], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(rects[:, 2] - rects[:, 1], axis=-1), 20, atol=1e-9)
    np.testing.assert_allclose(rects.mean(axis=1), grasps[:, :2], atol=1e-9)


def test_real_cornell_rectangle(cornell_root):
    lines = (cornell_root / "01" / "pcd0100cpos.txt").read_text().split("\n")
    corners = np.array([[float(v) for v in line.split()] for line in lines if line.strip()]).reshape(-1, 4, 2)
    assert corners.shape[0] >= 1 and np.all(np.isfinite(corners))
    for xp, dtype, tol in [(np, np.float64, 1e-9), (jnp, jnp.float32, 1e-4)]:
        grasps = np.asarray(rect_to_grasp(xp.asarray(corners, dtype)), np.float64)
        for rect, (x, y, theta, width, height) in zip(corners, grasps):
            p0, p1, p2 = rect[0], rect[1], rect[2]
            assert width == pytest.approx(np.linalg.norm(p1 - p0), rel=tol)
            assert height == pytest.approx(np.linalg.norm(p2 - p1), rel=tol)
            np.testing.assert_allclose([x, y], rect.mean(axis=0), rtol=tol)
            assert angle_gap(theta, np.arctan2(-(p1 - p0)[1], (p1 - p0)[0])) == pytest.approx(0, abs=tol)
    # First rectangle of the file: 253 319.7 / 309 324 / 307 350 / 251 345.7.
    first = rect_to_grasp(corners[0])
    np.testing.assert_allclose(first[3:], [np.hypot(56, 4.3), np.hypot(2, 26)], rtol=1e-12)
    assert first[2] == pytest.approx(-np.arctan2(4.3, 56), abs=1e-12)


@pytest.mark.parametrize("xp, dtype", [(np, np.float64), (jnp, jnp.float32)])
def test_wrap_angle_range_and_congruence(xp, dtype):
    rng = np.random.default_rng(2)
    edges = np.array([-np.pi / 2, np.pi / 2, -3 * np.pi / 2, 3 * np.pi / 2, 0.0, np.pi, -np.pi])
    theta = np.concatenate([rng.uniform(-20, 20, 2000), edges, np.nextafter(edges, 10), np.nextafter(edges, -10)])
    theta = xp.asarray(theta, dtype)
    wrapped = wrap_angle(theta)
    assert isinstance(wrapped, type(theta)) and wrapped.dtype == dtype
    wrapped = np.asarray(wrapped, np.float64)
    # Float32 rounding may land a hair on either side of -pi/2; never at or past +pi/2.
    lo = -np.pi / 2 - (0 if dtype == np.float64 else 1e-6)
    assert np.all((wrapped >= lo) & (wrapped < np.pi / 2))
    np.testing.assert_allclose(angle_gap(wrapped, np.asarray(theta, np.float64)), 0.0, atol=2e-6)
    assert wrap_angle(np.pi / 2) == pytest.approx(-np.pi / 2)


def test_with_size_broadcasts_width_and_default_height():
    poses = np.array([[1.0, 2.0, 0.3], [4.0, 5.0, -0.2]], np.float32)
    grasps = with_size(poses, np.array([30.0, 40.0]))
    assert grasps.dtype == np.float32
    np.testing.assert_allclose(grasps, [[1, 2, 0.3, 30, DEFAULT_HEIGHT], [4, 5, -0.2, 40, DEFAULT_HEIGHT]], rtol=1e-6)
    np.testing.assert_allclose(with_size(jnp.asarray(poses), 25.0, 10.0)[:, 3:], [[25, 10], [25, 10]])
