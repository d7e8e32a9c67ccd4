"""The label-budget sweep for Ours-CNN, GG-CNN and GR-ConvNet on exactly the LGPS sweep's labels.

    python -m experiments.baselines_sweep                                     # all methods, default steps
    python -m experiments.baselines_sweep --pack .carry/cornell01.npz --candidates .carry/cornell_candidates.npz
    python -m experiments.baselines_sweep --tiny                              # CPU smoke run (< 3 min)
    python -m experiments.baselines_sweep --pack .carry/simds.npz --candidates .carry/sim_candidates.npz \
        --budget-step 4 --budgets 4,24,96,all --methods GG-CNN,GR-ConvNet  # the simulated set (sim_sweep.py's draws)

Protocol, splits and label draws are those of ``experiments/cornell_sweep.py``: the problem comes from
``lgps_jax.sweep.build_problem`` with the same seed and replicates (dummy codes: only the indices are
used), and the script checks that its draws equal the ones the LGPS sweep's budget list gives. Each
(budget, replicate) is one run; all runs of a method are one training call (looped; ``--vmap on`` vmaps them).
GG-CNN / GR-ConvNet learn from the run's positives (``lgps_jax.baselines.fit_and_predict``, test crops
centred on the image); Ours-CNN from its positives and negatives and selects among the scene's cached
candidates (``lgps_jax.baselines.cnn_ablation.fit_and_select``). The rectangle metric scores all.

Writes under ``--out``: ``baselines_sweep.json`` ({method: {budget: {mean, std, scores, n_labels,
best_step}}} + ``_meta``; ``best_step``: per replicate, the training step of the kept weights),
``baselines_predictions.jsonl`` (one line per method, budget, replicate and test scene, the format of
``cornell_predictions.jsonl``; ``score`` is null for GG-CNN / GR-ConvNet) and
``baselines_sweep.png`` (with LGPS, Ours-LR and random from ``cornell_sweep.json`` when it is there).
Methods run in separate calls into the same ``--out`` (same seed, replicates and budgets) are
merged: a call replaces the methods it runs and keeps the others. Calls run side by side into their
own folders (``experiments/baselines_gpu_lanes.sh``) are joined afterwards, methods and budgets alike:

    python -m experiments.baselines_sweep --merge DIR_A DIR_B ... --out DIR
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax
import numpy as np

from experiments._common import (REPO, bad_input_exits, load_scenes, machine_info, output_folder, parse_budgets,
                                 scene_candidates)
from experiments.cornell_sweep import budget_key, plot, summarise
from lgps_jax.baselines import BaselineConfig, Labels, fit_and_predict
from lgps_jax.baselines.cnn_ablation import CNNConfig, fit_and_select
from lgps_jax.data import label_pool, object_split
from lgps_jax.metrics import rectangle_match
from lgps_jax.patches import PatchConfig
from lgps_jax.sweep import ALL, SweepResult, build_problem
from lgps_jax.vae import VAEConfig

METHODS = ("Ours-CNN", "GG-CNN", "GR-ConvNet")
# Steps per run, the protocol of the committed GPU sweep (README, baselines); GR-ConvNet at 224 px is
# the heaviest, hence fewer steps. --steps overrides.
STEPS = {"Ours-CNN": 1000, "GG-CNN": 10000, "GR-ConvNet": 5000}
# The map networks validate every 100 steps and keep their best validated weights, but never stop
# early (1,000 validations outlast either cap): from a few sparse positives they first learn the
# all-background maps (quality 0, angle 0) and only then the grasps, and each early stop tried
# (5 x 50 steps; 10 x 100 under a 3,000-step cap) ended GG-CNN in that first phase (0 % right).
MAP_EARLY_STOP = {"eval_every": 100, "patience": 1000}
TINY_STEPS = 6


def per_method(flag: str, text: str | None, defaults: dict, convert):
    """``None`` -> ``defaults``; ``"V"`` -> V for every method; ``"GR-ConvNet=V,GG-CNN=W"`` -> per method.

    A named method this run leaves out is ignored, so one flag serves jobs of either network; a
    name that is no method is an error.
    """
    values = dict(defaults)
    if text is None:
        return values
    if "=" not in text:
        return dict.fromkeys(values, convert(text))
    for item in text.split(","):
        name, value = item.split("=")
        if name not in METHODS:
            raise SystemExit(f"{flag}: unknown method {name!r}; expected one of {list(METHODS)}")
        if name in values:
            values[name] = convert(value)
    return values


def parse_steps(text: str | None, methods, tiny: bool) -> dict[str, int]:
    """Maximal steps per method from ``--steps`` (:func:`per_method`)."""
    return per_method("--steps", text, {m: TINY_STEPS if tiny else STEPS[m] for m in methods}, int)


def parse_dtypes(text: str | None, methods) -> dict[str, str]:
    """GG-CNN / GR-ConvNet convolution dtype per method from ``--compute-dtype`` (:func:`per_method`)."""

    def dtype(name: str) -> str:
        if name not in ("float32", "bfloat16"):
            raise SystemExit(f"--compute-dtype: got {name!r}; expected float32 or bfloat16")
        return name

    return per_method("--compute-dtype", text, dict.fromkeys(methods, "float32"), dtype)


def make_configs(methods, steps: dict[str, int], tiny: bool, vmap: bool, patience: int | None = None,
                 dtypes: dict[str, str] | None = None) -> dict:
    """The configuration of every method (tiny networks and inputs for a CPU smoke run); ``patience``
    overrides the map networks' (validations of 100 steps without progress before a run stops),
    ``dtypes`` their convolutions' arithmetic (default float32)."""
    stop = MAP_EARLY_STOP if patience is None else {**MAP_EARLY_STOP, "patience": patience}
    dtypes = dtypes or {}
    out = {}
    for m in methods:
        common = {"steps": steps[m], "vmap_runs": vmap}
        if tiny:
            common.update(eval_every=max(1, steps[m] // 2), batch=4)
        if m == "Ours-CNN":
            if tiny:
                out[m] = CNNConfig(vae=VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4),
                                   patch=PatchConfig(size=16, scale=8.0), score_batch=64, **{**common, "batch": 16})
            else:
                out[m] = CNNConfig(**common)
        elif m == "GG-CNN":
            out[m] = BaselineConfig.ggcnn(**({"input_size": 96} if tiny else stop), **common,
                                          compute_dtype=dtypes.get(m, "float32"))
        else:
            out[m] = BaselineConfig.grconvnet(**({"input_size": 96, "channels": 8, "n_residual": 1} if tiny
                                                 else stop), **common, compute_dtype=dtypes.get(m, "float32"))
    return out


def dummy_problem(scenes, candidates, budgets, replicates: int, seed: int):
    """``build_problem`` with zero codes: the label draws, test scenes and padded positives only."""
    n_labels = len(label_pool(scenes, np.arange(len(scenes))).grasps)
    return build_problem(scenes, candidates, [np.zeros((len(c), 1), np.float32) for c in candidates],
                         np.zeros((n_labels, 1), np.float32), budgets, replicates, seed)


def lgps_sweep_budgets(scenes, replicates: int, seed: int, step: int = 10) -> list[int]:
    """The budget list of ``experiments/cornell_sweep.py`` (``step`` 10) or ``sim_sweep.py`` (4) with their defaults."""
    pool = label_pool(scenes, np.arange(len(scenes)))
    smallest = min(int(np.isin(pool.scene_index, object_split(scenes, seed + r).pool_indices).sum())
                   for r in range(replicates))
    return list(range(0, smallest + 1, step)) + [ALL]


def same_draws(mine, theirs) -> bool:
    """Whether every budget both problems share draws the same labels, in the same order, per replicate."""
    if not np.array_equal(mine.test_scenes, theirs.test_scenes):
        return False
    shared = 0
    for b, budget in enumerate(mine.budgets):
        match = np.flatnonzero(theirs.budgets == budget)
        if not len(match):
            continue
        shared += 1
        for r in range(mine.label_index.shape[1]):
            ours = mine.label_index[b, r][mine.label_mask[b, r]]
            other = theirs.label_index[match[0], r][theirs.label_mask[match[0], r]]
            if not np.array_equal(ours, other):
                return False
    return shared > 0


def run_labels(problem, pool) -> list[Labels]:
    """The labels of every run, budget-major: run ``b * R + r`` is budget ``b``, replicate ``r``."""
    out = []
    for b in range(problem.label_index.shape[0]):
        for r in range(problem.label_index.shape[1]):
            idx = problem.label_index[b, r][problem.label_mask[b, r]]
            out.append(Labels(pool.scene_index[idx], pool.grasps[idx], pool.is_positive[idx]))
    return out


_match = jax.jit(jax.vmap(rectangle_match))


def run_method(name: str, config, scenes, candidates, problem, pool, seed: int) -> tuple[SweepResult, np.ndarray]:
    """Trains every run of ``problem`` and scores its choices: :class:`SweepResult` ``(B, R, T, ...)`` and
    the training step of each run's kept weights ``(B, R)`` (-1: nothing trained)."""
    rgb, depth = np.stack([s.rgb for s in scenes]), np.stack([s.depth for s in scenes])
    tests = np.unique(problem.test_scenes)
    labels = run_labels(problem, pool)
    if name == "Ours-CNN":
        grasps, scores, best_step = fit_and_select(config, rgb, depth, labels, rgb[tests], depth[tests],
                                                   [candidates[s] for s in tests], seed)
    else:
        grasps, best_step = fit_and_predict(config, rgb, depth, labels, rgb[tests], depth[tests], seed)
        scores = np.full(grasps.shape[:2], np.nan, np.float32)
    n_budgets, n_reps, n_test = problem.label_index.shape[0], problem.label_index.shape[1], problem.test_scenes.shape[1]
    column = np.searchsorted(tests, problem.test_scenes)  # (R, T) into the union of test scenes
    runs = np.arange(n_budgets * n_reps).reshape(n_budgets, n_reps)
    chosen = grasps[runs[:, :, None], column[None]]  # (B, R, T, 5)
    flat_scenes = np.broadcast_to(problem.test_scenes, (n_budgets, n_reps, n_test)).reshape(-1)
    correct = np.asarray(_match(chosen.reshape(-1, 5), problem.positives[flat_scenes], problem.positives_mask[flat_scenes]))
    result = SweepResult(correct.reshape(n_budgets, n_reps, n_test), chosen, scores[runs[:, :, None], column[None]])
    return result, best_step.reshape(n_budgets, n_reps)


def prediction_lines(name: str, problem, result: SweepResult, scene_ids):
    """The ``cornell_predictions.jsonl`` lines of one method."""
    for b in range(len(problem.budgets)):
        for r in range(problem.test_scenes.shape[0]):
            for t, scene in enumerate(problem.test_scenes[r]):
                x, y, theta, width, height = (float(v) for v in result.grasps[b, r, t])
                score = float(result.scores[b, r, t])
                yield json.dumps({"method": name, "budget": budget_key(problem, b),
                                  "n_labels": int(problem.budget_size[b, r]), "replicate": r,
                                  "scene": str(scene_ids[scene]), "x": x, "y": y, "theta": theta, "width": width,
                                  "height": height, "score": score if np.isfinite(score) else None,
                                  "correct": bool(result.correct[b, r, t])})


# The _meta fields two runs must share for their methods to sit in one results file.
_SAME_PROTOCOL = ("seed", "replicates", "budgets", "tiny", "test_scenes", "n_labels")


def earlier_methods(out: Path, meta: dict, methods) -> tuple[dict, list[str]]:
    """Results of other methods already in ``out`` from a run of the same protocol, to keep.

    Lets each method run in its own call (one GPU call per method) into one results file:
    returns ``({method: summary, "_timings": {...}}, their prediction lines)``, or nothing when
    there are no earlier results or their protocol differs (they are then overwritten).
    """
    file = out / "baselines_sweep.json"
    if not file.exists():
        return {}, []
    earlier = json.loads(file.read_text())
    earlier_meta = earlier.pop("_meta", {})
    if any(earlier_meta.get(k) != meta.get(k) for k in _SAME_PROTOCOL):
        print(f"{file}: earlier results use another protocol; overwriting them", flush=True)
        return {}, []
    kept = {m: v for m, v in earlier.items() if m not in methods}
    lines = []
    predictions = out / "baselines_predictions.jsonl"
    if kept and predictions.exists():
        lines = [line for line in predictions.read_text().splitlines(keepends=True)
                 if json.loads(line)["method"] in kept]
    timings = {m: t for m, t in earlier_meta.get("timings", {}).items() if m in kept}
    return ({**kept, "_timings": timings} if kept else {}), lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(REPO.parent / "shared" / "data" / "cornell"))
    ap.add_argument("--pack", default=None, help="scene pack (lgps_jax.data.pack) instead of --root")
    ap.add_argument("--candidates", default=str(REPO / "experiments" / "cache" / "cornell_candidates.npz"))
    ap.add_argument("--steps", default=None, help=f"max steps: N for all, or 'GR-ConvNet=N,...' (default {STEPS})")
    ap.add_argument("--patience", type=int, default=None,
                    help=f"GG-CNN / GR-ConvNet: validations without progress before a run stops "
                         f"(default {MAP_EARLY_STOP['patience']}, every {MAP_EARLY_STOP['eval_every']} steps)")
    ap.add_argument("--compute-dtype", default=None,
                    help="GG-CNN / GR-ConvNet convolutions: float32 (default) or bfloat16, for all or "
                         "'GR-ConvNet=bfloat16,...' (BaselineConfig.compute_dtype)")
    ap.add_argument("--replicates", type=int, default=None, help="default 5 (1 with --tiny)")
    ap.add_argument("--budgets", default=None, help="default 0,10,20,40,80,160,320,all (0,10 with --tiny)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--seed", type=int, default=0, help="split / draw seed, as cornell_sweep.py's --seed")
    ap.add_argument("--budget-step", type=int, default=10,
                    help="the LGPS sweep whose draws these must equal: cornell_sweep.py's 10, sim_sweep.py's 4")
    ap.add_argument("--vmap", choices=("on", "off"), default="off",
                    help="vmap the runs of a method (slower on CPU and GPU alike, see BaselineConfig.vmap_runs)")
    ap.add_argument("--tiny", action="store_true", help="tiny networks, a few steps, 2 budgets, 1 replicate")
    ap.add_argument("--out", default=str(REPO / "experiments" / "results"))
    ap.add_argument("--merge", nargs="+", type=Path, default=None, metavar="FOLDER",
                    help="only merge the results of earlier calls written to these folders into --out")
    args = ap.parse_args(argv)
    out = output_folder(args.out)
    if args.merge:
        return merge_folders(args.merge, Path(args.out))

    methods = [m.strip() for m in args.methods.split(",")]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        raise SystemExit(f"--methods: unknown {unknown}; expected some of {list(METHODS)}")
    budgets = parse_budgets(args.budgets or ("0,10" if args.tiny else "0,10,20,40,80,160,320,all"))
    replicates = args.replicates or (1 if args.tiny else 5)
    steps = parse_steps(args.steps, methods, args.tiny)
    configs = make_configs(methods, steps, args.tiny, args.vmap == "on", args.patience,
                           parse_dtypes(args.compute_dtype, methods))

    t0 = time.perf_counter()
    scenes = load_scenes(args.root, args.pack)
    candidates = scene_candidates(scenes, args.candidates, args.root)
    pool = label_pool(scenes, np.arange(len(scenes)))
    problem = dummy_problem(scenes, candidates, budgets, replicates, args.seed)
    lgps_problem = dummy_problem(scenes, candidates, lgps_sweep_budgets(scenes, replicates, args.seed, args.budget_step),
                                 replicates, args.seed)
    draws_match = same_draws(problem, lgps_problem)
    if not draws_match:
        raise SystemExit(f"baselines_sweep: label draws differ from the LGPS sweep's (budgets every {args.budget_step}) "
                         f"for the shared budgets, or no budget is shared; expected --budget-step 10 for Cornell, 4 for "
                         f"the simulated set")
    load_seconds = time.perf_counter() - t0
    print(f"{len(scenes)} scenes, {len(pool.grasps)} labels, budgets {[budget_key(problem, b) for b in range(len(budgets))]}, "
          f"{replicates} replicates x {problem.test_scenes.shape[1]} test scenes; the LGPS sweep's label draws "
          f"(budget step {args.budget_step}); {jax.default_backend()} ({load_seconds:.1f} s to load)", flush=True)

    summary, results, timings = {}, {}, {}
    for name in methods:
        print(f"{name}: {len(budgets) * replicates} runs, up to {steps[name]} steps ...", flush=True)
        start = time.perf_counter()
        result, best_step = run_method(name, configs[name], scenes, candidates, problem, pool, args.seed)
        seconds = time.perf_counter() - start
        results[name], summary[name] = result, summarise(problem, result)
        for b, row in enumerate(summary[name].values()):
            # A kept step at the cap says the run was still improving when it was stopped.
            row["best_step"] = best_step[b].tolist()
        timings[name] = {"seconds": seconds, "steps": steps[name], "runs": len(budgets) * replicates,
                         "vmap_runs": configs[name].vmap_runs}
        for key, row in summary[name].items():
            print(f"  {name:10s} budget {key:>4s} ({np.mean(row['n_labels']):6.1f} labels): "
                  f"{row['mean']:5.1f} +- {row['std']:4.1f} %, kept steps {row['best_step']}", flush=True)
        print(f"  {name}: {seconds:.1f} s", flush=True)

    meta = {"timings": timings, "load_seconds": load_seconds, "machine": machine_info(), "seed": args.seed,
            "replicates": replicates, "budgets": [budget_key(problem, b) for b in range(len(budgets))],
            "tiny": args.tiny, "draws_match_cornell_sweep": draws_match,
            "configs": {m: dataclasses.asdict(c) for m, c in configs.items()},
            "test_scenes": problem.test_scenes.tolist(), "n_labels": int(len(pool.grasps))}
    scene_ids = [s.scene_id for s in scenes]
    kept, kept_lines = earlier_methods(out, meta, methods)
    lines = kept_lines + [line + "\n" for name, result in results.items()
                          for line in prediction_lines(name, problem, result, scene_ids)]
    if kept:
        print(f"kept earlier results of {sorted(kept)} from {out / 'baselines_sweep.json'}", flush=True)
        meta["timings"] = {**kept.pop("_timings"), **timings}
    return write_results(out, {**kept, **summary, "_meta": meta}, lines)


def write_results(out: Path, payload: dict, lines: list[str]) -> dict:
    """Writes ``baselines_sweep.json``, ``baselines_predictions.jsonl`` and the plot (with LGPS from
    ``out/cornell_sweep.json`` when it is there, its test scenes checked against ours)."""
    meta = payload["_meta"]
    (out / "baselines_predictions.jsonl").write_text("".join(lines))
    lgps_file = out / "cornell_sweep.json"
    lgps = json.loads(lgps_file.read_text()) if lgps_file.exists() else {}
    lgps_meta = lgps.pop("_meta", {})
    if "test_scenes" in lgps_meta:
        # Same seed and replicates must give cornell_sweep.py's own test scenes (its run, its data).
        meta["test_scenes_match_cornell_sweep_json"] = lgps_meta["test_scenes"] == meta["test_scenes"]
        print(f"test scenes match {lgps_file.name}: {meta['test_scenes_match_cornell_sweep_json']}", flush=True)
    (out / "baselines_sweep.json").write_text(json.dumps(payload, indent=1))
    methods = {m: v for m, v in payload.items() if m != "_meta"}
    plot({**lgps, **methods}, np.shape(meta["test_scenes"]), out / "baselines_sweep.png")
    return payload


def merge_folders(folders: list[Path], out: Path) -> dict:
    """Merges runs written side by side into separate ``--out`` folders into ``out``.

    Each folder holds some methods at some budgets (one GPU process per method and budget group);
    all must share seed, replicates, test scenes and label pool, and no (method, budget) may come
    twice. Timings, configs and machines are kept per folder (processes may have run concurrently, so
    their seconds overlap, or on different machines).
    """
    missing = [str(Path(f) / name) for f in folders for name in ("baselines_sweep.json", "baselines_predictions.jsonl")
               if not (Path(f) / name).exists()]
    if missing:
        raise SystemExit(f"--merge: no results at {missing}; expected the files a baselines_sweep.py --out writes")
    payloads = [json.loads((Path(f) / "baselines_sweep.json").read_text()) for f in folders]
    metas = [p.pop("_meta") for p in payloads]
    same = [k for k in _SAME_PROTOCOL if k != "budgets"]
    merged: dict[str, dict] = {}
    for folder, payload, meta in zip(folders, payloads, metas):
        differ = [k for k in same if meta.get(k) != metas[0].get(k)]
        if differ:
            raise SystemExit(f"--merge: {folder} differs from {folders[0]} in {differ}")
        for method, rows in payload.items():
            twice = sorted(set(rows) & set(merged.get(method, {})))
            if twice:
                raise SystemExit(f"--merge: {folder} repeats {method} at budgets {twice}")
            merged.setdefault(method, {}).update(rows)
    budgets = sorted({k for rows in merged.values() for k in rows}, key=lambda k: float("inf") if k == "all" else int(k))
    merged = {m: {k: rows[k] for k in budgets if k in rows} for m, rows in merged.items()}
    lines = [line for f in folders for line in (Path(f) / "baselines_predictions.jsonl").read_text().splitlines(True)]
    # Folders may come from different machines (a CPU and a GPU): each keeps its own.
    meta = {**{k: metas[0][k] for k in (*same, "draws_match_cornell_sweep")}, "budgets": budgets,
            "merged_from": {str(f): {k: m[k] for k in ("timings", "budgets", "configs", "machine")}
                            for f, m in zip(folders, metas)}}
    out.mkdir(parents=True, exist_ok=True)
    return write_results(out, {**merged, "_meta": meta}, lines)


if __name__ == "__main__":
    with bad_input_exits():
        main()
