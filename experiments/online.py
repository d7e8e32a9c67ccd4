"""Online "correct me only when I am wrong" learning vs the offline label-budget sweep, on Cornell or sim.

    python -m experiments.online                        # Cornell, committed VAE, 5 replicates
    python -m experiments.online --replicates 2 --budget-step 40   # quicker
    python -m experiments.online --root /tmp/simds --max-budget 200   # simulated dataset, same VAE

The dataset's kind comes from its files (``experiments._common.sim_camera``): a simulated one
(``experiments/make_sim_dataset.py``) is read as ``experiments/sim_sweep.py`` reads it -- the
generator's defaults, the VAE ``lgps_jax.demo.default_vae()`` with the sim camera's pixel size --
and its expert is the objects' rule: its positives are the rule's labels of each scene.

Modes, on the same object-wise splits (one test scene per object, seed + r) and the same codes:
(a) offline: random labels from the pool scenes (``lgps_jax.sweep``, the paper's protocol);
(b) corrections: the pool scenes come one by one in a random order; the expert corrects wrong
    selections (the chosen grasp as a negative + one of the scene's positive rectangles, or with
    ``--expert-positive candidate`` one of its candidates that the metric accepts); the robot
    executes the best candidate by ``--stream-selection`` (default: the highest probability) and
    every test score chooses by ``--selection`` (default: the lower confidence bound), in all modes;
(c) corrections + active: also one BALD query per scene (``lgps_jax.online``).
Every candidate and label is encoded once; the rest is GP work on codes (one vmapped call per mode).

Writes ``experiments/results/online.json`` (``online_sim.json`` on a simulated dataset; ``--tag``)
({mode: {"labels", "score_mean", "score_std"}} + ``_meta``: machine, timings, the 80%-level check)
and the PNG of the same name (``--replot JSON`` redraws it from the JSON alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import numpy as np

from experiments._common import (DEFAULT_CORNELL, REPO, bad_input_exits, experiment_encoder, finish_percent_plot,
                                 load_scenes, machine_info, output_folder, scene_candidates, sim_camera,
                                 smallest_pool)
from lgps_jax import gp, online
from lgps_jax.choices import field_choices
from lgps_jax.encoding import encode_problem
from lgps_jax.label_jitter import LabelJitter
from lgps_jax.select import DEFAULT_VAE
from lgps_jax.stall import restart_on_cpu_stall
from lgps_jax.sweep import ALL, add_size_groups_argument, lgps_method, run_sweep

# Per dataset kind: candidate cache, offline budget step, output name.
DEFAULTS = {"cornell": ("cornell_candidates.npz", 20, "online"), "sim": ("sim_candidates.npz", 4, "online_sim")}


def step_curve(n_labels: np.ndarray, score: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Score ``(R, G)`` at each label count of ``grid``: the last update with at most that many labels."""
    idx = np.stack([np.searchsorted(n, grid, side="right") - 1 for n in n_labels])
    return np.take_along_axis(score, idx, axis=1)


def first_reaching(labels, mean, level) -> float | None:
    hit = np.nonzero(np.asarray(mean) >= level)[0]
    return float(labels[hit[0]]) if len(hit) else None


def plot(payload: dict, path: Path, zoom: int = 40):
    """Score vs labels of every mode, from a saved ``online.json`` payload.

    Two panels: the first ``zoom`` labels, where the 80 % level is crossed (each mode's first label
    count at the level is marked), and the whole range.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    meta = payload["_meta"]
    target = meta["target_80"]
    results = {k: v for k, v in payload.items() if not k.startswith("_")}
    encoder = Path(meta["encoder"]).name
    data = "Cornell 01" if meta["dataset"] == "cornell" else "simulated dataset"
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw={"width_ratios": [1, 1.4]})
    for ax, zoomed in zip(axes, (True, False)):
        right = zoom if zoomed else np.inf
        for name, r in results.items():
            x, m, s = np.array(r["labels"]), np.array(r["score_mean"]), np.array(r["score_std"])
            keep = x <= right
            line, = ax.plot(x[keep], m[keep], label=name, lw=1.8, ms=3,
                            marker="o" if name.startswith("offline") else None)
            ax.fill_between(x[keep], (m - s)[keep], (m + s)[keep], color=line.get_color(), alpha=0.15)
            reached = target["offline_labels"] if name.startswith("offline") else target.get(name)
            if zoomed and reached is not None and reached <= right:
                ax.axvline(reached, color=line.get_color(), ls="--", lw=1)
        ax.axhline(target["level"], color="k", ls=":", lw=1,
                   label=f"80% of offline (all labels): {target['level']:.1f}%")
        if zoomed:
            ax.set_xlim(0, right)
        title = (f"first {zoom} labels (dashed: first reaching the level)" if zoomed else
                 f"{data} ({meta['n_scenes']} scenes), {meta['replicates']} replicates, encoder: {encoder}")
        finish_percent_plot(fig, ax, None, "labels the expert gave", "test scenes right (rectangle metric, %)", title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(DEFAULT_CORNELL),
                    help="Cornell data, or a simulated dataset (experiments/make_sim_dataset.py)")
    ap.add_argument("--candidates", default=None,
                    help="candidate cache (default: experiments/cache/cornell_candidates.npz, or sim_candidates.npz)")
    ap.add_argument("--vae", default=None,
                    help=f"trained VAE (default: {DEFAULT_VAE.name}; on a simulated dataset lgps_jax.demo.default_vae())")
    ap.add_argument("--tiny", action="store_true", help="untrained 16-px encoder (smoke test)")
    ap.add_argument("--replicates", type=int, default=5)
    ap.add_argument("--budget-step", type=int, default=None,
                    help="offline budgets 0, step, 2 step, ... and the whole pool (default: 20 on Cornell, 4 on sim)")
    ap.add_argument("--max-budget", type=int, default=None,
                    help="stepped offline budgets stop here (default: the smallest pool); the whole pool is always run")
    ap.add_argument("--gp-steps", type=int, default=gp.GPConfig.steps)
    gp.add_selection_argument(ap)
    ap.add_argument("--refit-steps", type=int, default=online.OnlineConfig.refit_steps)
    ap.add_argument("--online-hyperparameters", choices=field_choices(gp.GPConfig, "hyperparameters"),
                    default=online.OnlineConfig.gp.hyperparameters,
                    help="kernel hyperparameters of the online sessions' GP (the offline sweep's: gp.GPConfig's default)")
    ap.add_argument("--expert-positive", choices=field_choices(online.OnlineConfig, "expert_positive"),
                    default=online.OnlineConfig.expert_positive,
                    help="a correction's positive: a right candidate of the scene, or one of its positive rectangles")
    ap.add_argument("--stream-selection", choices=gp.SELECTION_RULES, default=online.OnlineConfig.stream_selection,
                    help="rule for the grasp executed on a stream scene (test scores use --selection)")
    ap.add_argument("--seed", type=int, default=0)
    add_size_groups_argument(ap)  # of the offline curve's sweep
    ap.add_argument("--out", default=str(REPO / "experiments" / "results"))
    ap.add_argument("--tag", default=None, help="output name (default: online on Cornell, online_sim on sim)")
    ap.add_argument("--replot", default=None, metavar="JSON",
                    help="only redraw the PNG beside a saved run's JSON (nothing is computed)")
    args = ap.parse_args(argv)
    out = output_folder(args.out)
    if args.replot is not None:
        saved = Path(args.replot)
        try:
            payload = json.loads(saved.read_text())
            payload["_meta"]["target_80"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            ap.error(f"--replot {saved}: expected a JSON written by this script ({type(e).__name__}: {e})")
        plot(payload, saved.with_suffix(".png"))
        return payload
    if args.budget_step is not None and args.budget_step < 1:
        ap.error(f"--budget-step {args.budget_step}: expected at least 1")

    t0 = time.perf_counter()
    scenes = load_scenes(args.root)
    camera = sim_camera(scenes)
    kind = "cornell" if camera is None else "sim"
    cache, budget_step, tag = DEFAULTS[kind]
    budget_step = budget_step if args.budget_step is None else args.budget_step
    tag = args.tag or tag
    candidates = scene_candidates(scenes, args.candidates or REPO / "experiments" / "cache" / cache, args.root)
    encoder, encoder_name = experiment_encoder(args.vae, args.tiny, camera)
    smallest = smallest_pool(scenes, args.replicates, args.seed)
    top = smallest if args.max_budget is None else min(args.max_budget, smallest)
    # Every 2 labels up to 20 as well: where the offline curve crosses the 80% level decides the target.
    budgets = sorted(set(range(0, min(20, top) + 1, 2)) | set(range(0, top + 1, budget_step))) + [ALL]
    # Labels train alone, without copies: the online model is the exact GP with one inducing slot
    # per label (lgps_jax.online), and the offline curve it is measured against must learn alike.
    problem, _ = encode_problem(encoder, scenes, candidates, budgets, args.replicates, args.seed, LabelJitter.off())
    t_encode = time.perf_counter() - t0

    results, timings = {}, {"encode_seconds": t_encode}
    gp_config = gp.GPConfig(steps=args.gp_steps, selection=args.selection)
    t = time.perf_counter()
    offline = run_sweep(lgps_method(gp_config), problem, args.seed, args.size_groups)
    timings["offline_seconds"] = time.perf_counter() - t
    print(f"offline sweep: {problem.label_index.shape[0]} budgets x {args.replicates} replicates in "
          f"{timings['offline_seconds']:.0f} s", flush=True)
    per_rep = offline.correct.mean(axis=2) * 100  # (B, R)
    results["offline (random labels)"] = {"labels": problem.budget_size.mean(axis=1).tolist(),
                                          "score_mean": per_rep.mean(axis=1).tolist(),
                                          "score_std": per_rep.std(axis=1).tolist()}

    rng = np.random.default_rng(args.seed + 2000)
    pools = [np.setdiff1d(np.arange(len(scenes)), problem.test_scenes[r]) for r in range(args.replicates)]
    length = max(len(p) for p in pools)
    streams = np.full((args.replicates, length), -1, np.int32)
    for r, p in enumerate(pools):
        streams[r, : len(p)] = rng.permutation(p)
    problem_online = online.OnlineProblem.from_sweep(problem)
    traces = {}
    for name, active in (("corrections", False), ("corrections + active (BALD)", True)):
        session_gp = dataclasses.replace(gp_config, num_inducing=3 * length, hyperparameters=args.online_hyperparameters)
        config = online.OnlineConfig(gp=session_gp,
                                     refit_steps=args.refit_steps, active=active, expert_positive=args.expert_positive,
                                     stream_selection=args.stream_selection)
        t = time.perf_counter()
        trace = online.run_sessions(problem_online, streams, problem.test_scenes, config, args.seed)
        timings[f"{name}_seconds"] = time.perf_counter() - t
        print(f"{name}: {args.replicates} sessions of {length} scenes in {timings[f'{name}_seconds']:.0f} s", flush=True)
        top = int(trace.n_labels[:, -1].min())  # every replicate has a score up to here
        grid = np.arange(0, top + 1)
        curve = step_curve(trace.n_labels, trace.test_score * 100, grid)
        results[name] = {"labels": grid.tolist(), "score_mean": curve.mean(0).tolist(), "score_std": curve.std(0).tolist(),
                         "final_labels": trace.n_labels[:, -1].tolist(), "final_corrections": trace.corrections[:, -1].tolist(),
                         "final_score": (trace.test_score[:, -1] * 100).tolist(),
                         "accepted_rate": trace.accepted.mean(1).tolist()}
        traces[name] = trace

    off = results["offline (random labels)"]
    level = 0.8 * off["score_mean"][-1]
    target = {"level": level, "offline_labels": first_reaching(off["labels"], off["score_mean"], level)}
    for name in traces:
        r = results[name]
        target[name] = first_reaching(r["labels"], r["score_mean"], level)
    if target["offline_labels"] and target["corrections"] is not None:
        target["corrections_ratio"] = target["corrections"] / target["offline_labels"]
    meta = {"machine": machine_info(), "dataset": kind, "root": str(args.root), "n_scenes": len(scenes),
            "timings": timings, "encoder": encoder_name, "replicates": args.replicates, "budget_step": budget_step,
            "budgets": budgets, "gp_config": dataclasses.asdict(gp_config), "refit_steps": args.refit_steps,
            "expert_positive": args.expert_positive, "stream_selection": args.stream_selection,
            "online_hyperparameters": args.online_hyperparameters,
            "seed": args.seed, "size_groups": args.size_groups,
            "stream_length": length, "target_80": target}
    payload = {**results, "_meta": meta}
    (out / f"{tag}.json").write_text(json.dumps(payload, indent=1))
    plot(payload, out / f"{tag}.png")
    for name, r in results.items():
        line = f"{name:30s} at {r['labels'][-1]:5.0f} labels {r['score_mean'][-1]:5.1f} +- {r['score_std'][-1]:4.1f} %"
        if "final_score" in r:  # a session's stream ends at its own label count, past the curve's last point
            end = np.asarray(r["final_score"])
            line += (f" | stream's end {end.mean():5.1f} +- {end.std():4.1f} % with {min(r['final_labels'])}-"
                     f"{max(r['final_labels'])} labels")
        print(line)
    print("80% level:", json.dumps(target), "| timings:", json.dumps({k: round(v, 1) for k, v in timings.items()}))
    return payload


if __name__ == "__main__":
    with restart_on_cpu_stall(), bad_input_exits():
        main()
