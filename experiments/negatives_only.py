"""What should LGPS choose when the expert has only said what to avoid? Fits on negative labels alone.

    python -m experiments.cornell_sweep --budgets 0,10 --methods random --loop none \
        --save-problem PROBLEM.npz --out /tmp/sweep
    python -m experiments.negatives_only --problem PROBLEM.npz [--out OUT.json]

An expert may begin with negatives ("not there"), and an online session's first active query is
often answered "no". Each replicate of the problem (its test split) gets ``--draws`` draws of K
negative labels from its pool, for every K of ``--sizes``, each label with its copies, as the sweep
trains them. The same fits (``lgps_jax.sweep.run_scores``) are judged under every rule on the test
scenes' candidates:

    lcb 2          mean - 2 sd, the bound LGPS chooses by once it has a positive label
    probability    p(y = 1 | z), the paper's rule
    latent mean    the GP's mean of f
    LGPS           the fit's ``gp.selection_scores``, the library's choice
    random         a uniformly random candidate

Each rule is scored by how likely its choice is right (ties broken at random, as
``lgps_jax.select.choose`` breaks them). Per K: % of test scenes right, mean +- std over the
replicates' draws. Writes ``--out``
(``negatives_only.json``) and its plot.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import numpy as np

from experiments._common import REPO, bad_input_exits, finish_percent_plot, machine_info, output_folder
from experiments.selection_rules import gp_outputs_method
from lgps_jax import gp
from lgps_jax.stall import restart_on_cpu_stall
from lgps_jax.sweep import SweepProblem, candidate_correct, load_problem, run_scores

SIZES = (1, 2, 4, 8, 16)


def label_copies(problem: SweepProblem) -> int:
    """Training rows per label of ``problem`` (``lgps_jax.sweep.with_label_copies``; 1 without copies)."""
    drawn = problem.budget_size > 0
    if not drawn.any():
        raise ValueError("negatives_only: the problem draws no label at any budget; expected one with a budget > 0")
    rows = problem.label_mask.sum(-1)[drawn]
    copies = rows // problem.budget_size[drawn]
    if np.any(copies * problem.budget_size[drawn] != rows) or len(set(copies.tolist())) != 1:
        raise ValueError(f"negatives_only: draws of {problem.budget_size[drawn].tolist()} labels hold "
                         f"{rows.tolist()} rows; expected the same whole number of rows per label")
    return int(copies[0])


def negative_draws(problem: SweepProblem, sizes, draws: int, seed: int = 0) -> SweepProblem:
    """``problem`` with budgets ``sizes`` x ``draws``: each replicate's draws of K negative labels
    from its pool (every scene but its test scenes), each label with all its rows."""
    k = label_copies(problem)
    label_y, label_scene = problem.label_y[::k], problem.label_scene[::k]
    b_count, r_count = len(sizes) * draws, problem.test_scenes.shape[0]
    index = np.zeros((b_count, r_count, max(sizes) * k), problem.label_index.dtype)
    mask = np.zeros(index.shape, bool)
    for r in range(r_count):
        pool = np.nonzero((label_y < 0.5) & ~np.isin(label_scene, problem.test_scenes[r]))[0]
        if len(pool) < max(sizes):
            raise ValueError(f"negatives_only: replicate {r}'s pool has {len(pool)} negative labels; "
                             f"expected at least {max(sizes)}")
        rng = np.random.default_rng((seed, r))
        for d in range(draws):
            order = rng.permutation(pool)
            for i, size in enumerate(sizes):
                rows = (order[:size, None] * k + np.arange(k)).reshape(-1)
                index[i * draws + d, r, : len(rows)], mask[i * draws + d, r, : len(rows)] = rows, True
    budgets = np.repeat(np.asarray(sizes), draws)
    return dataclasses.replace(problem, budgets=budgets, label_index=index, label_mask=mask,
                               budget_size=np.repeat(budgets[:, None], r_count, axis=1))


def expected_correct(scores, correct, valid) -> np.ndarray:
    """``(..., T)``: how likely each scene's choice is right when ``lgps_jax.select.choose`` picks
    among ``scores (..., T, C)``: the best valid candidate, ties broken uniformly at random."""
    s = np.where(valid, scores, -np.inf)
    ties = valid & (s >= s.max(-1, keepdims=True))
    return (correct & ties).sum(-1) / np.maximum(ties.sum(-1), 1)


def judge(problem: SweepProblem, outputs, correct, sizes, draws: int) -> dict:
    """Per rule and K: mean / std / per-draw % of test scenes right, from ``outputs (B, R, T, C, 4)``
    (``experiments.selection_rules.gp_outputs_method``'s)."""
    prob, mean, sd, lgps = (outputs[..., i] for i in range(4))
    valid = np.broadcast_to(problem.cand_mask[problem.test_scenes], correct.shape)
    rules = {"lcb 2": mean - 2.0 * sd, "probability": prob, "latent mean": mean, "LGPS": lgps,
             "random": np.zeros_like(prob)}
    result = {}
    for name, scores in rules.items():
        right = expected_correct(scores, correct, valid)
        per_size = {}
        for i, size in enumerate(sizes):
            per_draw = right[i * draws: (i + 1) * draws].mean(-1).reshape(-1) * 100  # (draws x replicates,)
            per_size[str(size)] = {"mean": float(per_draw.mean()), "std": float(per_draw.std()),
                                   "scores": [float(x) for x in per_draw]}
        result[name] = per_size
    return result


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, r in result.items():
        keys = list(r)
        ax.errorbar(range(len(keys)), [r[k]["mean"] for k in keys], yerr=[r[k]["std"] for k in keys], marker="o",
                    ms=3, capsize=3, label=name, lw=2.5 if name == "LGPS" else 1.2, ls="--" if name == "random" else "-")
    ax.set_xticks(range(len(keys)), keys)
    finish_percent_plot(fig, ax, path, "negative labels (no positive)", "test scenes right (rectangle metric, %)",
                        "Fitted on negative labels alone: each rule's choice (Cornell folder 01)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problem", required=True, help="a problem written by cornell_sweep --save-problem")
    ap.add_argument("--sizes", default=",".join(map(str, SIZES)), help="numbers of negative labels")
    ap.add_argument("--draws", type=int, default=4, help="draws per size and replicate")
    ap.add_argument("--seed", type=int, default=0, help="seed of the draws and of the fits' keys")
    ap.add_argument("--out", default=str(REPO / "experiments" / "results" / "negatives_only.json"))
    args = ap.parse_args(argv)
    output_folder(Path(args.out).parent)

    sizes = [int(s) for s in args.sizes.split(",")]
    problem = negative_draws(load_problem(args.problem), sizes, args.draws, args.seed)
    outputs, openings = run_scores(gp_outputs_method(), problem, args.seed)
    result = judge(problem, outputs, candidate_correct(problem, openings), sizes, args.draws)
    for name, r in result.items():
        print(f"{name:12s} " + " ".join(f"{k}:{v['mean']:5.1f}+-{v['std']:4.1f}" for k, v in r.items()))
    out = Path(args.out)
    meta = {"problem": str(args.problem), "sizes": sizes, "draws": args.draws, "seed": args.seed,
            "replicates": int(problem.test_scenes.shape[0]), "gp_config": dataclasses.asdict(gp.GPConfig()),
            "machine": machine_info()}
    out.write_text(json.dumps({"rules": result, "_meta": meta}, indent=1))
    plot(result, out.with_suffix(".png"))


if __name__ == "__main__":
    with restart_on_cpu_stall(), bad_input_exits():
        main()
