"""Why do the sweep's wrong choices miss? Opening versus placement, from the scored predictions.

For every wrong prediction of a predictions file (``cornell_predictions.jsonl`` or the every-budget
``cornell_full_predictions.jsonl.gz``), against the raw Cornell positives of its scene:
  * opening-fixable: would the metric accept it with the opening of one of the scene's positives
    (that positive's own width, compared with that positive alone)? These misses are the opening
    regressor's; the others are placement or angle, the selector's;
  * the distance (px) from its centre to the nearest positive's and the angle (degrees) to that one;
and for every cell, how the score moves with the opening alone: the % right if every prediction's
opening were scaled by 0.8 ... 1.2 (the metric's sensitivity, measured on the test scenes, so a
diagnostic and not a way to choose the opening); and, from ``--min-budget`` labels on, which test
objects (``objects.csv``) the wrong choices fall on.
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

from experiments._common import (DEFAULT_CORNELL, REPO, bad_input_exits, load_scenes, output_folder,
                                 read_prediction_rows)
from lgps_jax.data.cornell import objects_csv, read_object_names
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


def wrong_by_object(rows: list[dict], object_of: dict[str, int | None], names: dict[int, str],
                    min_budget: int) -> dict:
    """Wrong choices per test object over the budgets from ``min_budget`` labels on (and ``"all"``):
    ``{method: [{"object_id", "object", "choices", "wrong", "wrong_by_scene"}]}``, most wrong first
    (scenes without an object id share ``object_id`` None)."""
    out: dict = {}
    for method in sorted({r["method"] for r in rows}):
        per: dict = defaultdict(lambda: {"choices": 0, "wrong": 0, "wrong_by_scene": defaultdict(int)})
        for r in rows:
            if r["method"] != method or (r["budget"] != "all" and int(r["budget"]) < min_budget):
                continue
            o = per[object_of[r["scene"]]]
            o["choices"] += 1
            o["wrong"] += not r["correct"]
            o["wrong_by_scene"][r["scene"]] += not r["correct"]
        out[method] = sorted(({"object_id": k, "object": names.get(k, str(k)), "choices": v["choices"],
                               "wrong": v["wrong"], "wrong_by_scene": dict(sorted(v["wrong_by_scene"].items()))}
                              for k, v in per.items()), key=lambda o: (-o["wrong"], o["object_id"] is None, o["object_id"] or 0))
    return out


def object_names(root: Path) -> dict[int, str]:
    """``{object_id: object_name}`` from the ``objects.csv`` that ``lgps_jax.data.load_cornell`` reads for
    ``root`` (empty without the file)."""
    path = objects_csv(root)
    return read_object_names(path) if path.is_file() else {}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--predictions", type=Path, default=REPO / "experiments" / "results" / "cornell_predictions.jsonl")
    ap.add_argument("--root", default=str(DEFAULT_CORNELL))
    ap.add_argument("--methods", default="LGPS")
    ap.add_argument("--min-budget", type=int, default=110,
                    help="wrong choices per test object over the budgets from this many labels on (and all)")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results" / "failure_report.json")
    args = ap.parse_args(argv)
    output_folder(args.out.parent)
    methods = set(args.methods.split(","))
    every_row = read_prediction_rows(args.predictions)
    present = {r["method"] for r in every_row}
    if missing := sorted(methods - present):
        ap.error(f"--methods: {missing} not in {args.predictions}; it holds {sorted(present)}")
    rows = [r for r in every_row if r["method"] in methods]
    scenes = load_scenes(args.root)
    positives = {s.scene_id: s.positives for s in scenes}
    result = report(rows, positives)
    by_object = wrong_by_object(rows, {s.scene_id: s.object_id for s in scenes},
                                object_names(Path(args.root)), args.min_budget)
    for method, budgets in result.items():
        for budget, c in budgets.items():
            print(f"{method:6s} {budget:>4s}: {c['wrong']:3d} wrong of {c['n']}, {c['opening_fixable']} fixed by a "
                  f"positive's opening; nearest positive {c['distance_px_median'] or 0:.1f} px, {c['angle_deg_median'] or 0:.1f} deg "
                  f"(median); openings x{'/'.join(map(str, OPENING_SCALES))}: "
                  + " / ".join(f"{a:.1f}" for a in c["accuracy_by_opening_scale"].values()) + " %")
    for method, objects in by_object.items():
        total = sum(o["wrong"] for o in objects)
        print(f"{method}, from {args.min_budget} labels on: {total} wrong; by test object: "
              + ", ".join(f"{o['object']} {o['wrong']}/{o['choices']}" for o in objects if o["wrong"]))
    source = args.predictions.relative_to(REPO) if args.predictions.is_relative_to(REPO) else args.predictions
    args.out.write_text(json.dumps({"predictions": str(source), "cells": result, "min_budget": args.min_budget,
                                    "wrong_by_object": by_object}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    with bad_input_exits():
        main()
