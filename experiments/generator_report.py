"""How good are the grasp candidates on Cornell? Counts, speed, oracle recall, random-choice score.

For every scene of ``--root``:
  * candidates per scene and seconds per scene (segmentation + candidates, background model included);
  * oracle recall: does at least one candidate match a positive label (rectangle metric) when it is
    given the opening of the positive label nearest to it (by centre) and jaw size 38?
  * random choice: the fraction of candidates that match with the fixed opening
    ``CandidateConfig.default_opening``: the expected score of picking one at random (the paper's
    0-label value is 29% on the full Cornell set).
The generator without the MOG2 background cue and the uniform-in-mask sampler are measured the
same way, as baselines.
Writes experiments/results/generator_report.json and generator_candidates.png.

    python -m experiments.generator_report [--root ../shared/data/cornell] [--out experiments/results]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings
from pathlib import Path

import lgps_jax  # noqa: F401  (sets XLA_FLAGS before jax is imported)
import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.collections import LineCollection
import numpy as np

from lgps_jax.candidates import (
    CandidateConfig,
    EdgeSkeletonGenerator,
    NoObjectError,
    UniformMaskSampler,
    cornell_background_dir,
)
from lgps_jax.data import load_cornell
from lgps_jax.geometry import DEFAULT_HEIGHT, grasp_to_rect, with_size
from lgps_jax.metrics import rectangle_match

from experiments._common import bad_input_exits, machine_info, output_folder

REPO = Path(__file__).resolve().parents[1]
# Candidates are padded to a multiple of this and labels to MAX_LABELS, so the metric compiles once.
PAD = 512
MAX_LABELS = 32


@jax.jit
def _matches(grasps, labels, label_mask):
    """``(P, 5)``, ``(L, 5)``, ``(L,)`` -> ``(P,)`` bool."""
    return rectangle_match(grasps, labels, label_mask)


def match_candidates(grasps: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Rectangle metric of each grasp ``(N, 5)`` against the labels ``(K, 5)`` -> ``(N,)`` bool."""
    n, k = len(grasps), len(labels)
    if k > MAX_LABELS:
        raise ValueError(f"{k} labels in one scene, expected <= MAX_LABELS={MAX_LABELS}")
    padded = np.zeros((-(-n // PAD) * PAD, 5), np.float32)
    padded[:n] = grasps
    padded_labels = np.zeros((MAX_LABELS, 5), np.float32)
    padded_labels[:k] = labels
    return np.asarray(_matches(padded, padded_labels, np.arange(MAX_LABELS) < k))[:n]


def nearest_label_width(poses: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Opening of the label nearest (by centre) to each pose: ``(N, 3)``, ``(K, 5)`` -> ``(N,)``."""
    d2 = np.sum((poses[:, None, :2] - labels[None, :, :2]) ** 2, axis=-1)
    return labels[np.argmin(d2, axis=1), 3]


def evaluate(generator, scenes, config: CandidateConfig) -> tuple[dict, list]:
    """Runs ``generator`` on every scene; returns the summary and the per-scene records."""
    records = []
    for scene in scenes:
        labels = scene.positives
        start = time.perf_counter()
        try:
            poses = generator(scene.rgb, scene.depth, 0)
        except NoObjectError as error:
            records.append({"scene": scene.scene_id, "error": str(error), "n": 0, "oracle": False, "random": 0.0})
            continue
        seconds = time.perf_counter() - start
        oracle = match_candidates(with_size(poses, nearest_label_width(poses, labels)), labels)
        fixed = match_candidates(with_size(poses, config.default_opening), labels)
        records.append(
            {
                "scene": scene.scene_id,
                "n": len(poses),
                "seconds": seconds,
                "oracle": bool(oracle.any()),
                "oracle_fraction": float(oracle.mean()),
                "random": float(fixed.mean()),
            }
        )
    counts = np.array([r["n"] for r in records])
    seconds = np.array([r["seconds"] for r in records if "seconds" in r])
    summary = {
        "scenes": len(records),
        "no_object": sum("error" in r for r in records),
        "candidates_mean": float(counts.mean()),
        "candidates_min": int(counts.min()),
        "candidates_max": int(counts.max()),
        "candidates_total": int(counts.sum()),
        "seconds_per_scene_mean": float(seconds.mean()),
        "seconds_per_scene_max": float(seconds.max()),
        "oracle_recall": float(np.mean([r["oracle"] for r in records])),
        "random_choice": float(np.mean([r["random"] for r in records])),
        "oracle_candidate_fraction": float(np.mean([r.get("oracle_fraction", 0.0) for r in records])),
    }
    return summary, records


def plot(scenes, generator, config: CandidateConfig, path: Path, count: int = 6) -> None:
    """A few scenes, cropped around the object, with their candidates (jaw axes) and positive labels."""
    picks = [scenes[i] for i in np.linspace(0, len(scenes) - 1, count).astype(int)]
    fig, axes = plt.subplots(2, count // 2, figsize=(4 * (count // 2), 8))
    for ax, scene in zip(axes.ravel(), picks):
        poses = generator(scene.rgb, scene.depth, 0)
        ax.imshow(scene.rgb)
        for rect in scene.positive_rects:
            ax.add_patch(plt.Polygon(rect, fill=False, color="lime", lw=1.2))
        # Each candidate as its closing segment at the default opening: the jaws sit at its ends.
        rects = grasp_to_rect(with_size(poses, config.default_opening, DEFAULT_HEIGHT))
        jaws = np.stack([(rects[:, 0] + rects[:, 3]) / 2, (rects[:, 1] + rects[:, 2]) / 2], axis=1)
        ax.add_collection(LineCollection(jaws, colors="red", linewidths=0.4, alpha=0.6))
        ax.plot(poses[:, 0], poses[:, 1], ".", color="yellow", ms=1.5)
        cx, cy = poses[:, 0].mean(), poses[:, 1].mean()
        ax.set_xlim(cx - 90, cx + 90)
        ax.set_ylim(cy + 90, cy - 90)
        ax.set_title(f"{scene.scene_id}: {len(poses)} candidates")
        ax.axis("off")
    fig.suptitle(
        "yellow: candidate centres; red: closing axis at the default opening; green: positive labels"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=REPO.parent / "shared" / "data" / "cornell")
    parser.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    parser.add_argument("--limit", type=int, default=None, help="only the first LIMIT scenes (quick look)")
    args = parser.parse_args()
    output_folder(args.out)

    with warnings.catch_warnings():
        # The two known NaN rectangles of Cornell's 01 folder; the loader skips them.
        warnings.simplefilter("ignore")
        scenes = load_cornell(args.root)[: args.limit]
    background = cornell_background_dir(args.root)
    config = CandidateConfig(background_dir=None if background is None else str(background))
    openings = np.concatenate([scene.positives[:, 3] for scene in scenes])
    results = {
        "machine": machine_info(),
        "root": str(args.root),
        "config": dataclasses.asdict(config),
        # What CandidateConfig.default_opening stands for.
        "median_positive_opening": float(np.median(openings)),
    }
    print(f"median positive opening: {results['median_positive_opening']:.1f} px (default_opening={config.default_opening})")
    generators = [
        ("edge_skeleton", EdgeSkeletonGenerator(config)),
        # The same without the MOG2 cue: what the background images buy.
        ("edge_skeleton_no_background", EdgeSkeletonGenerator(dataclasses.replace(config, background_dir=None))),
        ("uniform_mask", UniformMaskSampler(config)),
    ]
    for name, generator in generators:
        summary, records = evaluate(generator, scenes, config)
        results[name] = {"summary": summary, "scenes": records}
        print(f"{name}: " + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in summary.items()))
    json_path = args.out / "generator_report.json"
    json_path.write_text(json.dumps(results, indent=1))
    png_path = args.out / "generator_candidates.png"
    plot(scenes, EdgeSkeletonGenerator(config), config, png_path)
    print(f"machine: {results['machine']['platform']}, {results['machine']['devices']}")
    print(f"wrote {json_path} and {png_path}")


if __name__ == "__main__":
    with bad_input_exits():
        main()
