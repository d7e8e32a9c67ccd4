"""The 7-channel image (make_image7), depth normals and grasp-aligned patches (extract_patches)."""

from __future__ import annotations

import lgps_jax  # noqa: F401  (safe XLA flags before jax)

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tifffile

from lgps_jax.geometry import closing_axis, with_size
from lgps_jax.normals import surface_normals
from lgps_jax.patches import PatchConfig, extract_patches, extract_stack_patches, make_image7

P = PatchConfig().size
HALF = P // 2


def _random_image(shape=(200, 240, 7), seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, shape).astype(np.float32)


def _smooth_image(size=320, channels=7):
    """Low-frequency channels (wavelengths >= ~63 px) so two bilinear resamplings nearly commute."""
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    k = np.arange(channels, dtype=np.float32)[:, None, None]
    return np.moveaxis(np.sin(x / (10 + k) + 0.3 * k) * np.cos(y / (12 + k) - 0.2 * k), 0, -1).astype(np.float32)


def _cornell(root, scene_id="pcd0100"):
    rgb = cv2.cvtColor(cv2.imread(str(root / "01" / f"{scene_id}r.png")), cv2.COLOR_BGR2RGB)
    return rgb, tifffile.imread(root / "01" / f"{scene_id}d.tiff").astype(np.float32)


def _cv2_patches(image, poses, size=P):
    """Reference: cv2.warpAffine per grasp (4 + 3 channels) straight into a size x size output."""
    out = []
    for x, y, theta in poses:
        m = cv2.getRotationMatrix2D((float(x), float(y)), -float(np.degrees(theta)), 1.0)
        m[:, 2] += (size / 2 - x, size / 2 - y)
        parts = [cv2.warpAffine(np.ascontiguousarray(image[..., a:b]), m, (size, size), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0) for a, b in ((0, 4), (4, 7))]
        out.append(np.concatenate(parts, axis=-1))
    return np.stack(out)


# ---------------------------------------------------------------- geometry of the patches


def test_axis_aligned_crop_is_exact_slice():
    image = _random_image()
    poses = np.array([[100, 90, 0.0], [64, 64, 0.0], [175, 135, 0.0]], np.float32)
    patches = np.asarray(extract_patches(image, poses))
    assert patches.shape == (3, P, P, 7) and patches.dtype == np.float32
    for patch, (x, y, _) in zip(patches, poses.astype(int)):
        np.testing.assert_array_equal(patch, image[y - HALF:y + HALF, x - HALF:x + HALF])


def test_scale_two_is_strided_slice():
    image = _random_image((300, 300, 7))
    config = PatchConfig(size=32, scale=2.0)
    patch = np.asarray(extract_patches(image, np.array([[150, 140, 0.0]], np.float32), config))[0]
    np.testing.assert_array_equal(patch, image[140 - 32:140 + 32:2, 150 - 32:150 + 32:2])


def test_five_column_grasps_ignore_size():
    image = _random_image()
    poses = np.array([[100, 90, 0.4], [120, 110, -1.2]], np.float32)
    grasps = with_size(poses, width=np.array([30.0, 80.0], np.float32))
    np.testing.assert_array_equal(np.asarray(extract_patches(image, grasps)), np.asarray(extract_patches(image, poses)))


@pytest.mark.parametrize("theta", [0.3, -0.9, 1.4, -np.pi / 2])
def test_patch_axes_follow_closing_axis(theta):
    # Bilinear sampling of a linear image is exact, so patch pixels read back the image (x, y) they sample.
    y, x = np.mgrid[0:400, 0:400].astype(np.float32)
    image = np.stack([x, y], axis=-1)
    centre = np.array([201.0, 187.5], np.float32)
    patch = np.asarray(extract_patches(image, np.array([[*centre, theta]], np.float32)))[0]
    along = np.asarray(closing_axis(np.float32(theta)))
    across = np.array([-along[1], along[0]])  # (sin t, cos t): the closing axis turned clockwise on screen
    np.testing.assert_allclose(patch[HALF, HALF], centre, atol=1e-3)
    np.testing.assert_allclose(patch[HALF, HALF + 20], centre + 20 * along, atol=1e-3)
    np.testing.assert_allclose(patch[HALF + 30, HALF], centre + 30 * across, atol=1e-3)
    np.testing.assert_allclose(patch[0, 0], centre - HALF * (along + across), atol=1e-3)


def test_quarter_turn_is_rot90():
    # theta = pi/2: closing axis points up the image, so the patch is the slice turned clockwise (up to cos(pi/2)
    # being ~4e-8 in float32, which leaves a 1e-5 blend of the neighbour).
    image = _random_image()
    patch = np.asarray(extract_patches(image, np.array([[120, 100, np.pi / 2]], np.float32)))[0]
    expected = np.rot90(image[100 - HALF + 1:100 + HALF + 1, 120 - HALF:120 + HALF], k=-1)
    np.testing.assert_allclose(patch, expected, atol=1e-4)


@pytest.mark.parametrize("degrees", [17.0, -63.0, 90.0, 145.0])
def test_rotated_image_gives_unrotated_patch(degrees):
    image = _smooth_image()
    centre = (160.0, 160.0)
    rotated = np.concatenate(
        [cv2.warpAffine(np.ascontiguousarray(image[..., a:b]), cv2.getRotationMatrix2D(centre, degrees, 1.0),
                        image.shape[1::-1], flags=cv2.INTER_LINEAR) for a, b in ((0, 4), (4, 7))], axis=-1)
    theta = np.float32(np.radians(degrees))  # the image turned counter-clockwise on screen by theta
    patch = np.asarray(extract_patches(rotated, np.array([[*centre, theta]], np.float32)))[0]
    upright = image[160 - HALF:160 + HALF, 160 - HALF:160 + HALF]
    # The whole patch lies within radius 91 px < 160 of the centre (interior); two bilinear resamplings of
    # channels of unit amplitude and wavelength >= 63 px differ by < 0.004 (measured), so 0.01 has margin.
    assert np.abs(patch - upright).max() < 0.01


def test_matches_cv2_on_cornell(cornell_root):
    image7 = np.asarray(make_image7(*_cornell(cornell_root)))
    rng = np.random.default_rng(3)
    n = 12
    poses = np.stack([rng.uniform(0, 640, n), rng.uniform(0, 480, n), rng.uniform(-np.pi / 2, np.pi / 2, n)], 1)
    poses = poses.astype(np.float32)  # float centres, some near or past the border (fill = 0 in both)
    ours = np.asarray(extract_patches(image7, poses))
    reference = _cv2_patches(image7, poses)
    # Measured 8e-5 (OpenCV 5.1); both are bilinear with a constant border, differing only in rounding.
    np.testing.assert_allclose(ours, reference, atol=1e-3)


def test_outside_image_is_fill():
    image = _random_image((100, 120, 7))
    config = PatchConfig(size=32, fill=0.25)
    far = np.asarray(extract_patches(image, np.array([[-500, 40, 0.7]], np.float32), config))[0]
    np.testing.assert_array_equal(far, np.full((32, 32, 7), 0.25, np.float32))
    # Centre on the left edge: patch columns 0..15 sample x = -16..-1 (outside), 16..31 sample x = 0..15.
    edge = np.asarray(extract_patches(image, np.array([[0, 50, 0.0]], np.float32), config))[0]
    np.testing.assert_array_equal(edge[:, :16], np.full((32, 16, 7), 0.25, np.float32))
    np.testing.assert_array_equal(edge[:, 16:], image[50 - 16:50 + 16, 0:16])
    # Half a pixel past the edge blends half the border pixel with half the fill (OpenCV's BORDER_CONSTANT).
    half = np.asarray(extract_patches(image, np.array([[-0.5 + 16, 50, 0.0]], np.float32), config))[0]
    np.testing.assert_allclose(half[:, 0], 0.5 * 0.25 + 0.5 * image[34:66, 0], atol=1e-6)


# ---------------------------------------------------------------- jit / vmap / shapes


def test_jit_vmap_shapes():
    image = jnp.asarray(_random_image((90, 110, 7)))
    config = PatchConfig(size=16, scale=1.5)
    poses = jnp.array([[40, 50, 0.1], [60, 30, -0.4], [10, 80, 1.0], [55, 45, 0.0]], jnp.float32)
    direct = extract_patches(image, poses, config)
    assert direct.shape == (4, 16, 16, 7)
    nested = jax.jit(lambda im, g: extract_patches(im, g, config) * 2)(image, poses)
    np.testing.assert_allclose(np.asarray(nested), 2 * np.asarray(direct), rtol=1e-6)
    # A batch of scenes: vmap over (image, candidates) pairs.
    batched = jax.vmap(lambda im, g: extract_patches(im, g, config))(jnp.stack([image, -image]), jnp.stack([poses, poses]))
    assert batched.shape == (2, 4, 16, 16, 7)
    np.testing.assert_allclose(np.asarray(batched[1]), -np.asarray(direct), atol=1e-6)
    # Any channel count works (the 7 is make_image7's).
    assert extract_patches(image[..., :2], poses, config).shape == (4, 16, 16, 2)


def test_stack_patches_equal_the_scene_alone_wherever_it_sits():
    # Deep enough that a tall image of the stack would put scene 1,500 at row 1,500 * 40 = 60,000,
    # where float32 rows are 0.004 px apart.
    config = PatchConfig(size=16, scale=1.5, fill=0.25)
    scene = jnp.asarray(_random_image((40, 48, 2)))  # any channel count: two keep the stack small
    stack = jnp.zeros((1501, 40, 48, 2), jnp.float32)
    poses = jnp.array([[20.3, 17.6, 0.3], [5.0, 38.2, -1.1], [47.5, 0.4, 2.0]], jnp.float32)
    alone = np.asarray(extract_patches(scene, poses, config))
    for at in (0, 3, 1500):
        got = extract_stack_patches(stack.at[at].set(scene), jnp.full(3, at), poses, config)
        np.testing.assert_allclose(np.asarray(got), alone, atol=1e-5)
    # Mixed scenes in one call, and no leak between neighbours: the zero scenes beside it stay zero
    # inside the image and fill outside it.
    mixed = np.asarray(extract_stack_patches(stack.at[3].set(scene), jnp.array([3, 2, 4]), poses, config))
    np.testing.assert_allclose(mixed[0], alone[0], atol=1e-5)
    outside = np.asarray(extract_patches(jnp.zeros_like(scene), poses, config))
    np.testing.assert_array_equal(mixed[1:], outside[1:])
    with pytest.raises(ValueError, match=r"scenes have shape \(2,\); expected \(3,\)"):
        extract_stack_patches(stack[:4], jnp.zeros(2, jnp.int32), poses, config)
    with pytest.raises(ValueError, match=r"images7 has shape \(40, 48, 2\); expected \(S, H, W, C\)"):
        extract_stack_patches(scene, jnp.zeros(3, jnp.int32), poses, config)


@pytest.mark.parametrize(
    "image_shape, grasps_shape, match",
    [
        ((50, 60), (2, 3), r"image7 has shape \(50, 60\)"),
        ((50, 60, 7), (3,), r"grasps\[None\]"),
        ((50, 60, 7), (2, 4), r"grasps have shape \(2, 4\)"),
        ((50, 60, 7), (0, 3), "0 grasps"),
    ],
)
def test_extract_bad_shapes(image_shape, grasps_shape, match):
    with pytest.raises(ValueError, match=match):
        extract_patches(np.zeros(image_shape, np.float32), np.zeros(grasps_shape, np.float32))


@pytest.mark.parametrize(
    "kwargs, match",
    [({"size": 0}, "size"), ({"scale": 0.0}, "scale"), ({"fill": 2.0}, "fill"),
     ({"depth_percentiles": (60.0, 40.0)}, "depth_percentiles"), ({"pixel_size": -1.0}, "pixel_size")],
)
def test_bad_config(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PatchConfig(**kwargs)


# ---------------------------------------------------------------- image7 and normals


def test_image7_channels_on_cornell(cornell_root):
    rgb, depth = _cornell(cornell_root)
    image7 = np.asarray(make_image7(rgb, depth))
    assert image7.shape == (480, 640, 7) and image7.dtype == np.float32
    assert image7.min() >= -1.0 and image7.max() <= 1.0
    np.testing.assert_allclose(image7[..., :3], rgb / 127.5 - 1, atol=1e-6)
    lo, mid, hi = np.percentile(depth, [2, 50, 98])
    expected = np.clip((depth - mid) / ((hi - lo) / 2), -1, 1)
    np.testing.assert_allclose(image7[..., 3], expected, atol=1e-5)
    assert abs(np.median(image7[..., 3])) < 1e-5  # the median depth is the channel's 0
    np.testing.assert_allclose(np.linalg.norm(image7[..., 4:], axis=-1), 1.0, atol=1e-5)
    assert (image7[..., 6] > 0).all()


def test_depth_channel_robust_to_outliers():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    depth = rng.uniform(1.0, 1.5, (60, 80)).astype(np.float32)
    spiked = depth.copy()
    spiked[:3, :5] = 0.03  # 15 pixels (0.3%): like Cornell's inpainting leftovers
    spiked[-1, :5] = 50.0
    clean_channel = np.asarray(make_image7(rgb, depth))[..., 3]
    spiked_channel = np.asarray(make_image7(rgb, spiked))[..., 3]
    keep = spiked == depth
    assert np.abs(spiked_channel - clean_channel)[keep].max() < 0.02
    assert (spiked_channel[:3, :5] == -1).all() and (spiked_channel[-1, :5] == 1).all()


def test_constant_depth_maps_to_zero():
    image7 = np.asarray(make_image7(np.zeros((20, 30, 3), np.uint8), np.full((20, 30), 0.7, np.float32)))
    np.testing.assert_array_equal(image7[..., 3], 0.0)
    np.testing.assert_allclose(image7[..., 4:], np.broadcast_to([0.0, 0.0, 1.0], (20, 30, 3)), atol=1e-7)


def test_normals_of_a_plane():
    y, x = np.mgrid[0:40, 0:50].astype(np.float32)
    a, b, p = 0.002, -0.001, 0.0025  # depth slopes per pixel; pixel size in depth units
    normals = np.asarray(surface_normals(1.0 + a * x + b * y, p))
    expected = np.array([-a / p, -b / p, 1.0]) / np.linalg.norm([-a / p, -b / p, 1.0])
    np.testing.assert_allclose(normals, np.broadcast_to(expected, normals.shape), atol=1e-3)
    # A step of one pixel_size between neighbours is a 45-degree slope.
    steep = np.asarray(surface_normals(p * x, p))
    np.testing.assert_allclose(steep[5, 5], [-np.sqrt(0.5), 0.0, np.sqrt(0.5)], atol=1e-3)


def test_normals_bad_shape():
    with pytest.raises(ValueError, match=r"shape \(1, 5\)"):
        surface_normals(np.zeros((1, 5), np.float32), 0.002)


def test_nan_depth_raises_with_count_and_location():
    depth = np.ones((30, 40), np.float32)
    depth[7, 11] = np.nan
    depth[20, 3] = -np.inf
    with pytest.raises(ValueError, match=r"2 NaN or -inf pixels, first at \(row 7, col 11\), \(row 20, col 3\)"):
        make_image7(np.zeros((30, 40, 3), np.uint8), depth)


def test_inf_depth_is_farthest_finite():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 0.9, (30, 40)).astype(np.float32)
    missed = depth.copy()
    missed[:4, :6] = np.inf
    filled = depth.copy()
    filled[:4, :6] = depth[~np.isinf(missed)].max()
    np.testing.assert_array_equal(np.asarray(make_image7(rgb, missed)), np.asarray(make_image7(rgb, filled)))
    with pytest.raises(ValueError, match="all 1200 depth pixels are"):
        make_image7(rgb, np.full((30, 40), np.inf, np.float32))


@pytest.mark.parametrize(
    "rgb, depth, match",
    [
        (np.zeros((20, 30, 3), np.float32), np.ones((20, 30), np.float32), "rgb is float32"),
        (np.zeros((20, 30, 4), np.uint8), np.ones((20, 30), np.float32), r"rgb is uint8 \(20, 30, 4\)"),
        (np.zeros((20, 30, 3), np.uint8), np.ones((20, 31), np.float32), r"depth is float32 \(20, 31\)"),
        (np.zeros((20, 30, 3), np.uint8), np.ones((20, 30), np.uint16), "depth is uint16"),
    ],
)
def test_image7_bad_inputs(rgb, depth, match):
    with pytest.raises(ValueError, match=match):
        make_image7(rgb, depth)
