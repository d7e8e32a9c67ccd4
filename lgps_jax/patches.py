"""The 7-channel scene image and the grasp-aligned patches cut from it.

``make_image7`` turns one RGB-D view into an ``(H, W, 7)`` float32 image whose channels all lie in
``[-1, 1]``:

* RGB ``(0..2)``: ``x / 127.5 - 1``.
* depth ``(3)``: ``clip((d - median) / s, -1, 1)`` with ``s = (P_hi - P_lo) / 2`` of the scene's own
  depth percentiles (``PatchConfig.depth_percentiles``, default 2nd and 98th), so a few outliers
  (Cornell's inpainting leaves some near 0.03) neither shift nor squash the rest. Near is negative.
  A scene of constant depth maps to 0.
* normals ``(4..6)``: ``lgps_jax.normals.surface_normals`` of the depth, unit vectors, already in
  ``[-1, 1]``. Their components stay in image axes inside a patch, as the reference pipeline's
  ``cv2.warpAffine`` of the whole image leaves them.

Non-finite depth: ``+inf`` means "nothing hit" (a renderer's ray that missed); it is read as the
farthest finite depth of the scene, so those pixels become far background facing the camera. ``NaN``
and ``-inf`` are always a bug upstream and raise ``ValueError`` with their count and first locations.

``extract_patches`` cuts one ``(P, P, C)`` patch per grasp, rotated so the grasp's closing axis
``(cos t, -sin t)`` (see ``lgps_jax.geometry``) is the patch's x axis and its perpendicular
``(sin t, cos t)`` the patch's y axis: patch pixel (row j, column i) samples the image at

    (x, y) = (cx, cy) + scale * ((i - P/2) * (cos t, -sin t) + (j - P/2) * (sin t, cos t))

with bilinear interpolation. The ``- P/2`` (not ``- (P-1)/2``) makes an axis-aligned patch at an
integer centre exactly ``image[cy - P/2 : cy + P/2, cx - P/2 : cx + P/2]``, which is also what
``cv2.warpAffine(getRotationMatrix2D((cx, cy), -degrees(t), 1))`` followed by that slice gives.
Neighbours outside the image count as ``PatchConfig.fill`` (default 0, the middle of every
channel's range), interpolated like any other pixel (OpenCV's ``BORDER_CONSTANT``).

``extract_stack_patches`` cuts them from a stack of scenes ``(S, H, W, C)``, each grasp from its own
scene, with the scene as a third, integer coordinate: its interpolation weights are exactly 1 and 0,
so a patch is the one ``extract_patches`` cuts from its scene alone (to float rounding, 1e-5),
wherever the scene sits in the stack. Cutting from the scenes stacked into one tall image at
``y + s * H`` instead loses float32 precision in ``y`` (0.004 px at row 45,000, patch values off by
up to 0.006), and a training run then depends on which other scenes were in its call.

Sampling is ``jax.scipy.ndimage.map_coordinates(order=1, mode="constant")``, one channel at a time
(vmapped). A hand gather of the four neighbours (all channels per fetch) measured the same on CPU
(ratio 1.01, 2-core box, 500 patches); ``experiments/bench_patches.py`` keeps it for the comparison.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.ndimage import map_coordinates

from lgps_jax.normals import surface_normals


@dataclasses.dataclass(frozen=True)
class PatchConfig:
    """How scene images are built and patches cut (hashable: static under ``jax.jit``).

    Attributes:
      size: patch side ``P`` in patch pixels.
      scale: image pixels per patch pixel (2.0 covers a 2P x 2P image window at half resolution).
      fill: value of every channel outside the image.
      depth_percentiles: (low, high) percentiles whose half-distance scales the depth channel.
      pixel_size: lateral size of one image pixel in depth units, the normals' slope scale
        (``lgps_jax.normals``); the default suits Cornell (~1.2 depth / 525 px focal length).
    """

    size: int = 128
    scale: float = 1.0
    fill: float = 0.0
    depth_percentiles: tuple[float, float] = (2.0, 98.0)
    pixel_size: float = 0.0023

    def __post_init__(self):
        if self.size < 1:
            raise ValueError(f"PatchConfig.size is {self.size}; expected a positive patch side")
        if not self.scale > 0:
            raise ValueError(f"PatchConfig.scale is {self.scale}; expected > 0")
        if not -1.0 <= self.fill <= 1.0:
            raise ValueError(f"PatchConfig.fill is {self.fill}; expected a value in [-1, 1]")
        lo, hi = self.depth_percentiles
        if not 0.0 <= lo < hi <= 100.0:
            raise ValueError(
                f"PatchConfig.depth_percentiles is {self.depth_percentiles}; expected 0 <= low < high <= 100"
            )
        if not self.pixel_size > 0:
            raise ValueError(f"PatchConfig.pixel_size is {self.pixel_size}; expected > 0")


def _finite_depth(depth: np.ndarray) -> np.ndarray:
    """Depth ``(H, W)`` with ``+inf`` read as the farthest finite depth; NaN / -inf raise."""
    bad = np.isnan(depth) | (depth == -np.inf)
    if bad.any():
        rows, cols = np.nonzero(bad)
        first = ", ".join(f"(row {r}, col {c})" for r, c in zip(rows[:5], cols[:5]))
        raise ValueError(
            f"make_image7: depth has {bad.sum()} NaN or -inf pixels, first at {first}; "
            "expected finite depth (+inf is allowed and means nothing was hit)"
        )
    missed = depth == np.inf
    if missed.all():
        raise ValueError(f"make_image7: all {depth.size} depth pixels are +inf; expected some finite depth")
    if missed.any():
        depth = np.where(missed, depth[~missed].max(), depth)
    return depth


@functools.partial(jax.jit, static_argnames="pixel_size")
def _image7(rgb, depth, low_mid_high, pixel_size: float):
    lo, mid, hi = low_mid_high[0], low_mid_high[1], low_mid_high[2]
    half_spread = (hi - lo) / 2
    d = jnp.where(half_spread > 0, (depth - mid) / jnp.where(half_spread > 0, half_spread, 1.0), 0.0)
    return jnp.concatenate(
        [
            rgb.astype(jnp.float32) / 127.5 - 1.0,
            jnp.clip(d, -1.0, 1.0)[..., None],
            surface_normals(depth, pixel_size),
        ],
        axis=-1,
    )


def make_image7(rgb, depth, config: PatchConfig = PatchConfig()):
    """RGB ``(H, W, 3)`` uint8 + depth ``(H, W)`` float -> ``(H, W, 7)`` float32 in ``[-1, 1]``.

    Channels: RGB, depth, normals (x, y, z); the rules are in the module docstring.
    """
    rgb = np.asarray(rgb)
    depth = np.asarray(depth)
    if rgb.ndim != 3 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"make_image7: rgb is {rgb.dtype} {rgb.shape}; expected uint8 (H, W, 3)")
    if depth.shape != rgb.shape[:2] or not np.issubdtype(depth.dtype, np.floating):
        raise ValueError(
            f"make_image7: depth is {depth.dtype} {depth.shape}; expected float (H, W) = {rgb.shape[:2]} like the rgb"
        )
    if min(depth.shape) < 2:
        raise ValueError(f"make_image7: image is {depth.shape}; expected at least 2 x 2 pixels")
    depth = _finite_depth(depth).astype(np.float32)
    # numpy's selection is ~30x faster than jnp.percentile's full sort on CPU, and depth starts on the host.
    lo, hi = config.depth_percentiles
    low_mid_high = np.percentile(depth, [lo, 50.0, hi]).astype(np.float32)
    return _image7(jnp.asarray(rgb), jnp.asarray(depth), jnp.asarray(low_mid_high), config.pixel_size)


def _grid(pose, config: PatchConfig):
    """Image coordinates ``(x, y)``, each ``(P, P)``, of the patch pixels at ``pose (3,)`` [x, y, theta]."""
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    offsets = (jnp.arange(config.size, dtype=jnp.float32) - config.size / 2) * config.scale
    u, v = offsets[None, :], offsets[:, None]  # along / across the closing axis
    return pose[0] + u * c + v * s, pose[1] - u * s + v * c


def _sample(planes, leading, x, y, config: PatchConfig):
    """Bilinear samples ``(P, P, C)`` of ``planes (..., H, W, C)`` at ``(x, y)``; ``leading``: the
    integer coordinates of the axes before ``H`` (one ``(P, P)`` array each)."""
    height, width = planes.shape[-3:-1]

    def channel(plane):
        return map_coordinates(plane, [*leading, y, x], order=1, mode="constant", cval=config.fill)

    out = jax.vmap(channel, in_axes=-1, out_axes=-1)(planes)
    # The weights sum to 1 only up to rounding: pixels with no neighbour inside get the fill exactly.
    seen = (x >= -1) & (x < width) & (y >= -1) & (y < height)
    return jnp.where(seen[..., None], out, jnp.asarray(config.fill, planes.dtype))


def _patch(image, pose, config: PatchConfig):
    """One patch ``(P, P, C)`` of ``image (H, W, C)`` at ``pose (3,)`` [x, y, theta]."""
    x, y = _grid(pose, config)
    return _sample(image, [], x, y, config)


def _stack_patch(images, scene, pose, config: PatchConfig):
    """One patch ``(P, P, C)`` of scene ``scene ()`` of ``images (S, H, W, C)`` at ``pose (3,)``."""
    x, y = _grid(pose, config)
    return _sample(images, [jnp.full_like(x, scene)], x, y, config)


def _check_grasps(name: str, grasps) -> None:
    if grasps.ndim != 2 or grasps.shape[-1] not in (3, 5):
        raise ValueError(
            f"{name}: grasps have shape {grasps.shape}; expected (N, 3) [x, y, theta] or (N, 5) "
            "(a single grasp is grasps[None])"
        )
    if grasps.shape[0] == 0:
        raise ValueError(f"{name}: got 0 grasps; expected at least one candidate")


@functools.partial(jax.jit, static_argnames="config")
def extract_patches(image7, grasps, config: PatchConfig = PatchConfig()):
    """Grasp-aligned patches ``(N, P, P, C)`` of ``image7 (H, W, C)`` (C = 7 for ``make_image7``).

    ``grasps``: ``(N, 3)`` [x, y, theta] or ``(N, 5)`` grasps (width and height are not used: the
    patch's extent is ``config.size * config.scale`` image pixels). Geometry and fill are in the
    module docstring.
    """
    if image7.ndim != 3:
        raise ValueError(f"extract_patches: image7 has shape {image7.shape}; expected (H, W, C)")
    _check_grasps("extract_patches", grasps)
    image7 = jnp.asarray(image7, jnp.float32)
    poses = jnp.asarray(grasps[:, :3], jnp.float32)
    return jax.vmap(_patch, in_axes=(None, 0, None))(image7, poses, config)


@functools.partial(jax.jit, static_argnames="config")
def extract_stack_patches(images7, scenes, grasps, config: PatchConfig = PatchConfig()):
    """Patches ``(N, P, P, C)``, grasp ``n`` cut from scene ``scenes[n]`` of ``images7 (S, H, W, C)``.

    ``scenes``: ``(N,)`` integer scene indices in ``[0, S)`` (outside it a patch is all fill, as jit
    cannot raise on values); ``grasps``: as for ``extract_patches``. Patch ``n`` equals
    ``extract_patches(images7[scenes[n]], grasps[n][None])`` up to float rounding and does not depend
    on the other scenes of the stack (module docstring). No scene is copied per grasp, which is what
    lets a training batch gather from many scenes at once.
    """
    if images7.ndim != 4:
        raise ValueError(f"extract_stack_patches: images7 has shape {images7.shape}; expected (S, H, W, C)")
    _check_grasps("extract_stack_patches", grasps)
    if scenes.shape != grasps.shape[:1]:
        raise ValueError(f"extract_stack_patches: scenes have shape {scenes.shape}; expected ({grasps.shape[0]},), "
                         "one scene index per grasp")
    images7 = jnp.asarray(images7, jnp.float32)
    poses = jnp.asarray(grasps[:, :3], jnp.float32)
    # Exact in float32 below 2**24 scenes, so the scene axis' interpolation weights are exactly 1 and 0.
    scenes = jnp.asarray(scenes).astype(jnp.float32)
    return jax.vmap(_stack_patch, in_axes=(None, 0, 0, None))(images7, scenes, poses, config)
