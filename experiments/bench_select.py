"""Per-scene speed of LGPS's selection, stage by stage, against the reference pipeline's.

Fleytoux et al. report, per scene, under 2 s to extract and encode the candidates' patches and
0.06 s to query the GP. This script times the same two stages of ``lgps_jax.select`` on Cornell
scenes, with the committed VAE and a model fitted on ``--labels`` labels of other scenes:

* ``generate``: the candidate generator (OpenCV, host; not in the reference's two figures).
* ``image7``: ``make_image7`` (RGB, depth, normals in [-1, 1]).
* ``extract_encode``: patches of every candidate + their latent codes (``Encoder``: jit + vmap).
* ``query``: GP scores -> best candidate -> opening -> height (``select.choose_from_codes``, jit).
* ``select_arrays``: the last three as ``select`` runs them, one compiled call.

Baselines in the same process, on the same scenes and candidates:

* ``extract_encode_cv2_loop``: the reference's way of cutting patches (per candidate, rotate the
  whole 7-channel image with ``cv2.warpAffine`` and crop; ``experiments.bench_patches``), then the
  same jitted encoder on the host-made patches.
* ``query_eager``: the same query function with ``jax.disable_jit()``, op by op.

Candidates are the sweep's (``experiments/cache/cornell_candidates.npz``), padded as ``select``
pads them (``select.padded_candidates``: powers of two, at least 64; the cv2 baseline encodes them
unpadded). Every stage is timed once per scene after one warm-up pass over all scenes (which
compiles every shape; its time is reported as ``first_pass_s``), with ``block_until_ready``.
Writes ``experiments/results/bench_select_<cpu|gpu>.json`` and ``.png``.

    python -m experiments.bench_select [--root CORNELL | --pack PACK] [--scenes 20] [--labels 80]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (sets XLA_FLAGS before jax starts)

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

from experiments._common import (REPO, bad_input_exits, load_scenes, machine_info, output_folder, scene_candidates,
                                 scene_seed)
from experiments.bench_patches import cv2_loop_full
from lgps_jax.candidates import CandidateConfig, cornell_background_dir, generate
from lgps_jax.data import draw_labels, label_pool
from lgps_jax.patches import make_image7
from lgps_jax.select import choose_from_codes, fit_model, load_encoder, padded_candidates, select_arrays
from lgps_jax.vae import encode

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Fleytoux et al., per scene.
REFERENCE_S = {"extract_encode": 2.0, "query": 0.06}
STAGES = ("generate", "image7", "extract_encode", "query", "select_arrays", "extract_encode_cv2_loop", "query_eager")


def _timed(fn):
    t = time.perf_counter()
    out = jax.block_until_ready(fn())
    return out, time.perf_counter() - t


def _fit(encoder, scenes, candidates, pool_scenes: np.ndarray, n_labels: int, seed: int):
    """LGPS fitted on ``n_labels`` labels drawn from ``pool_scenes`` (the sweep's protocol), its
    implicit negatives drawn from the scenes' cached ``candidates``."""
    pool = label_pool(scenes, pool_scenes)
    pick = draw_labels(len(pool.grasps), min(n_labels, len(pool.grasps)), seed)
    per_scene = [pick[pool.scene_index[pick] == i] for i in pool_scenes]  # fit_model skips the empty ones
    return fit_model(encoder, [scenes[i] for i in pool_scenes], [pool.grasps[p] for p in per_scene],
                     [pool.is_positive[p] for p in per_scene], seed=seed,
                     candidates=[candidates[i] for i in pool_scenes])


def time_scene(model, scene, candidates: np.ndarray, config: CandidateConfig, seed: int) -> dict:
    """Seconds of every stage on one scene (``STAGES``)."""
    n = len(candidates)
    padded, valid = padded_candidates(candidates)
    key = jax.random.key(seed)
    depth = jnp.asarray(scene.depth, jnp.float32)
    encoder = model.encoder
    t = {}
    _, t["generate"] = _timed(lambda: generate(scene.rgb, scene.depth, config, seed=seed))
    image7, t["image7"] = _timed(lambda: make_image7(scene.rgb, scene.depth, encoder.patch_config))
    codes, t["extract_encode"] = _timed(lambda: encoder(image7, padded))
    chosen, t["query"] = _timed(lambda: choose_from_codes(model, codes, depth, padded, valid, key))
    together, t["select_arrays"] = _timed(lambda: select_arrays(model, image7, depth, padded, valid, key))
    # The reference crops at integer centres at least half a patch inside the image.
    half = encoder.patch_config.size // 2
    h, w = scene.depth.shape
    centres = np.stack([np.clip(np.round(candidates[:, 0]), half, w - half),
                        np.clip(np.round(candidates[:, 1]), half, h - half), candidates[:, 2]], axis=1)

    def reference_way():
        patches = cv2_loop_full(np.asarray(image7), centres, encoder.patch_config)
        return encode(encoder.params, jnp.asarray(patches), encoder.vae_config)  # unpadded: no wasted patches

    _, t["extract_encode_cv2_loop"] = _timed(reference_way)
    with jax.disable_jit():
        eager, t["query_eager"] = _timed(lambda: choose_from_codes(model, codes, depth, padded, valid, key))
    t["same_choice"] = int(chosen[2]) == int(together[2]) == int(eager[2])
    t["n_candidates"] = n
    return t


def summarise(per_scene: list[dict]) -> dict:
    """Median / mean / max seconds of every stage over the scenes, and the speed ratios."""
    stats = {}
    for stage in STAGES:
        v = np.array([s[stage] for s in per_scene])
        stats[stage] = {"median_s": float(np.median(v)), "mean_s": float(v.mean()), "max_s": float(v.max())}
    med = {k: v["median_s"] for k, v in stats.items()}
    ratios = {
        "reference_extract_encode_over_ours": REFERENCE_S["extract_encode"] / med["extract_encode"],
        "reference_query_over_ours": REFERENCE_S["query"] / med["query"],
        "cv2_loop_over_ours_extract_encode": med["extract_encode_cv2_loop"] / med["extract_encode"],
        "eager_over_jit_query": med["query_eager"] / med["query"],
    }
    return {"stages": stats, "ratios": ratios}


def plot(summary: dict, path: Path, title: str) -> None:
    """Median seconds per stage (log scale), the reference's two figures marked."""
    names = list(STAGES)
    med = [summary["stages"][k]["median_s"] for k in names]
    fig, ax = plt.subplots(figsize=(8, 4))
    bars = ax.barh(names, med, color=["0.6", "0.6", "C0", "C0", "C2", "C3", "C3"])
    for bar, v in zip(bars, med):
        # Long bars carry their value inside, clear of the reference marks next to their ends.
        inside = v > 0.1
        ax.text(v / 1.08 if inside else v * 1.08, bar.get_y() + bar.get_height() / 2, f"{v * 1e3:.1f} ms",
                va="center", ha="right" if inside else "left", fontsize=8, color="white" if inside else "black")
    for stage, ref in REFERENCE_S.items():
        y = names.index(stage)
        ax.plot([ref, ref], [y - 0.45, y + 0.45], color="k", lw=2)
        ax.text(ref * 1.08, y - 0.28, f"reference {ref:g} s", fontsize=7)
    ax.set_xscale("log")
    ax.set_xlim(right=4 * max(*med, *REFERENCE_S.values()))  # room for the reference labels
    ax.set_xlabel("seconds per scene (median)")
    ax.invert_yaxis()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, default=None, help="Cornell folder (default: ../shared/data/cornell)")
    ap.add_argument("--pack", type=Path, default=None, help="a scene pack instead (the GPU machine's .carry/cornell01.npz)")
    ap.add_argument("--scenes", type=int, default=20, help="timed scenes, every k-th of the set")
    ap.add_argument("--labels", type=int, default=80, help="labels the model is fitted on (from the other scenes)")
    ap.add_argument("--vae", type=Path, default=None, help="VAE checkpoint (default: the committed Cornell one)")
    ap.add_argument("--cache", type=Path, default=REPO / "experiments" / "cache" / "cornell_candidates.npz")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    args = ap.parse_args(argv)
    output_folder(args.out)

    scenes = load_scenes(args.root, args.pack)
    candidates = scene_candidates(scenes, args.cache, args.root)
    step = max(1, len(scenes) // args.scenes)
    timed = [i for i in range(0, len(scenes), step) if len(candidates[i])][: args.scenes]
    pool = np.setdiff1d(np.arange(len(scenes)), timed)
    encoder = load_encoder(args.vae) if args.vae else load_encoder()
    t0 = time.perf_counter()
    model = _fit(encoder, scenes, candidates, pool, args.labels, args.seed)
    fit_s = time.perf_counter() - t0
    # The empty-table images for the MOG2 cue sit in backgrounds/ beside the scenes: in the Cornell
    # folder, or beside a pack (experiments.pack_device copies them there). Without them the
    # generator runs without that cue, and the JSON says so.
    bg = cornell_background_dir(args.pack.parent if args.pack else args.root or REPO.parent / "shared" / "data" / "cornell")
    config = CandidateConfig(background_dir=str(bg) if bg else None)

    t0 = time.perf_counter()
    for i in timed:  # compiles every padded shape
        time_scene(model, scenes[i], candidates[i], config, scene_seed(scenes[i].scene_id))
    first_pass_s = time.perf_counter() - t0
    per_scene = []
    for i in timed:
        row = time_scene(model, scenes[i], candidates[i], config, scene_seed(scenes[i].scene_id))
        per_scene.append({"scene": scenes[i].scene_id, **row})
        print(f"{scenes[i].scene_id}: {row['n_candidates']} candidates, extract+encode "
              f"{row['extract_encode'] * 1e3:.1f} ms, query {row['query'] * 1e3:.2f} ms")

    summary = summarise(per_scene)
    backend = jax.default_backend()
    result = {
        **summary,
        "reference_s": REFERENCE_S,
        "per_scene": per_scene,
        "n_scenes": len(timed),
        "n_labels": args.labels,
        "fit_s": fit_s,
        "generator_background_model": bg is not None,
        "first_pass_s": first_pass_s,
        "machine": machine_info(),
    }
    path = args.out / f"bench_select_{'cpu' if backend == 'cpu' else 'gpu'}.json"
    path.write_text(json.dumps(result, indent=1))
    devices = ", ".join(result["machine"]["devices"])
    plot(summary, path.with_suffix(".png"),
         f"LGPS per scene, {len(timed)} Cornell scenes, {args.labels} labels ({backend}: {devices})")
    med, r = {k: v["median_s"] for k, v in summary["stages"].items()}, summary["ratios"]
    print(f"\nper scene, median over {len(timed)} scenes ({backend}: {devices}):")
    for stage in STAGES:
        print(f"  {stage:24s} {med[stage] * 1e3:9.2f} ms")
    print(f"  extract+encode: {r['reference_extract_encode_over_ours']:.1f}x under the reference's 2 s, "
          f"{r['cv2_loop_over_ours_extract_encode']:.1f}x faster than the cv2 loop here")
    print(f"  query: {r['reference_query_over_ours']:.1f}x under the reference's 0.06 s, "
          f"{r['eager_over_jit_query']:.1f}x faster than op by op here")
    print(f"wrote {path} and {path.with_suffix('.png')}")
    return result


if __name__ == "__main__":
    with bad_input_exits():
        main()
