"""How far a GPU's default float32 arithmetic moves the committed encoder's codes.

GPUs multiply and convolve float32 in TF32 (a 10-bit mantissa) unless asked otherwise. The GP asks
for full float32 (``lgps_jax.gp``); the encoder runs at the backend's default, which is what
``experiments.bench_select`` times on the GPU. This script encodes every candidate of ``--scenes``
Cornell scenes (every 13th scene, the sweep's candidates) twice in one process, at the default and
under ``jax.default_matmul_precision("highest")``, and compares the two: the largest and RMS
difference of a code value, and the largest distance between a candidate's two codes, beside the
codes' own scale (the mean pairwise distance, the GP's starting lengthscale). ``--save-codes`` keeps
the default's codes, so that another machine's run compares against them too (``--reference``).

    python -m experiments.encoder_precision [--root CORNELL | --pack PACK] [--scenes 8]
        [--save-codes CODES.npz] [--reference CODES.npz] [--out DIR]

Prints the figures and writes ``DIR/encoder_precision_<cpu|gpu>.json``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (sets XLA_FLAGS before jax starts)

import jax
import jax.numpy as jnp
import numpy as np

from experiments._common import (DEFAULT_CORNELL, REPO, bad_input_exits, load_scenes, machine_info, output_folder,
                                 scene_candidates)
from lgps_jax.data.readers import read_npz
from lgps_jax.gp import mean_pair_distance
from lgps_jax.select import DEFAULT_VAE, encode_scene_grasps, load_encoder

PRECISIONS = ("default", "highest")


def codes_at(encoder, scenes, candidates, precision: str) -> tuple[np.ndarray, float]:
    """Every candidate's code ``(sum C_i, D)`` at ``precision``, and the seconds of a second, compiled pass."""
    scope = contextlib.nullcontext() if precision == "default" else jax.default_matmul_precision(precision)
    with scope:
        codes = np.concatenate(encode_scene_grasps(encoder, scenes, candidates))  # compiles
        t = time.perf_counter()
        encode_scene_grasps(encoder, scenes, candidates)
        return codes, time.perf_counter() - t


def difference(codes: np.ndarray, reference: np.ndarray) -> dict:
    """How far ``codes (N, D)`` lie from ``reference (N, D)``."""
    if codes.shape != reference.shape:
        raise ValueError(f"codes are {codes.shape} and the reference {reference.shape}; expected the same scenes")
    d = codes - reference
    rows = np.sqrt((d**2).sum(-1))
    return {"max_abs": float(np.abs(d).max()), "rms": float(np.sqrt((d**2).mean())),
            "max_row_distance": float(rows.max()), "median_row_distance": float(np.median(rows))}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(DEFAULT_CORNELL))
    ap.add_argument("--pack", default=None)
    ap.add_argument("--cache", default=str(REPO / "experiments" / "cache" / "cornell_candidates.npz"))
    ap.add_argument("--vae", default=str(DEFAULT_VAE))
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--save-codes", type=Path, default=None)
    ap.add_argument("--reference", type=Path, default=None, help="codes saved by another run's --save-codes")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    args = ap.parse_args(argv)
    output_folder(args.out)

    scenes = load_scenes(args.root, args.pack)
    candidates = scene_candidates(scenes, args.cache, args.root)
    pick = list(range(0, len(scenes), 13))[: args.scenes]
    scenes, candidates = [scenes[i] for i in pick], [candidates[i] for i in pick]
    encoder = load_encoder(args.vae)
    codes, seconds = zip(*(codes_at(encoder, scenes, candidates, p) for p in PRECISIONS))
    codes, seconds = dict(zip(PRECISIONS, codes)), dict(zip(PRECISIONS, seconds))
    result = {
        "scenes": [s.scene_id for s in scenes], "codes": int(len(codes["default"])),
        # The distance the GP's starting lengthscale is a multiple of (lgps_jax.gp.heuristic_kernel).
        "mean_pairwise_distance": float(mean_pair_distance(jnp.asarray(codes["highest"]),
                                                           jnp.ones(len(codes["highest"]), bool))),
        "default_vs_highest": difference(codes["default"], codes["highest"]),
        "seconds": seconds,
    }
    if args.reference is not None:
        stored = read_npz(args.reference, "reference codes", "expected an .npz written by --save-codes",
                          names=("codes", "backend"))
        reference = stored["codes"]
        result["reference"] = {"file": str(args.reference), "backend": str(stored["backend"])}
        result.update({f"{p}_vs_reference": difference(codes[p], reference) for p in PRECISIONS})
    if args.save_codes is not None:
        np.savez_compressed(args.save_codes, codes=codes["default"], backend=jax.default_backend())
    result["_meta"] = {"machine": machine_info(), "vae": str(args.vae)}
    path = args.out / f"encoder_precision_{'cpu' if jax.default_backend() == 'cpu' else 'gpu'}.json"
    path.write_text(json.dumps(result, indent=1))
    print(json.dumps({k: v for k, v in result.items() if k != "_meta"}))
    return result


if __name__ == "__main__":
    with bad_input_exits():
        main()
