"""The Cornell rectangle metric: exact rotated-rectangle IoU and the grasp-match test.

A predicted grasp matches a label when their rectangles overlap with IoU > ``IOU_THRESHOLD`` and
their closing axes differ by at most ``ANGLE_THRESHOLD`` (modulo a half turn). A scene counts as
correct when the chosen grasp, with jaw size ``geometry.DEFAULT_HEIGHT``, matches any positive
label: that is ``rectangle_match(chosen, scene.positives)``.

The IoU is exact: Sutherland-Hodgman clipping of one rectangle against the other, with a fixed
buffer of 8 vertices and a vertex count so that it jits and vmaps, then shoelace areas. The public
functions are jitted (shape checks run at trace time); each new input shape compiles once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.geometry import grasp_to_rect, wrap_angle

IOU_THRESHOLD = 0.25
ANGLE_THRESHOLD = np.pi / 6

# Two convex quadrilaterals intersect in at most 8 vertices; each half-plane clip adds at most one.
_MAX_VERTICES = 8


def _check_grasps(name, grasps):
    if grasps.ndim < 1 or grasps.shape[-1] != 5:
        raise ValueError(
            f"{name}: expected grasps of shape (..., 5) = [x, y, theta, width, height], got shape {grasps.shape}"
        )


def _float_dtype(*arrays):
    # Keep float64 when the caller enabled it; integers and float16 become float32.
    return jnp.result_type(*(a.dtype for a in arrays), jnp.float32)


def _cross(u, v):
    """z component of the 2-D cross product, ``(..., 2) x (..., 2) -> (...)``."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _shoelace(points, count):
    """Signed area of the polygon made of the first ``count`` of ``points (M, 2)``."""
    index = jnp.arange(points.shape[0])
    following = jnp.where(index == count - 1, 0, index + 1)
    # Relative to the first vertex: small slivers far from the origin lose no digits to cancellation.
    points = points - points[0]
    terms = _cross(points, points[following])
    return 0.5 * jnp.sum(jnp.where(index < count, terms, 0.0))


def _clip_half_plane(polygon, edge):
    """One Sutherland-Hodgman step: keeps the part of a convex polygon left of a directed edge.

    Args:
      polygon: ``(points (8, 2), count ())``, the first ``count`` points valid, in order.
      edge: ``(start (2,), end (2,), orientation ())`` of one clipping edge; ``orientation`` is
        the sign of the clipper's signed area, so that "inside" is ``>= 0`` either way round.

    Returns:
      The clipped polygon in the same ``(points (8, 2), count ())`` form.
    """
    points, count = polygon
    start, end, orientation = edge
    index = jnp.arange(_MAX_VERTICES)
    valid = index < count
    previous = points[jnp.where(index == 0, count - 1, index - 1)]
    side_cur = orientation * _cross(end - start, points - start)
    side_prev = orientation * _cross(end - start, previous - start)
    inside_cur = side_cur >= 0
    inside_prev = side_prev >= 0
    crosses = valid & (inside_cur != inside_prev)
    # The denominator is non-zero wherever the crossing is used; the guard keeps gradients finite.
    denominator = jnp.where(crosses, side_prev - side_cur, 1.0)
    t = jnp.where(crosses, side_prev / denominator, 0.0)
    crossing = previous + t[:, None] * (points - previous)
    # Each edge previous -> current emits [crossing if the edge crosses, current if inside].
    emitted = jnp.stack([crossing, points], axis=1).reshape(2 * _MAX_VERTICES, 2)
    keep = jnp.stack([crosses, valid & inside_cur], axis=1).reshape(2 * _MAX_VERTICES)
    slot = jnp.where(keep, jnp.cumsum(keep) - 1, 2 * _MAX_VERTICES)
    clipped = jnp.zeros_like(points).at[slot].set(emitted, mode="drop")
    return (clipped, jnp.minimum(jnp.sum(keep), _MAX_VERTICES)), None


def _pair_iou(a, b):
    """IoU of two grasp rectangles ``(5,)``, ``(5,)`` -> ``()``."""
    # Centre both on a so that corner coordinates stay small: float32 keeps thin rectangles exact.
    offset = jnp.zeros_like(a).at[:2].set(a[:2])
    corners_a = grasp_to_rect(a - offset)  # (4, 2)
    corners_b = grasp_to_rect(b - offset)
    area_a = jnp.abs(a[3] * a[4])
    area_b = jnp.abs(b[3] * b[4])
    # Negative sizes give the same rectangle with reversed corner order; the sign undoes it.
    orientation = jnp.sign(_shoelace(corners_b, 4))
    edges = (corners_b, jnp.roll(corners_b, -1, axis=0), jnp.broadcast_to(orientation, (4,)))
    start = jnp.zeros((_MAX_VERTICES, 2), corners_a.dtype).at[:4].set(corners_a)
    (clipped, count), _ = jax.lax.scan(_clip_half_plane, (start, jnp.asarray(4)), edges)
    intersection = jnp.clip(jnp.abs(_shoelace(clipped, count)), 0.0, jnp.minimum(area_a, area_b))
    union = area_a + area_b - intersection
    proper = (area_a > 0) & (area_b > 0)
    iou = jnp.where(proper, intersection / jnp.where(proper, union, 1.0), 0.0)
    # NaN input must not pass for a clean 0 ("no overlap"): let it show.
    return jnp.where(jnp.isnan(a).any() | jnp.isnan(b).any(), jnp.nan, iou)


@jax.jit
def rectangle_iou(a, b):
    """Exact intersection over union of rotated grasp rectangles.

    Args:
      a, b: grasps ``(..., 5)`` = [x, y, theta, width, height]; the leading dimensions broadcast
        numpy-style, e.g. ``(P, 1, 5)`` and ``(1, L, 5)`` give ``(P, L)``.

    Returns:
      IoU ``(...)`` in ``[0, 1]``, in the inputs' float dtype. A rectangle of zero area (width or
      height 0) has IoU 0 with everything; NaN coordinates give NaN.
    """
    a, b = jnp.asarray(a), jnp.asarray(b)
    _check_grasps("rectangle_iou: a", a)
    _check_grasps("rectangle_iou: b", b)
    try:
        shape = jnp.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    except ValueError:
        raise ValueError(
            f"rectangle_iou: leading dimensions of a {a.shape} and b {b.shape} do not broadcast"
        ) from None
    dtype = _float_dtype(a, b)
    flat_a = jnp.broadcast_to(a.astype(dtype), (*shape, 5)).reshape(-1, 5)
    flat_b = jnp.broadcast_to(b.astype(dtype), (*shape, 5)).reshape(-1, 5)
    return jax.vmap(_pair_iou)(flat_a, flat_b).reshape(shape)


@jax.jit
def angle_difference(theta_a, theta_b):
    """Unsigned angle between two closing axes modulo a half turn: ``(...) , (...) -> (...)`` in ``[0, pi/2]``."""
    theta_a, theta_b = jnp.asarray(theta_a), jnp.asarray(theta_b)
    dtype = _float_dtype(theta_a, theta_b)
    return jnp.abs(wrap_angle(theta_a.astype(dtype) - theta_b.astype(dtype)))


@jax.jit
def rectangle_match(pred, labels, label_mask=None):
    """The Cornell rectangle metric: does each prediction match any label?

    Args:
      pred: grasps ``(..., 5)``.
      labels: grasps ``(K, 5)``; K may be 0 (then nothing matches). Labels with NaN never match.
      label_mask: optional ``(K,)`` bool, False for padding rows of a padded label set.

    Returns:
      ``(...)`` bool: IoU > ``IOU_THRESHOLD`` and angle difference <= ``ANGLE_THRESHOLD`` for at
      least one (unmasked) label.
    """
    pred, labels = jnp.asarray(pred), jnp.asarray(labels)
    _check_grasps("rectangle_match: pred", pred)
    if labels.ndim != 2 or labels.shape[-1] != 5:
        raise ValueError(f"rectangle_match: expected labels of shape (K, 5), got shape {labels.shape}")
    num_labels = labels.shape[0]
    if label_mask is None:
        label_mask = jnp.ones((num_labels,), bool)
    label_mask = jnp.asarray(label_mask)
    if label_mask.shape != (num_labels,) or label_mask.dtype != jnp.bool_:
        raise ValueError(
            f"rectangle_match: expected label_mask of shape ({num_labels},) and dtype bool for labels "
            f"{labels.shape}, got shape {label_mask.shape} dtype {label_mask.dtype}"
        )
    # (..., 1, 5) against (K, 5): every prediction against every label, as one vmapped batch.
    iou = rectangle_iou(pred[..., None, :], labels)  # (..., K)
    angle = angle_difference(pred[..., None, 2], labels[:, 2])  # (..., K)
    matches = (iou > IOU_THRESHOLD) & (angle <= ANGLE_THRESHOLD) & label_mask
    return jnp.any(matches, axis=-1)
