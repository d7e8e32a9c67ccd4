"""Patch extraction speed: jit + vmap against per-candidate cv2.warpAffine loops, in one process.

Methods, all on the same 7-channel Cornell image and the same candidates:

* ``jax_map_coordinates``: ``lgps_jax.patches.extract_patches``, the library's
  (``jax.scipy.ndimage.map_coordinates(order=1)``, one channel at a time, vmapped over candidates).
* ``jax_gather``: the same geometry through a hand gather of the 4 neighbours fetching all channels of a
  pixel at once, kept here only to check the choice (same jit + vmap).
* ``cv2_loop_full``: the reference pipeline's way: per candidate, rotate the whole 7-channel image about
  the grasp centre with ``cv2.warpAffine`` (4 + 3 channels: OpenCV takes at most 4 per call) and crop.
* ``cv2_loop_dsize``: a smarter loop: per candidate, ask ``warpAffine`` for only the P x P output.

Candidates (``--candidates``): ``random`` (default): seeded random integer centres in the central half of
the image and random angles; ``generate``: ``lgps_jax.candidates.generate`` on the scene, repeated up to
``--n``. Both have integer centres, so all four methods sample the same grid (the reference crops at
integer pixels). Timings are the median of
``--repeats`` interleaved runs after a warm-up, with ``block_until_ready``; the jax inputs are already on
the device. Writes ``experiments/results/bench_patches_<cpu|gpu>.json`` and ``.png`` and prints them.

    python -m experiments.bench_patches [--root PATH_TO_CORNELL] [--n 500] [--repeats 7] [--candidates generate]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (sets XLA_FLAGS before jax starts)

import cv2
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import tifffile

from lgps_jax.patches import PatchConfig, extract_patches, make_image7

from experiments._common import bad_input_exits, machine_info, output_folder

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def read_scene(root: Path, scene_id: str):
    """RGB ``(H, W, 3)`` uint8 and depth ``(H, W)`` float32 of one Cornell scene."""
    rgb_path = root / "01" / f"{scene_id}r.png"
    bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"cannot read {rgb_path}; pass --root pointing at the Cornell folder (holding 01/)")
    depth = tifffile.imread(root / "01" / f"{scene_id}d.tiff").astype(np.float32)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def random_poses(shape, n: int, seed: int) -> np.ndarray:
    """``(n, 3)`` float32 [x, y, theta]: integer centres in the central half of an ``(H, W)`` image."""
    rng = np.random.default_rng(seed)
    height, width = shape
    x = rng.integers(width // 4, 3 * width // 4, n)
    y = rng.integers(height // 4, 3 * height // 4, n)
    theta = rng.uniform(-np.pi / 2, np.pi / 2, n)
    return np.stack([x, y, theta], axis=1).astype(np.float32)


def make_gather(config: PatchConfig):
    """``(image (H, W, C), poses (N, 3)) -> (N, P, P, C)`` through a hand gather of the 4 neighbours."""
    offsets = (jnp.arange(config.size, dtype=jnp.float32) - config.size / 2) * config.scale
    u, v = offsets[None, :], offsets[:, None]

    def one(image, pose):
        height, width, channels = image.shape
        c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
        x = pose[0] + u * c + v * s
        y = pose[1] - u * s + v * c
        x0, y0 = jnp.floor(x), jnp.floor(y)
        fx, fy = x - x0, y - y0
        x0, y0 = x0.astype(jnp.int32), y0.astype(jnp.int32)
        flat = image.reshape(height * width, channels)
        out, seen = 0.0, False
        for dy, wy in ((0, 1 - fy), (1, fy)):
            for dx, wx in ((0, 1 - fx), (1, fx)):
                xi, yi = x0 + dx, y0 + dy
                inside = (xi >= 0) & (xi < width) & (yi >= 0) & (yi < height)
                index = jnp.clip(yi, 0, height - 1) * width + jnp.clip(xi, 0, width - 1)
                out = out + (wy * wx)[..., None] * jnp.where(inside[..., None], flat[index], config.fill)
                seen = seen | inside
        return jnp.where(seen[..., None], out, config.fill)

    return jax.jit(jax.vmap(one, in_axes=(None, 0)))


def _matrix(x, y, theta):
    # Rotating the image by -theta about (x, y) brings the closing axis (cos t, -sin t) to +x.
    return cv2.getRotationMatrix2D((float(x), float(y)), -float(np.degrees(theta)), 1.0)


def cv2_loop_full(image: np.ndarray, poses: np.ndarray, config: PatchConfig) -> np.ndarray:
    """The reference pipeline: rotate the whole image per candidate, then crop ``(N, P, P, 7)``."""
    height, width, _ = image.shape
    half = config.size // 2
    parts = [np.ascontiguousarray(image[..., :4]), np.ascontiguousarray(image[..., 4:])]
    out = np.empty((len(poses), config.size, config.size, image.shape[-1]), np.float32)
    for k, (x, y, theta) in enumerate(poses):
        m = _matrix(x, y, theta)
        rotated = [
            cv2.warpAffine(p, m, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=config.fill)
            for p in parts
        ]
        xi, yi = int(x), int(y)
        out[k] = np.concatenate(rotated, axis=-1)[yi - half:yi + half, xi - half:xi + half]
    return out


def cv2_loop_dsize(image: np.ndarray, poses: np.ndarray, config: PatchConfig) -> np.ndarray:
    """Per candidate, ``warpAffine`` straight into a P x P output ``(N, P, P, 7)``."""
    half = config.size / 2
    parts = [np.ascontiguousarray(image[..., :4]), np.ascontiguousarray(image[..., 4:])]
    out = np.empty((len(poses), config.size, config.size, image.shape[-1]), np.float32)
    for k, (x, y, theta) in enumerate(poses):
        m = _matrix(x, y, theta)
        m[:, 2] += (half - x, half - y)  # the grasp centre lands on patch pixel (P/2, P/2)
        out[k] = np.concatenate(
            [
                cv2.warpAffine(p, m, (config.size, config.size), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=config.fill)
                for p in parts
            ],
            axis=-1,
        )
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--root", type=Path, default=REPO.parent / "shared" / "data" / "cornell")
    parser.add_argument("--scene", default="pcd0100")
    parser.add_argument("--n", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--loop-repeats", type=int, default=3, help="repeats of the (slow) cv2 loops")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--candidates", choices=("random", "generate"), default="random")
    parser.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    args = parser.parse_args()
    output_folder(args.out)

    config = PatchConfig()
    rgb, depth = read_scene(args.root, args.scene)
    if args.candidates == "generate":
        from lgps_jax.candidates import generate

        found = generate(rgb, depth, seed=args.seed)
        poses = np.resize(np.round(found[:, :2]).astype(np.float32), (args.n, 2))
        poses = np.concatenate([poses, np.resize(found[:, 2:3], (args.n, 1))], axis=1).astype(np.float32)
    else:
        poses = random_poses(depth.shape, args.n, args.seed)

    t = time.perf_counter()
    image7 = make_image7(rgb, depth, config).block_until_ready()
    image7_first_s = time.perf_counter() - t
    image7_s = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        make_image7(rgb, depth, config).block_until_ready()
        image7_s.append(time.perf_counter() - t)

    image_dev, poses_dev = jnp.asarray(image7), jnp.asarray(poses)
    image_np = np.asarray(image7)
    gather = make_gather(config)
    methods = {
        "jax_map_coordinates": lambda: extract_patches(image_dev, poses_dev, config).block_until_ready(),
        "jax_gather": lambda: gather(image_dev, poses_dev).block_until_ready(),
        "cv2_loop_full": lambda: cv2_loop_full(image_np, poses, config),
        "cv2_loop_dsize": lambda: cv2_loop_dsize(image_np, poses, config),
    }
    repeats = {"jax_gather": args.repeats, "jax_map_coordinates": args.repeats,
               "cv2_loop_full": args.loop_repeats, "cv2_loop_dsize": args.repeats}

    outputs, compile_s = {}, {}
    for name, run in methods.items():  # warm-up (and compilation for the jax ones)
        t = time.perf_counter()
        outputs[name] = np.asarray(run())
        compile_s[name] = time.perf_counter() - t
    times = {name: [] for name in methods}
    for r in range(max(repeats.values())):  # interleaved, so load changes hit every method alike
        for name, run in methods.items():
            if r < repeats[name]:
                t = time.perf_counter()
                run()
                times[name].append(time.perf_counter() - t)

    median = {name: float(np.median(v)) for name, v in times.items()}
    reference = outputs["cv2_loop_full"]
    result = {
        "machine": {**machine_info(), "opencv_threads": cv2.getNumThreads()},
        "scene": args.scene,
        "n_candidates": args.n,
        "candidates": args.candidates,
        "patch": {"size": config.size, "scale": config.scale, "channels": int(image7.shape[-1])},
        "repeats": repeats,
        "library_method": "jax_map_coordinates",
        "make_image7_s": {"first_call": image7_first_s, "median": float(np.median(image7_s))},
        "first_call_s": compile_s,
        "median_s": median,
        "all_s": times,
        "patches_per_s": {name: args.n / s for name, s in median.items()},
        "speedup_of_library_over": {name: s / median["jax_map_coordinates"] for name, s in median.items()},
        "max_abs_diff_to_cv2_loop_full": {
            name: float(np.abs(o - reference).max()) for name, o in outputs.items()
        },
    }

    stem = args.out / f"bench_patches_{'gpu' if jax.default_backend() == 'gpu' else 'cpu'}"
    stem.with_suffix(".json").write_text(json.dumps(result, indent=2))

    names = list(median)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [1.3, 1]})
    bars = ax.barh(names, [result["patches_per_s"][n] for n in names], color=["C0", "C1", "C3", "C2"])
    ax.set_xscale("log")
    ax.set_xlabel("patches / s (log)")
    ax.bar_label(bars, labels=[f"{median[n] * 1e3:.1f} ms  (library x{result['speedup_of_library_over'][n]:.2f} faster)"
                               for n in names], padding=3)
    ax.set_title(f"{args.n} patches {config.size}x{config.size}x7, {jax.default_backend()}: {jax.devices()[0]}",
                 fontsize=9)
    ax.set_xlim(right=ax.get_xlim()[1] * 20)
    sample = outputs["jax_map_coordinates"][0]
    ax2.imshow(np.concatenate([(sample[..., :3] + 1) / 2, np.repeat((sample[..., 3:4] + 1) / 2, 3, -1),
                               (sample[..., 4:7] + 1) / 2], axis=1))
    ax2.set_title(f"candidate 0 (x, y, theta = {poses[0, 0]:.0f}, {poses[0, 1]:.0f}, {poses[0, 2]:.2f}): "
                  "RGB | depth | normals", fontsize=8)
    ax2.axis("off")
    fig.tight_layout()
    fig.savefig(stem.with_suffix(".png"), dpi=110)

    print(json.dumps({k: result[k] for k in ("machine", "make_image7_s", "median_s", "patches_per_s",
                                             "speedup_of_library_over", "max_abs_diff_to_cv2_loop_full")},
                     indent=2))
    print(f"wrote {stem.with_suffix('.json')} and {stem.with_suffix('.png')}")


if __name__ == "__main__":
    with bad_input_exits():
        main()
