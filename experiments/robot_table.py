"""The robot table: of LGPS's selected grasps on the sweep's test scenes, how many match the expert
and how many a Panda executes successfully in physics.

    python -m experiments.sim_sweep --root /tmp/simds          # writes sim_predictions.jsonl
    python -m experiments.robot_table --root /tmp/simds [--budget all] [--method LGPS]

Every prediction of ``--method`` at ``--budget`` (all replicates) is executed on its scene: the
object rebuilt from the scene's JSON (its parts, masses), placed at its recorded resting pose, the
grasp height from the scene's depth (``lgps_jax.select.grasp_height``), C MuJoCo. "Matches the
expert": the grasp centre is on a part the rule allows (``experiments.sim_sweep.on_rule``); the
rectangle metric's verdict is reported beside it. Paper (real robot): 17% did not match, 20% failed.

Writes ``experiments/results/robot_table.json`` (counts, per category, per grasp) and
``robot_table.png`` (a bar chart per category).
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import lgps_jax.sim  # noqa: F401  (MUJOCO_GL before mujoco)  # isort: skip

import jax
import numpy as np

from experiments._common import REPO, bad_input_exits, load_scenes, machine_info, output_folder
from experiments.sim_sweep import on_rule, scene_parts
from lgps_jax.demo import DemoConfig, make_executor
from lgps_jax.sim.camera import Camera
from lgps_jax.sim.objects import ObjectSpec, Part
from lgps_jax.sim.scene import SceneConfig, build_scene, reset_data


def object_of(meta: dict) -> ObjectSpec:
    """The scene's object, rebuilt from its JSON's parts (so it does not depend on the library's seed)."""
    parts = tuple(Part(**{k: tuple(v) if isinstance(v, list) else v for k, v in p.items()}) for p in meta["parts"])
    return ObjectSpec(meta["object_name"], meta["category"], parts)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", required=True, help="the simulated dataset the sweep ran on")
    ap.add_argument("--predictions", type=Path, default=REPO / "experiments" / "results" / "sim_predictions.jsonl")
    ap.add_argument("--method", default="LGPS")
    ap.add_argument("--budget", default="all", help="a budget key of the predictions file ('all', '24', ...)")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--tag", default="robot_table")
    ap.add_argument("--menagerie-root", type=Path, default=None)
    args = ap.parse_args(argv)
    output_folder(args.out)

    rows = [json.loads(line) for line in args.predictions.read_text().splitlines()]
    rows = [r for r in rows if r["method"] == args.method and r["budget"] == args.budget]
    if not rows:
        raise SystemExit(f"{args.predictions}: no prediction of method {args.method!r} at budget {args.budget!r}")
    by_scene = collections.defaultdict(list)
    for r in rows:
        by_scene[r["scene"]].append(r)
    scenes = {s.scene_id: s for s in load_scenes(args.root) if s.scene_id in by_scene}
    missing = set(by_scene) - set(scenes)
    if missing:
        raise SystemExit(f"{args.root}: lacks scenes {sorted(missing)} named in {args.predictions}")
    config = DemoConfig()
    batch = max(map(len, by_scene.values()))
    t0 = time.perf_counter()
    execute = None
    details = []
    for sid, preds in sorted(by_scene.items()):
        scene = scenes[sid]
        parts, meta = scene_parts(scene)
        sim = build_scene(object_of(meta), SceneConfig(camera=Camera.from_dict(meta["camera"])), args.menagerie_root)
        # one executor (one compiled planner) for every scene: the robot is the same
        execute = execute or make_executor(sim, batch, config.plan, config.outcome, "c")
        grasps = np.full((batch, 5), np.nan, np.float32)
        grasps[: len(preds)] = [[p[k] for k in ("x", "y", "theta", "width", "height")] for p in preds]
        outcome, _ = execute(sim, reset_data(sim, meta["object_pose"]), grasps, scene.depth)
        outcome = jax.tree.map(np.asarray, outcome)
        ok, part = on_rule(grasps[: len(preds)], parts, meta, config.part_tolerance)
        names = [p["name"] for p in meta["parts"]]
        for i, p in enumerate(preds):
            details.append({"scene": sid, "replicate": p["replicate"], "category": meta["category"],
                            "object": meta["object_name"], "part": names[part[i]] if part[i] >= 0 else None,
                            "matches_expert": bool(ok[i]), "rectangle_correct": p["correct"],
                            "lifted": bool(outcome.success[i]), "height": float(outcome.height[i]),
                            "max_tilt": float(outcome.max_tilt[i])})
    seconds = time.perf_counter() - t0

    def counts(items):
        n = len(items)
        match = sum(d["matches_expert"] for d in items)
        lift = sum(d["lifted"] for d in items)
        return {"grasps": n, "match_pct": 100 * match / n, "no_match_pct": 100 * (n - match) / n,
                "lifted_pct": 100 * lift / n, "failed_pct": 100 * (n - lift) / n,
                "rectangle_pct": 100 * sum(d["rectangle_correct"] for d in items) / n,
                "match_and_lifted_pct": 100 * sum(d["matches_expert"] and d["lifted"] for d in items) / n}

    categories = sorted({d["category"] for d in details})
    payload = {"method": args.method, "budget": args.budget, **counts(details),
               "per_category": {c: counts([d for d in details if d["category"] == c]) for c in categories},
               "paper_real_robot": {"no_match_pct": 17.0, "failed_pct": 20.0},
               "per_grasp": details, "physics": "C MuJoCo (mujoco.rollout)", "seconds": seconds,
               "predictions": str(args.predictions), "machine": machine_info()}
    (args.out / f"{args.tag}.json").write_text(json.dumps(payload, indent=1))
    plot(payload, args.out / f"{args.tag}.png")
    print(f"{'':12s} {'grasps':>6} {'match %':>8} {'lifted %':>8} {'both %':>7} {'rect %':>7}")
    for name, c in [("all", payload)] + list(payload["per_category"].items()):
        print(f"{name:12s} {c['grasps']:6d} {c['match_pct']:8.1f} {c['lifted_pct']:8.1f} "
              f"{c['match_and_lifted_pct']:7.1f} {c['rectangle_pct']:7.1f}")
    print(f"paper (real robot): {payload['paper_real_robot']}; {seconds:.0f} s of physics")
    return payload


def plot(payload: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ["all"] + list(payload["per_category"])
    rows = [payload] + list(payload["per_category"].values())
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(9, 4))
    for i, (key, label) in enumerate((("match_pct", "matches the expert"), ("lifted_pct", "lifted in physics"),
                                      ("match_and_lifted_pct", "both"))):
        ax.bar(x + (i - 1) * 0.27, [r[key] for r in rows], 0.27, label=label)
    ax.axhline(83, color="k", ls=":", lw=1, label="paper, real robot: 83% match, 80% succeed")
    ax.axhline(80, color="k", ls=":", lw=1)
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylim(0, 105)
    ax.set_ylabel("% of selected grasps")
    ax.set_title(f"{payload['method']} @ {payload['budget']} labels on the test scenes ({payload['grasps']} grasps)")
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    with bad_input_exits():
        main()
