"""The paper's hammer test in simulation: two labels from the expert's rule, 21 new views, physics.

    MENAGERIE_ROOT=../shared/menagerie python -m experiments.hammer [--vae PATH | --tiny] [--views 21] [--backend auto|c|mjx]

One view of the hammer; the rule's positive nearest the head (its jaws clear of the head) and its
negative farthest from it (the handle's far end) are the only labels. On 21 new drops of the same
hammer LGPS chooses a grasp; so do two shape-only choices, a uniformly random candidate and the
generator's first candidate (with LGPS's opening on that view, so only where they grasp differs).
"Preferred": the grasp centre lies on the rule's allowed part (``handle_near``; within
``DemoConfig.part_tolerance`` px). "Lifted": a Panda executing it in physics ends with the hammer
>= 10 cm up between its fingers (``lgps_jax.sim.outcome``).

The paper reports one trial; ``--trials`` (5 by default) repeats the whole test with other seeds
(another labelled drop, so other labels, and 21 other new views), since one trial's count moves by
several views from seed to seed.

Writes ``experiments/results/hammer.json`` ({"views", "trials", "lgps" / "shape_only": counts per
trial and their mean and std, "per_trial": labels, per-view choices, outcomes and timings, config,
machine}) and ``hammer.png`` (the first trial's LGPS choices coloured by outcome; the shape-only
choices' sheets as ``hammer_random.png``, ``hammer_first.png``). Paper: 19/21 preferred.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import lgps_jax.sim  # noqa: F401  (MUJOCO_GL before mujoco)  # isort: skip

import numpy as np
import tqdm

from experiments._common import REPO, bad_input_exits, experiment_encoder, machine_info, output_folder
from lgps_jax import gp, label_jitter
from lgps_jax.demo import (METHODS, DemoConfig, auto_backend, contact_sheet, default_vae, run_trial, summary,
                           table)


def trial_record(trial, counts: dict, seed: int) -> dict:
    """One trial's labels, per-view choices and outcomes, and timings."""
    names = trial.scene.obj.part_names
    return {
        "seed": seed,
        "counts": counts,
        "labels": {"grasps": trial.labels.tolist(), "is_positive": [True, False], "view_seed": trial.label_view.seed},
        "per_view": [{"seed": r.view.seed, "n_candidates": r.n_candidates,
                      **{m: {"grasp": r.grasps[m].tolist(), "part": names[r.parts[m]] if r.parts[m] >= 0 else None,
                             "preferred": r.preferred[m], **r.outcome[m]} for m in METHODS}}
                     for r in trial.results],
        "seconds": trial.seconds,
    }


def across_trials(counts: list[dict]) -> dict:
    """Per method: each count's values over the trials and their mean and std."""
    out = {}
    for m in METHODS:
        out[m] = {}
        for key in ("preferred", "lifted", "preferred_and_lifted"):
            values = [c[m][key] for c in counts]
            out[m][key] = values
            out[m][f"{key}_mean"], out[m][f"{key}_std"] = float(np.mean(values)), float(np.std(values))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vae", type=Path, default=None, help="trained VAE (default: lgps_jax.demo.default_vae())")
    ap.add_argument("--tiny", action="store_true", help="untrained 16-px encoder instead of a trained VAE")
    ap.add_argument("--views", type=int, default=21)
    ap.add_argument("--trials", type=int, default=5,
                    help="independent trials (labelled view, labels and new views), seeds --seed, --seed + 1, ...")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gp-steps", type=int, default=DemoConfig.gp.steps,
                    help="Adam steps of the GP fit (q(u), and the kernel unless --hyperparameters fixed)")
    ap.add_argument("--hyperparameters", choices=("shared", "ard", "fixed"), default=DemoConfig.gp.hyperparameters,
                    help="kernel hyperparameters the GP fit learns (gp.GPConfig.hyperparameters; "
                         "default: lgps_jax.demo.DemoConfig's)")
    gp.add_selection_argument(ap, DemoConfig.gp.selection)
    label_jitter.add_arguments(ap, DemoConfig.label_jitter)
    ap.add_argument("--backend", choices=("auto", "c", "mjx"), default="auto")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--tag", default="hammer")
    ap.add_argument("--menagerie-root", type=Path, default=None, help="else MENAGERIE_ROOT")
    args = ap.parse_args(argv)
    output_folder(args.out)
    if args.trials < 1:
        raise SystemExit(f"--trials {args.trials}: expected >= 1")

    # The demo's trial builds its own camera-matched encoder from this one (for_camera inside).
    encoder, vae = experiment_encoder(args.vae or default_vae(), args.tiny)
    gp_config = dataclasses.replace(DemoConfig.gp, steps=args.gp_steps, hyperparameters=args.hyperparameters,
                                    selection=args.selection)
    jitter = label_jitter.from_arguments(args)
    backend = auto_backend() if args.backend == "auto" else args.backend
    trials, counts = [], []
    for t in range(args.trials):
        config = DemoConfig(views=args.views, seed=args.seed + t, gp=gp_config, label_jitter=jitter)
        trial = run_trial(encoder, config, METHODS, backend, args.menagerie_root,
                          progress=lambda xs, t=t: tqdm.tqdm(xs, desc=f"trial {t + 1}/{args.trials}"))
        print(table(trial, METHODS))
        trials.append(trial)
        counts.append(summary(trial, METHODS))
    over = across_trials(counts)
    payload = {
        "views": args.views,
        "trials": args.trials,
        "lgps": over["LGPS"],
        "shape_only": {m: over[m] for m in METHODS if m != "LGPS"},
        "paper": {"preferred": 19, "views": 21, "trials": 1},
        "object": trials[0].scene.obj.name,
        "vae": vae,
        "backend": backend,
        "per_trial": [trial_record(tr, c, args.seed + t) for t, (tr, c) in enumerate(zip(trials, counts))],
        "config": {"part_tolerance_px": config.part_tolerance, "gp": dataclasses.asdict(gp_config),
                   "label_jitter": dataclasses.asdict(jitter),
                   "outcome": dataclasses.asdict(config.outcome)},
        "machine": machine_info(),
    }
    (args.out / f"{args.tag}.json").write_text(json.dumps(payload, indent=1))
    # Contact sheets of the first trial.
    contact_sheet(trials[0], "LGPS", args.out / f"{args.tag}.png")
    for m in METHODS[1:]:
        contact_sheet(trials[0], m, args.out / f"{args.tag}_{m}.png")
    for m in METHODS:
        o = over[m]
        print(f"{m:7s} preferred {o['preferred']} (mean {o['preferred_mean']:.1f} +- {o['preferred_std']:.1f} "
              f"of {args.views}), lifted {o['lifted']} (mean {o['lifted_mean']:.1f})")
    print(f"vae {vae}, backend {backend}, GP hyperparameters {gp_config.hyperparameters}")
    return payload


if __name__ == "__main__":
    with bad_input_exits():
        main()
