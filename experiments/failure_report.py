"""Why do the sweep's wrong choices miss? Opening versus placement, from the scored predictions.

For every wrong prediction of a predictions file (``cornell_predictions.jsonl`` or the every-budget
``cornell_full_predictions.jsonl.gz``), against the raw Cornell positives of its scene:
  * opening-fixable: would the metric accept it with the opening of one of the scene's positives
    (that positive's own width, compared with that positive alone)? These misses are the opening
    regressor's; the others are placement or angle, the selector's;
  * the distance (px) from its centre to the nearest positive's and the angle (degrees) to that one;
and for every cell, how the score moves with the opening alone: the % right if every prediction's
opening were scaled by 0.8 ... 1.2 (the metric's sensitivity, measured on the test scenes, so a
diagnostic and not a way to choose the opening).
Writes ``experiments/results/failure_report.json``.

    python -m experiments.failure_report [--predictions experiments/results/cornell_predictions.jsonl]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np

from experiments._common import REPO, load_scenes, read_prediction_rows
from lgps_jax.metrics import angle_difference, rectangle_match
from lgps_jax.sweep import pad_rows


def opening_fixable(pred: np.ndarray, positives: np.ndarray) -> bool:
    """Whether grasp ``pred (5,)`` matches one of ``positives (K, 5)`` once given that positive's opening."""
    trial = np.repeat(pred[None].astype(np.float32), len(positives), 0)
    trial[:, 3] = positives[:, 3]
    # Each trial against its own positive only (not against the others, whose openings differ).
    return bool(jax.vmap(lambda t, p: rectangle_match(t, p[None]))(trial, positives.astype(np.float32)).any())


OPENING_SCALES = (0.8, 0.9, 1.0, 1.1, 1.2)


def accuracy_by_opening_scale(preds: np.ndarray, positives: list[np.ndarray], scales=OPENING_SCALES) -> np.ndarray:
    """% of ``preds (N, 5)`` that match their own scene's ``positives[i] (K_i, 5)`` with every opening
    scaled by each of ``scales (S,)``: ``(S,)``."""
    labels, mask = pad_rows(positives, 5, np.float32)
    trials = np.repeat(np.asarray(preds, np.float32)[:, None], len(scales), 1)  # (N, S, 5)
    trials[..., 3] *= np.asarray(scales, np.float32)
    hits = jax.vmap(rectangle_match)(jnp.asarray(trials), jnp.asarray(labels), jnp.asarray(mask))  # (N, S)
    return 100.0 * np.asarray(hits).mean(0)


def miss_geometry(pred: np.ndarray, positives: np.ndarray) -> tuple[float, float]:
    """Distance (px) from ``pred (5,)``'s centre to the nearest positive's, and the angle (degrees) to it."""
    d = np.hypot(positives[:, 0] - pred[0], positives[:, 1] - pred[1])
    i = int(np.argmin(d))
    return float(d[i]), float(np.degrees(angle_difference(pred[2], positives[i, 2])))


def report(rows: list[dict], positives: dict[str, np.ndarray]) -> dict:
    """``{method: {budget: {"n", "wrong", "opening_fixable", "distance_px_median", "angle_deg_median",
    "accuracy_by_opening_scale": {scale: %}}}}``."""
    cells = defaultdict(list)
    for r in rows:
        cells[(r["method"], r["budget"])].append(r)
    out: dict = defaultdict(dict)
    for (method, budget), rr in cells.items():
        wrong = [r for r in rr if not r["correct"]]
        fixable, dist, ang = 0, [], []
        for r in wrong:
            pred = np.array([r["x"], r["y"], r["theta"], r["width"], r["height"]], np.float32)
            pos = positives[r["scene"]].astype(np.float32)
            fixable += opening_fixable(pred, pos)
            d, a = miss_geometry(pred, pos)
            dist.append(d), ang.append(a)
        preds = np.array([[r["x"], r["y"], r["theta"], r["width"], r["height"]] for r in rr], np.float32)
        by_scale = accuracy_by_opening_scale(preds, [positives[r["scene"]] for r in rr])
        out[method][budget] = {
            "n": len(rr), "wrong": len(wrong), "opening_fixable": fixable,
            "distance_px_median": float(np.median(dist)) if dist else None,
            "angle_deg_median": float(np.median(ang)) if ang else None,
            "accuracy_by_opening_scale": {str(s): float(a) for s, a in zip(OPENING_SCALES, by_scale)},
        }
    return dict(out)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--predictions", type=Path, default=REPO / "experiments" / "results" / "cornell_predictions.jsonl")
    ap.add_argument("--root", default=str(REPO.parent / "shared" / "data" / "cornell"))
    ap.add_argument("--methods", default="LGPS")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results" / "failure_report.json")
    args = ap.parse_args(argv)
    methods = set(args.methods.split(","))
    rows = [r for r in read_prediction_rows(args.predictions) if r["method"] in methods]
    positives = {s.scene_id: s.positives for s in load_scenes(args.root)}
    result = report(rows, positives)
    for method, budgets in result.items():
        for budget, c in budgets.items():
            print(f"{method:6s} {budget:>4s}: {c['wrong']:3d} wrong of {c['n']}, {c['opening_fixable']} fixed by a "
                  f"positive's opening; nearest positive {c['distance_px_median'] or 0:.1f} px, {c['angle_deg_median'] or 0:.1f} deg "
                  f"(median); openings x{'/'.join(map(str, OPENING_SCALES))}: "
                  + " / ".join(f"{a:.1f}" for a in c["accuracy_by_opening_scale"].values()) + " %")
    args.out.write_text(json.dumps({"predictions": str(args.predictions.relative_to(REPO) if args.predictions.is_relative_to(REPO)
                                                       else args.predictions), "cells": result}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
