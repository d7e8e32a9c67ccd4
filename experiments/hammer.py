"""The paper's hammer test in simulation: two labels from the expert's rule, 21 new views, physics.

    MENAGERIE_ROOT=../shared/menagerie python -m experiments.hammer [--vae PATH | --tiny] [--views 21] [--backend auto|c|mjx]

One view of the hammer; the rule's positive nearest the head (its jaws clear of the head) and its
negative farthest from it (the handle's far end) are the only labels. On 21 new drops of the same
hammer LGPS chooses a grasp; so do two shape-only choices, a uniformly random candidate and the
generator's first candidate (with LGPS's opening on that view, so only where they grasp differs).
"Preferred": the grasp centre lies on the rule's allowed part (``handle_near``; within
``DemoConfig.part_tolerance`` px). "Lifted": a Panda executing it in physics ends with the hammer
>= 10 cm up between its fingers (``lgps_jax.sim.outcome``).

Writes ``experiments/results/hammer.json`` ({"views", "preferred", "lifted", "shape_only": {...}},
per-view details, timings, machine) and ``hammer.png`` (LGPS's choices coloured by outcome; the
shape-only choices' sheets as ``hammer_random.png``, ``hammer_first.png``). Paper: 19/21 preferred.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import lgps_jax.sim  # noqa: F401  (MUJOCO_GL before mujoco)  # isort: skip

import tqdm

from experiments._common import REPO, experiment_encoder, machine_info
from lgps_jax import gp
from lgps_jax.demo import (METHODS, DemoConfig, auto_backend, contact_sheet, default_vae, run_trial, summary,
                           table)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vae", type=Path, default=None, help="trained VAE (default: lgps_jax.demo.default_vae())")
    ap.add_argument("--tiny", action="store_true", help="untrained 16-px encoder instead of a trained VAE")
    ap.add_argument("--views", type=int, default=21)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gp-steps", type=int, default=gp.GPConfig.steps,
                    help="Adam steps of the GP fit (1: keep the heuristic kernel, no hyperparameter fit)")
    ap.add_argument("--hyperparameters", choices=("shared", "ard", "fixed"), default=gp.GPConfig.hyperparameters,
                    help="kernel hyperparameters the GP fit learns (gp.GPConfig.hyperparameters)")
    ap.add_argument("--backend", choices=("auto", "c", "mjx"), default="auto")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--tag", default="hammer")
    ap.add_argument("--menagerie-root", type=Path, default=None, help="else MENAGERIE_ROOT")
    args = ap.parse_args(argv)

    # The demo's trial builds its own camera-matched encoder from this one (for_camera inside).
    encoder, vae = experiment_encoder(args.vae or default_vae(), args.tiny)
    config = DemoConfig(views=args.views, seed=args.seed,
                        gp=gp.GPConfig(steps=args.gp_steps, hyperparameters=args.hyperparameters))
    backend = auto_backend() if args.backend == "auto" else args.backend
    trial = run_trial(encoder, config, METHODS, backend, args.menagerie_root, progress=lambda xs: tqdm.tqdm(xs, desc="views"))
    print(table(trial, METHODS))
    counts = summary(trial, METHODS)
    names = trial.scene.obj.part_names
    payload = {
        "views": len(trial.results),
        "preferred": counts["LGPS"]["preferred"],
        "lifted": counts["LGPS"]["lifted"],
        "preferred_and_lifted": counts["LGPS"]["preferred_and_lifted"],
        "shape_only": {m: counts[m] for m in METHODS if m != "LGPS"},
        "lgps": counts["LGPS"],
        "paper": {"preferred": 19, "views": 21},
        "object": trial.scene.obj.name,
        "vae": vae,
        "backend": backend,
        "labels": {"grasps": trial.labels.tolist(), "is_positive": [True, False],
                   "view_seed": trial.label_view.seed},
        "per_view": [{"seed": r.view.seed, "n_candidates": r.n_candidates,
                      **{m: {"grasp": r.grasps[m].tolist(), "part": names[r.parts[m]] if r.parts[m] >= 0 else None,
                             "preferred": r.preferred[m], **r.outcome[m]} for m in METHODS}}
                     for r in trial.results],
        "config": {"part_tolerance_px": config.part_tolerance, "gp": dataclasses.asdict(config.gp),
                   "outcome": dataclasses.asdict(config.outcome)},
        "seconds": trial.seconds,
        "machine": machine_info(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.tag}.json").write_text(json.dumps(payload, indent=1))
    contact_sheet(trial, "LGPS", args.out / f"{args.tag}.png")
    for m in METHODS[1:]:
        contact_sheet(trial, m, args.out / f"{args.tag}_{m}.png")
    print(json.dumps({k: payload[k] for k in ("views", "preferred", "lifted", "shape_only", "vae", "backend")}, indent=1))
    return payload


if __name__ == "__main__":
    main()
