"""Generates the simulated preference dataset (28 objects x 3-4 views = 91 scenes) in the Cornell layout.

    python -m experiments.make_sim_dataset OUT_DIR [--n-scenes 91] [--seed 0] [--menagerie-root PATH]

Deterministic in --seed. Prints and saves experiments/results/make_sim_dataset.{json,png}
(counts, timing, machine, a contact sheet with the labels: green positives, red negatives).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (before jax)
import lgps_jax.sim  # noqa: F401  (before mujoco: sets MUJOCO_GL)

import cv2
import numpy as np
import tqdm

from lgps_jax.data import load_cornell
from lgps_jax.sim.dataset import DatasetConfig, write_dataset

from experiments._common import bad_input_exits, machine_info

RESULTS = Path(__file__).resolve().parent / "results"


def contact_sheet(scenes, path: Path, n: int = 12) -> None:
    tiles = []
    for s in scenes[:: max(1, len(scenes) // n)][:n]:
        im = np.ascontiguousarray(s.rgb[..., ::-1])
        for rects, colour in ((s.positive_rects, (0, 190, 0)), (s.negative_rects, (0, 0, 230))):
            for r in rects:
                cv2.polylines(im, [np.rint(r).astype(np.int32)], True, colour, 1)
        cv2.putText(im, s.scene_id, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 2)
        tiles.append(cv2.resize(im, (320, 240)))
    tiles += [np.zeros_like(tiles[0])] * (-len(tiles) % 4)
    cv2.imwrite(str(path), np.vstack([np.hstack(tiles[i : i + 4]) for i in range(0, len(tiles), 4)]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path)
    parser.add_argument("--n-scenes", type=int, default=91)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--menagerie-root", type=Path, default=None)
    args = parser.parse_args()
    config = DatasetConfig(n_scenes=args.n_scenes, seed=args.seed)
    start = time.perf_counter()
    ids = write_dataset(args.out, config, menagerie_root=args.menagerie_root, progress=tqdm.tqdm)
    seconds = time.perf_counter() - start
    scenes = load_cornell(args.out)
    summary = {
        "out": str(args.out),
        "scenes": len(ids),
        "objects": len({s.object_id for s in scenes}),
        "positives": int(sum(len(s.positive_rects) for s in scenes)),
        "negatives": int(sum(len(s.negative_rects) for s in scenes)),
        "seconds": round(seconds, 1),
        "seconds_per_scene": round(seconds / len(ids), 3),
        "seed": args.seed,
        "machine": machine_info(),
    }
    print(json.dumps(summary, indent=1))
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "make_sim_dataset.json").write_text(json.dumps(summary, indent=1))
    contact_sheet(scenes, RESULTS / "make_sim_dataset.png")


if __name__ == "__main__":
    with bad_input_exits():
        main()
