"""The rectangle metric: exact IoU against shapely, edge cases, the match rule, bad input."""

from __future__ import annotations

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import shapely

from lgps_jax.geometry import grasp_to_rect, rect_to_grasp
from lgps_jax.metrics import (
    ANGLE_THRESHOLD,
    IOU_THRESHOLD,
    angle_difference,
    rectangle_iou,
    rectangle_match,
)


def shapely_iou(a, b):
    """Reference IoU of grasps ``(N, 5)``, ``(N, 5)`` in float64 through shapely polygons."""
    out = []
    for pa, pb in zip(grasp_to_rect(np.asarray(a, np.float64)), grasp_to_rect(np.asarray(b, np.float64))):
        poly_a, poly_b = shapely.Polygon(pa), shapely.Polygon(pb)
        inter = poly_a.intersection(poly_b).area
        out.append(inter / (poly_a.area + poly_b.area - inter))
    return np.array(out)


def random_grasps(rng, n, centre=250.0, spread=50.0):
    """Grasps ``(n, 5)`` float32 around an image-like centre, a third of them thin (height < 2 px)."""
    thin = rng.uniform(size=n) < 1 / 3
    height = np.where(thin, rng.uniform(0.05, 2.0, n), rng.uniform(1.0, 80.0, n))
    return np.stack(
        [
            rng.uniform(centre - spread, centre + spread, n),
            rng.uniform(centre - spread, centre + spread, n),
            rng.uniform(-np.pi / 2, np.pi / 2, n),
            rng.uniform(0.5, 120.0, n),
            height,
        ],
        axis=-1,
    ).astype(np.float32)


def grasp(x, y, theta, width, height):
    return jnp.array([x, y, theta, width, height], jnp.float32)


def test_iou_matches_shapely_on_random_pairs():
    rng = np.random.default_rng(0)
    a = random_grasps(rng, 1000)
    b = random_grasps(rng, 1000)
    # Half the pairs close together so that most overlap, some barely.
    b[:500, :2] = a[:500, :2] + rng.normal(0.0, 20.0, (500, 2)).astype(np.float32)
    expected = shapely_iou(a, b)
    got = np.asarray(rectangle_iou(a, b))
    assert (expected > 0).sum() > 500 and (expected == 0).sum() > 100
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-6)
    assert np.all((got == 0) == (expected == 0))


def test_identical_rectangles_have_iou_one():
    rng = np.random.default_rng(1)
    a = random_grasps(rng, 50)
    np.testing.assert_allclose(rectangle_iou(a, a), 1.0, rtol=1e-5)


def test_disjoint_and_touching_rectangles_have_iou_zero():
    a = grasp(100, 100, 0.3, 40, 20)
    assert rectangle_iou(a, grasp(300, 100, -0.7, 40, 20)) == 0.0
    # Sharing the edge x = 120 only.
    assert rectangle_iou(grasp(100, 100, 0, 40, 20), grasp(140, 100, 0, 40, 20)) == pytest.approx(0.0, abs=1e-6)


def test_rectangle_inside_another_gives_area_ratio():
    outer = grasp(200, 150, 0.2, 100, 60)
    inner = grasp(210, 145, -0.9, 20, 10)  # well inside, at another angle
    assert rectangle_iou(outer, inner) == pytest.approx(200 / 6000, rel=1e-5)
    assert rectangle_iou(inner, outer) == pytest.approx(200 / 6000, rel=1e-5)


@pytest.mark.parametrize("shift", [0.0, 5.0, 21.5, 26.7, 39.0])
def test_sliding_along_the_closing_axis(shift):
    # Same 40 x 20 rectangle slid by `shift` along x: IoU = (40 - s) / (40 + s).
    a = grasp(100, 100, 0, 40, 20)
    b = grasp(100 + shift, 100, 0, 40, 20)
    expected = (40 - shift) / (40 + shift)
    assert rectangle_iou(a, b) == pytest.approx(expected, rel=1e-5)
    assert bool(rectangle_match(a, b[None])) == (expected > IOU_THRESHOLD)


def test_crossing_at_ninety_degrees():
    a = grasp(100, 100, 0, 60, 20)  # 60 along x, 20 along y
    b = grasp(100, 100, np.pi / 2, 50, 30)  # closing axis along y: 30 along x, 50 along y
    inter = min(60, 30) * min(20, 50)
    expected = inter / (60 * 20 + 50 * 30 - inter)
    assert expected > IOU_THRESHOLD
    assert rectangle_iou(a, b) == pytest.approx(expected, rel=1e-5)
    assert not rectangle_match(a, b[None])
    # The same footprint with the closing axis along x does match: only the angle failed.
    same_footprint = grasp(100, 100, 0, 30, 50)
    assert rectangle_iou(a, same_footprint) == pytest.approx(expected, rel=1e-5)
    assert rectangle_match(a, same_footprint[None])


def test_angles_either_side_of_the_wrap():
    a = grasp(100, 100, np.pi / 2 - 1e-3, 50, 20)
    b = grasp(100, 100, -np.pi / 2 + 1e-3, 50, 20)
    assert angle_difference(a[2], b[2]) == pytest.approx(2e-3, abs=1e-6)
    assert rectangle_iou(a, b) > 0.9
    assert rectangle_match(a, b[None])


@pytest.mark.parametrize("delta, matches", [(ANGLE_THRESHOLD - 1e-3, True), (ANGLE_THRESHOLD + 1e-3, False)])
def test_angle_threshold(delta, matches):
    a = grasp(100, 100, 0.1, 40, 38)
    b = grasp(100, 100, 0.1 + delta, 40, 38)
    assert rectangle_iou(a, b) > 0.6  # overlap is not what decides
    assert bool(rectangle_match(a, b[None])) == matches


def test_angle_difference_values_and_range():
    assert angle_difference(0.3, -0.3) == pytest.approx(0.6, abs=1e-6)
    assert angle_difference(0.1, 0.1 + np.pi) == pytest.approx(0.0, abs=1e-6)
    assert angle_difference(0.0, np.pi / 2) == pytest.approx(np.pi / 2, abs=1e-6)
    assert angle_difference(1.4, -1.4) == pytest.approx(np.pi - 2.8, abs=1e-6)
    rng = np.random.default_rng(2)
    ta, tb = rng.uniform(-10, 10, (2, 1000)).astype(np.float32)
    d = np.asarray(angle_difference(ta, tb))
    assert d.dtype == np.float32
    assert np.all((d >= 0) & (d <= np.pi / 2 + 1e-6))
    np.testing.assert_allclose(d, angle_difference(tb, ta), atol=5e-6)  # float32 of |angles| up to 20
    # Congruent to +-(ta - tb) modulo pi.
    def distance_to_multiple_of_pi(x):
        r = np.mod(x, np.pi)
        return np.minimum(r, np.pi - r)

    residual = np.minimum(distance_to_multiple_of_pi(ta - tb - d), distance_to_multiple_of_pi(ta - tb + d))
    np.testing.assert_allclose(residual, 0.0, atol=1e-5)


def test_zero_area_input_gives_zero_without_nan():
    a = grasp(100, 100, 0.2, 40, 20)
    for degenerate in (grasp(100, 100, 0.2, 0, 20), grasp(100, 100, 0.2, 40, 0), grasp(100, 100, 0.2, 0, 0)):
        assert rectangle_iou(a, degenerate) == 0.0
        assert rectangle_iou(degenerate, a) == 0.0
        assert rectangle_iou(degenerate, degenerate) == 0.0
        gradient = jax.grad(rectangle_iou, argnums=(0, 1))(a, degenerate)
        assert all(np.all(np.isfinite(g)) for g in gradient)


def test_gradients_are_finite_and_point_towards_overlap():
    a = grasp(100, 100, 0.0, 40, 20)
    b = grasp(110, 100, 0.0, 40, 20)
    d_a = jax.grad(rectangle_iou)(a, b)
    assert np.all(np.isfinite(d_a))
    assert d_a[0] > 0  # moving a towards b raises the IoU
    assert np.all(np.isfinite(jax.grad(rectangle_iou)(a, a)))


def test_negative_sizes_are_the_same_rectangle():
    a = grasp(100, 100, 0.4, 40, 20)
    b = grasp(112, 95, -0.2, 30, 25)
    flipped = b.at[3].multiply(-1).at[4].multiply(-1)
    assert rectangle_iou(a, flipped) == pytest.approx(float(rectangle_iou(a, b)), rel=1e-5)
    assert rectangle_iou(a, b.at[3].multiply(-1)) == pytest.approx(float(rectangle_iou(a, b)), rel=1e-5)


def test_broadcasting_shapes_and_values():
    rng = np.random.default_rng(3)
    p = random_grasps(rng, 4, spread=10)
    labels = random_grasps(rng, 3, spread=10)
    table = np.asarray(rectangle_iou(p[:, None, :], labels[None, :, :]))
    assert table.shape == (4, 3)
    pairs = shapely_iou(np.repeat(p, 3, axis=0), np.tile(labels, (4, 1))).reshape(4, 3)
    np.testing.assert_allclose(table, pairs, rtol=1e-4, atol=1e-6)
    assert rectangle_iou(p[0], labels).shape == (3,)
    np.testing.assert_allclose(rectangle_iou(p[0], labels), table[0], rtol=1e-6)
    assert rectangle_iou(p[0], labels[0]).shape == ()
    assert rectangle_iou(np.zeros((0, 5), np.float32), labels[:1]).shape == (0,)


def test_jit_and_vmap_agree_with_a_direct_call():
    rng = np.random.default_rng(4)
    a = random_grasps(rng, 64, spread=15)
    b = random_grasps(rng, 64, spread=15)
    direct = np.asarray(rectangle_iou(a, b))
    np.testing.assert_allclose(jax.jit(rectangle_iou)(a, b), direct, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(jax.vmap(rectangle_iou)(a, b), direct, rtol=1e-6, atol=1e-7)
    labels = b[:5]
    np.testing.assert_array_equal(jax.jit(rectangle_match)(a, labels), rectangle_match(a, labels))


def test_dtypes():
    a = np.array([100, 100, 0, 40, 20], np.int32)
    assert rectangle_iou(a, a).dtype == jnp.float32
    a32 = a.astype(np.float32)
    assert rectangle_iou(a32, a32).dtype == jnp.float32
    assert rectangle_match(a32, a32[None]).dtype == jnp.bool_


def test_match_batches_and_any_label():
    labels = jnp.stack([grasp(100, 100, 0, 40, 20), grasp(300, 300, 1.0, 40, 20)])
    pred = jnp.stack(
        [
            jnp.stack([grasp(102, 101, 0.1, 40, 38), grasp(300, 300, 0.9, 40, 38), grasp(500, 100, 0, 40, 38)]),
            jnp.stack([grasp(100, 100, 1.2, 40, 38), grasp(300, 302, 1.0, 40, 20), grasp(100, 100, 0, 40, 20)]),
        ]
    )  # (2, 3, 5)
    expected = np.array([[True, True, False], [False, True, True]])
    np.testing.assert_array_equal(rectangle_match(pred, labels), expected)
    # Each prediction alone gives the same answer.
    for index in np.ndindex(2, 3):
        assert bool(rectangle_match(pred[index], labels)) == expected[index]


def test_label_mask_and_empty_labels():
    pred = jnp.stack([grasp(100, 100, 0, 40, 38), grasp(300, 300, 1.0, 40, 38)])
    labels = jnp.stack([grasp(100, 100, 0, 40, 20), grasp(300, 300, 1.0, 40, 20), jnp.full((5,), jnp.nan)])
    np.testing.assert_array_equal(rectangle_match(pred, labels), [True, True])
    np.testing.assert_array_equal(rectangle_match(pred, labels, jnp.array([False, True, False])), [False, True])
    np.testing.assert_array_equal(rectangle_match(pred, labels, np.zeros(3, bool)), [False, False])
    empty = rectangle_match(pred, jnp.zeros((0, 5), jnp.float32))
    assert empty.shape == (2,) and not empty.any()
    assert rectangle_match(jnp.zeros((0, 5)), labels).shape == (0,)


def test_nan_input_gives_nan_iou_and_no_match():
    a = grasp(100, 100, 0, 40, 20)
    assert np.isnan(rectangle_iou(a.at[0].set(jnp.nan), a))
    assert np.isnan(rectangle_iou(a, a.at[2].set(jnp.nan)))
    assert not rectangle_match(a, a.at[3].set(jnp.nan)[None])


def test_bad_shapes_are_named():
    a = jnp.zeros((3, 5))
    with pytest.raises(ValueError, match=r"a: expected grasps of shape \(\.\.\., 5\).*\(3, 4\)"):
        rectangle_iou(jnp.zeros((3, 4)), a)
    with pytest.raises(ValueError, match=r"b: expected .*got shape \(\)"):
        rectangle_iou(a, jnp.zeros(()))
    with pytest.raises(ValueError, match=r"\(3, 5\) and b \(2, 5\) do not broadcast"):
        rectangle_iou(a, jnp.zeros((2, 5)))
    with pytest.raises(ValueError, match=r"labels of shape \(K, 5\), got shape \(2, 3, 5\)"):
        rectangle_match(a, jnp.zeros((2, 3, 5)))
    with pytest.raises(ValueError, match=r"pred: expected .*\(3, 6\)"):
        rectangle_match(jnp.zeros((3, 6)), a)
    with pytest.raises(ValueError, match=r"label_mask of shape \(3,\).*got shape \(2,\)"):
        rectangle_match(a, a, jnp.ones(2, bool))
    with pytest.raises(ValueError, match=r"dtype bool.*float32"):
        rectangle_match(a, a, jnp.ones(3, jnp.float32))


def test_real_cornell_labels_match_themselves(cornell_root):
    corners = np.loadtxt(cornell_root / "01" / "pcd0100cpos.txt").reshape(-1, 4, 2)
    labels = rect_to_grasp(corners.astype(np.float32))
    assert np.all(rectangle_match(labels, labels))
    # Every label against shapely on the raw (slightly skewed) corners' fitted rectangles.
    table = np.asarray(rectangle_iou(labels[:, None], labels[None]))
    np.testing.assert_allclose(np.diag(table), 1.0, rtol=1e-5)
    k = len(labels)
    pairs = shapely_iou(np.repeat(labels, k, axis=0), np.tile(labels, (k, 1))).reshape(k, k)
    np.testing.assert_allclose(table, pairs, rtol=1e-4, atol=1e-6)
