"""The paper's "our dataset" label-budget sweep, on the simulated preference dataset.

    python -m experiments.make_sim_dataset /tmp/simds            # 91 scenes, 49 s
    python -m experiments.sim_sweep --root /tmp/simds [--vae PATH | --tiny] [--budgets 0 4 8 24 48 96 all] [--once]
    python -m experiments.sim_sweep --root /tmp/simds --add-baselines DIR   # GG-CNN / GR-ConvNet rows

Same protocol, methods and output formats as ``experiments/cornell_sweep.py`` (one test scene per
object, 5 replicates, budgets 0, 4, 8, ... and the whole pool; every fit of a method in one
compiled call; stepped budgets up to ``--max-budget``, 96 by default: every
budget up to the whole pool of ~1000 labels is ~500 fits, too many for a 2-core CPU). Candidates come from the generator with its defaults (it segments the renders:
mean IoU 0.91 with the part masks, printed below), without Cornell's MOG2 backgrounds. Codes use
the VAE's encoder with the sim camera's pixel size (``lgps_jax.demo.for_camera``); labels train
with their copies and implicit negatives as in the Cornell sweep (``--label-copies``, ``--half-turn``,
``--implicit-negatives``).

Correctness two ways: the rectangle metric against the rule's positives (``correct``), and the
part rule (``on_rule``: the grasp centre on a part the category's rule allows, within
``DemoConfig.part_tolerance`` px of its mask). Writes ``sim_sweep.json`` ({method: {budget:
{mean, std, scores, n_labels, part_rule_mean, part_rule_std}}} + _meta), ``sim_predictions.jsonl``
(cornell_predictions' fields + ``on_rule``, ``part``) and ``sim_sweep.png``.

``--add-baselines DIR`` puts a ``baselines_sweep.py --pack simds.npz --budget-step 4`` run (trained on
the GPU, ``experiments/device_job.sh`` with ``SET=sim``; DIR holds its merged ``baselines_sweep.json``
and ``baselines_predictions.jsonl``) into these files, judged by the part rule too, without rerunning
the other methods; its test scenes must be this sweep's.
Paper on its real dataset: 74% @24 labels, 93.57% @96; GR-ConvNet 75% @300, GG-CNN 60%.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import lgps_jax.sim  # noqa: F401  (MUJOCO_GL before mujoco)  # isort: skip

import numpy as np

from experiments._common import (REPO, bad_input_exits, experiment_encoder, finish_percent_plot, load_scenes,
                                 machine_info, output_folder, parse_budgets, scene_candidates, scene_parts,
                                 sim_camera, smallest_pool)
from experiments.cornell_sweep import summarise, timed, write_predictions
from lgps_jax import gp, implicit_negatives, label_jitter
from lgps_jax.candidates import CandidateConfig, segment
from lgps_jax.demo import DemoConfig, parts_at
from lgps_jax.encoding import encode_problem
from lgps_jax.logreg import LogRegConfig
from lgps_jax.stall import restart_on_cpu_stall
from lgps_jax.sweep import (ALL, add_size_groups_argument, lgps_method, logreg_method, padded_rows, random_method,
                            run_sweep, with_implicit_negatives)

PAPER = {"LGPS (paper, real dataset)": [(24, 74.0), (96, 93.57)], "GR-ConvNet (paper)": [(300, 75.0)],
         "GG-CNN (paper)": [(300, 60.0)]}


def allowed_parts(meta: dict) -> np.ndarray:
    """``(P + 1,)`` bool: part k allowed by the scene's rule; the last entry is "no part"."""
    names = [p["name"] for p in meta["parts"]]
    return np.array([n in meta["rule"]["grasp"] for n in names] + [False])


def on_rule(grasps: np.ndarray, parts: np.ndarray, meta: dict, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """(on an allowed part ``(N,)`` bool, part index ``(N,)``) of grasps ``(N, 5)`` on one scene."""
    part = parts_at(parts, grasps[:, :2], tolerance)
    return allowed_parts(meta)[part], part


def plot(summary: dict, path: Path, title: str) -> None:
    """Rectangle metric (solid, +- std band) and part rule (dashed) per method against the number of labels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for colour, (name, per_budget) in zip(("C0", "C1", "C2", "C3", "C4"), summary.items()):
        xs = np.array([np.mean(v["n_labels"]) for v in per_budget.values()])
        for key, style in (("", "-"), ("part_rule_", "--")):
            mean = np.array([v[f"{key}mean"] for v in per_budget.values()])
            std = np.array([v[f"{key}std"] for v in per_budget.values()])
            # Markers show where a sparsely run method (the baselines' few budgets) was measured.
            ax.plot(xs, mean, style, color=colour, lw=1.6, marker="o" if len(xs) <= 8 else None, ms=3.5,
                    label=f"{name} ({'part rule' if key else 'rectangle'})")
            if not key:  # one band per method keeps five methods readable
                ax.fill_between(xs, mean - std, mean + std, color=colour, alpha=0.1)
    for marker, (name, pts) in zip("o^s", PAPER.items()):
        ax.scatter(*zip(*pts), marker=marker, color="k", zorder=5, s=28, label=name)
    finish_percent_plot(fig, ax, path, "number of labels", "test scenes right (%)", title)


def part_rule_stats(per_replicate: np.ndarray) -> dict:
    """``part_rule_mean`` / ``part_rule_std`` of one cell from its per-replicate % on an allowed part ``(R,)``."""
    return {"part_rule_mean": float(per_replicate.mean()), "part_rule_std": float(per_replicate.std())}


def figures(rows: dict, budgets=None) -> dict:
    """``{budget: (rectangle %, part rule %)}`` of a method's cells, rounded for the log."""
    return {k: (round(v["mean"], 1), round(v["part_rule_mean"], 1)) for k, v in rows.items()
            if budgets is None or k in budgets}


def plot_title(test_scenes_shape: tuple[int, int], vae: str) -> str:
    """The plot's title from the test scenes ``(R, T)`` and the VAE's path."""
    reps, tests = test_scenes_shape
    return f"simulated dataset: {tests} test scenes (one per object), {reps} replicates, VAE {Path(vae).name}"


def add_baselines(folder: Path, out: Path, tag: str, scenes) -> dict:
    """Adds the methods of a baselines sweep in ``folder`` to ``out/{tag}_sweep.json``, its predictions
    and its plot, each prediction judged by the part rule as well; returns the new summary."""
    file, lines_file = out / f"{tag}_sweep.json", out / f"{tag}_predictions.jsonl"
    theirs = json.loads((folder / "baselines_sweep.json").read_text())
    their_meta = theirs.pop("_meta")
    summary = json.loads(file.read_text())
    meta = summary.pop("_meta")
    if their_meta["test_scenes"] != meta["test_scenes"]:
        raise SystemExit(f"{folder / 'baselines_sweep.json'}: its test scenes are not those of {file} "
                         "(expected a baselines_sweep.py run on the same dataset with the same --seed/--replicates)")
    by_id = {s.scene_id: s for s in scenes}
    tol = DemoConfig().part_tolerance
    judged, hits, parts_of = [], {}, {}
    for line in (folder / "baselines_predictions.jsonl").read_text().splitlines():
        row = json.loads(line)
        if row["scene"] not in parts_of:  # each test scene's part image is read once, not once per run
            parts_of[row["scene"]] = scene_parts(by_id[row["scene"]])
        parts, scene_meta = parts_of[row["scene"]]
        grasp = np.array([[row[k] for k in ("x", "y", "theta", "width", "height")]], np.float32)
        ok, part = on_rule(grasp, parts, scene_meta, tol)
        row.update(on_rule=bool(ok[0]), part=int(part[0]))
        judged.append(json.dumps(row) + "\n")
        hits.setdefault((row["method"], row["budget"]), {}).setdefault(row["replicate"], []).append(row["on_rule"])
    for method, rows in theirs.items():
        for budget, row in rows.items():
            row.update(part_rule_stats(np.array([np.mean(v) for _, v in sorted(hits[method, budget].items())]) * 100))
    kept = [line for line in lines_file.read_text().splitlines(True) if json.loads(line)["method"] not in theirs]
    lines_file.write_text("".join(kept + judged))
    summary.update(theirs)
    kept_meta = ("budgets", "merged_from", "timings", "configs", "machine", "tiny")
    meta["baselines"] = {"from": str(folder), **{k: their_meta[k] for k in kept_meta if k in their_meta}}
    file.write_text(json.dumps({**summary, "_meta": meta}, indent=1))
    plot(summary, out / f"{tag}_sweep.png", plot_title(np.shape(meta["test_scenes"]), meta["vae"]))
    for method, rows in theirs.items():
        print(f"{method:10s} (rectangle %, part rule %) {figures(rows)}")
    return summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", required=True, help="a dataset written by experiments/make_sim_dataset.py")
    ap.add_argument("--candidates", default=str(REPO / "experiments" / "cache" / "sim_candidates.npz"))
    ap.add_argument("--vae", default=None, help="trained VAE (default: lgps_jax.demo.default_vae())")
    ap.add_argument("--tiny", action="store_true", help="untrained 16-px encoder (smoke test)")
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--budget-step", type=int, default=4)
    ap.add_argument("--max-budget", type=int, default=96,
                    help="stepped budgets stop here (the paper reports 24 and 96); 'all' is always run")
    ap.add_argument("--budgets", nargs="+", default=None,
                    help="explicit budgets instead of the steps, e.g. 0 4 8 24 48 96 all")
    ap.add_argument("--once", action="store_true", help="time the first (compiling) call only; no repeat")
    add_size_groups_argument(ap)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gp-steps", type=int, default=gp.GPConfig.steps)
    gp.add_selection_argument(ap)
    ap.add_argument("--out", default=str(REPO / "experiments" / "results"))
    ap.add_argument("--tag", default="sim")
    ap.add_argument("--add-baselines", default=None, metavar="DIR",
                    help="add a baselines_sweep.py run's methods (DIR: its results) to the results in --out")
    label_jitter.add_arguments(ap)
    implicit_negatives.add_arguments(ap)
    args = ap.parse_args(argv)
    out = output_folder(args.out)
    explicit = parse_budgets(args.budgets) if args.budgets else None

    scenes = load_scenes(args.root)
    if args.add_baselines:
        return add_baselines(Path(args.add_baselines), Path(args.out), args.tag, scenes)
    meta = [scene_parts(s) for s in scenes]
    camera = sim_camera(scenes)
    candidates = scene_candidates(scenes, args.candidates, args.root)
    iou = [float((m & (p >= 0)).sum() / max((m | (p >= 0)).sum(), 1))
           for s, (p, _) in zip(scenes, meta) for m in [segment(s.rgb, s.depth, CandidateConfig())]]
    print(f"{len(scenes)} scenes, {sum(map(len, candidates))} candidates, generator mask IoU {np.mean(iou):.3f}")
    encoder, vae = experiment_encoder(args.vae, args.tiny, camera)
    smallest = smallest_pool(scenes, args.replicates, args.seed)
    budgets = (list(range(0, min(smallest, args.max_budget) + 1, args.budget_step)) + [ALL] if explicit is None
               else [b if b == ALL else min(b, smallest) for b in explicit])
    jitter = label_jitter.from_arguments(args)
    problem, t_encode = encode_problem(encoder, scenes, candidates, budgets, args.replicates, args.seed, jitter)
    n_labels = len(problem.label_codes) // jitter.codes_per_label
    if (implicit := implicit_negatives.from_arguments(args)) is not None:
        problem = with_implicit_negatives(problem, implicit)

    gp_config = gp.GPConfig(steps=args.gp_steps, selection=args.selection)
    methods = {"LGPS": lgps_method(gp_config), "Ours-LR": logreg_method(LogRegConfig(), gp_config),
               "random": random_method(gp_config)}
    tol = DemoConfig().part_tolerance
    summary, timings, results, rule_ok, rule_part = {}, {}, {}, {}, {}
    for name, method in methods.items():
        result, first = timed(run_sweep, method, problem, args.seed, args.size_groups)
        steady = first if args.once else timed(run_sweep, method, problem, args.seed, args.size_groups)[1]
        timings[name] = {"sweep_first_call_seconds": first, "sweep_seconds": None if args.once else steady,
                         "fits": int(problem.label_index.shape[0] * problem.label_index.shape[1]),
                         "size_groups": args.size_groups, "padded_rows": padded_rows(problem, args.size_groups)}
        ok = np.zeros(result.correct.shape, bool)
        part = np.zeros(result.correct.shape, int)
        for r in range(problem.test_scenes.shape[0]):
            for t, s in enumerate(problem.test_scenes[r]):
                ok[:, r, t], part[:, r, t] = on_rule(result.grasps[:, r, t], *meta[s], tol)
        summary[name] = summarise(problem, result)
        for b, key in enumerate(summary[name]):
            summary[name][key].update(part_rule_stats(ok[b].mean(axis=1) * 100))
        results[name], rule_ok[name], rule_part[name] = result, ok, part
        row = figures(summary[name], ("0", "4", "8", "24", "48", "96", "all"))
        print(f"{name:8s} (rectangle %, part rule %) {row}  sweep {steady:.2f}s", flush=True)

    payload = {**summary, "_meta": {"timings": timings, "machine": machine_info(), "vae": vae,
                                    "gp_config": dataclasses.asdict(gp_config), "replicates": args.replicates,
                                    "seed": args.seed, "encode_seconds": t_encode, "generator_mask_iou": float(np.mean(iou)),
                                    "n_candidates": int(sum(map(len, candidates))), "n_labels": int(n_labels),
                                    "label_jitter": dataclasses.asdict(jitter),
                                    "implicit_negatives": dataclasses.asdict(implicit) if implicit else None,
                                    "part_tolerance_px": tol, "test_scenes": problem.test_scenes.tolist(),
                                    "root": str(args.root)}}
    (out / f"{args.tag}_sweep.json").write_text(json.dumps(payload, indent=1))
    write_predictions(out / f"{args.tag}_predictions.jsonl", problem, results, [sc.scene_id for sc in scenes],
                      lambda name, b, r, t: {"on_rule": bool(rule_ok[name][b, r, t]),
                                             "part": int(rule_part[name][b, r, t])})
    plot(summary, out / f"{args.tag}_sweep.png", plot_title(problem.test_scenes.shape, vae))
    return payload


if __name__ == "__main__":
    with restart_on_cpu_stall(), bad_input_exits():
        main()
