"""Which rule should pick the grasp from the GP? Every candidate's scores of the sweep's own fits.

    python -m experiments.cornell_sweep --budgets 0,10,20,40,80,160,320,all --methods LGPS --loop none \
        --save-problem PROBLEM.npz --out /tmp/sweep
    python -m experiments.selection_rules --problem PROBLEM.npz [--seed S] [--out OUT.json]
    python -m experiments.selection_rules --pool OUT_1.json OUT_2.json ... --out POOLED.json

The paper chooses the candidate of highest predictive probability; this experiment found the lower
confidence bound ``lcb 2`` better, and it is now LGPS's default (``lgps_jax.gp.GPConfig.selection``).
With the same fits (``run_scores``: same problem, same keys as ``cornell_sweep``), this scores every
candidate of every test scene under the rectangle metric once and judges other rules on the same
choices' footing, each paired against the probability:

    probability    p(y = 1 | z), the paper's rule
    latent mean    the GP's mean of f, ignoring its variance
    lcb k          mean - k sd: prefer candidates the model is sure of
    ucb k          mean + k sd: prefer unexplored ones
    smoothed r     probability averaged over candidates within ~r px and ~0.3 rad (Gaussian
                   weights): a region of good grasps rather than one peak
    nearest positive code
                   the candidate whose code is nearest a positive label's (1-NN, no GP)

Budget 0 is left out (no labels: every rule ties). Per rule and budget: % of test scenes right,
mean +- std over replicates, and paired against the probability rule per (budget, replicate, test
scene), trials gained and lost with an exact sign test (``experiments.compare_predictions``'s). Writes
``--out`` (``selection_rules.json``) and its plot. ``--pool`` adds up runs on other seeds (other
splits and draws: their replicates are independent of each other's).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax.numpy as jnp
import numpy as np

from experiments._common import REPO, bad_input_exits, finish_percent_plot, machine_info, output_folder, sign_test_p
from lgps_jax import gp
from lgps_jax.metrics import angle_difference
from lgps_jax.stall import restart_on_cpu_stall
from lgps_jax.sweep import ALL, candidate_correct, load_problem, run_scores

LCB = (0.5, 1.0, 2.0)
SMOOTH_PX = (4.0, 8.0)
SMOOTH_RAD = 0.3


def gp_outputs_method(config: gp.GPConfig = gp.GPConfig()):
    """LGPS's fits (``lgps_jax.sweep.lgps_method``) returning ``(M, 4)`` per candidate: probability,
    mean, sd, and the key LGPS chooses by (``gp.selection_scores`` under ``config``)."""

    def method(codes, labels, openings, mask, test_codes, key):
        classifier = gp.fit(codes, labels, mask, key, config)
        opening = gp.fit_opening(codes, openings, mask & (labels > 0.5), classifier.q.model.prior.kernel, config)
        prob, mean, variance = gp.predict(classifier, test_codes)
        chosen_by = gp.selection_key(prob, mean, variance, classifier.positives, config)
        return jnp.stack([prob, mean, jnp.sqrt(variance), chosen_by], axis=-1), gp.predict_opening(opening, test_codes)

    return method


def smoothed(scores, poses, valid, radius: float, angle: float = SMOOTH_RAD):
    """``scores (..., C)`` averaged over each scene's candidates ``poses (..., C, 3)`` with Gaussian
    weights in distance (``radius`` px) and grasp-angle difference (mod pi, ``angle`` rad)."""
    d = np.linalg.norm(poses[..., :, None, :2] - poses[..., None, :, :2], axis=-1)
    dth = np.asarray(angle_difference(poses[..., :, None, 2], poses[..., None, :, 2]))
    w = np.exp(-0.5 * (d / radius) ** 2 - 0.5 * (dth / angle) ** 2) * valid[..., None, :]
    return np.einsum("...ij,...j->...i", w, scores) / np.maximum(w.sum(-1), 1e-12)


def nearest_positive(problem) -> np.ndarray:
    """``(B, R, T, C)`` minus the squared distance of each candidate's code to the nearest drawn positive's."""
    b_n, r_n = problem.label_index.shape[:2]
    t_n, c_n = problem.test_scenes.shape[1], problem.cand_codes.shape[1]
    out = np.full((b_n, r_n, t_n, c_n), -np.inf, np.float32)
    for b in range(b_n):
        for r in range(r_n):
            drawn = problem.label_index[b, r][problem.label_mask[b, r]]
            positives = problem.label_codes[drawn[problem.label_y[drawn] > 0.5]]
            if len(positives):
                codes = problem.cand_codes[problem.test_scenes[r]]  # (T, C, D)
                d2 = (codes ** 2).sum(-1)[..., None] - 2 * codes @ positives.T + (positives ** 2).sum(-1)
                out[b, r] = -d2.min(-1)
    return out


def rules(problem, outputs) -> dict[str, np.ndarray]:
    """Every rule's ``(B, R, T, C)`` scores from ``outputs (B, R, T, C, 4)`` (:func:`gp_outputs_method`'s)."""
    prob, mean, sd = outputs[..., 0], outputs[..., 1], outputs[..., 2]
    poses = problem.cand_poses[problem.test_scenes]
    valid = problem.cand_mask[problem.test_scenes]
    out = {"probability": prob, "latent mean": mean}
    out.update({f"lcb {k:g}": mean - k * sd for k in LCB})
    out["ucb 0.5"] = mean + 0.5 * sd
    out.update({f"smoothed {r:g} px": smoothed(prob, poses, valid, r) for r in SMOOTH_PX})
    out["nearest positive code"] = nearest_positive(problem)
    return out


def chosen_correct(scores, correct, valid) -> np.ndarray:
    """``(B, R, T)``: is each scene's highest-scoring valid candidate right?"""
    choice = np.where(valid, scores, -np.inf).argmax(-1)
    return np.take_along_axis(correct, choice[..., None], -1)[..., 0]


def judge(problem, outputs, correct) -> dict:
    """Per rule: per budget mean / std / per-replicate % and, against the probability rule, gained / lost / p."""
    valid = np.broadcast_to(problem.cand_mask[problem.test_scenes], correct.shape)
    picks = {name: chosen_correct(s, correct, valid) for name, s in rules(problem, outputs).items()}
    base = picks["probability"]
    keep = [b for b in range(len(problem.budgets)) if problem.budgets[b] != 0]
    result = {}
    for name, right in picks.items():
        per_budget = {}
        for b in keep:
            per_rep = right[b].mean(-1) * 100
            key = "all" if problem.budgets[b] == ALL else str(int(problem.budgets[b]))
            per_budget[key] = {"mean": float(per_rep.mean()), "std": float(per_rep.std()),
                               "scores": [float(x) for x in per_rep]}
        gained = int((right[keep] & ~base[keep]).sum())
        lost = int((~right[keep] & base[keep]).sum())
        result[name] = {"budgets": per_budget, "mean_over_budgets": float(right[keep].mean() * 100),
                        "gained": gained, "lost": lost,
                        "p": sign_test_p(gained, lost)}
    return result


def pool(results: list[dict]) -> dict:
    """Runs of :func:`judge` on independent problems as one: per rule and budget the replicates of all
    runs, and the paired counts summed."""
    pooled = {}
    for name in results[0]:
        runs = [r[name] for r in results]
        budgets = {}
        for key in runs[0]["budgets"]:
            scores = [x for run in runs for x in run["budgets"][key]["scores"]]
            budgets[key] = {"mean": float(np.mean(scores)), "std": float(np.std(scores)), "scores": scores}
        gained, lost = sum(run["gained"] for run in runs), sum(run["lost"] for run in runs)
        pooled[name] = {"budgets": budgets,
                        "mean_over_budgets": float(np.mean([b["mean"] for b in budgets.values()])),
                        "gained": gained, "lost": lost,
                        "p": sign_test_p(gained, lost)}
    return pooled


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for name, r in result.items():
        keys = list(r["budgets"])
        ax.plot(range(len(keys)), [r["budgets"][k]["mean"] for k in keys], marker="o", ms=3, label=name,
                lw=2.5 if name == "probability" else 1.2)
    ax.set_xticks(range(len(keys)), keys)
    finish_percent_plot(fig, ax, path, "number of labels", "test scenes right (rectangle metric, %)",
                        "Selection rules on the same LGPS fits (Cornell folder 01)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    source = ap.add_mutually_exclusive_group(required=True)
    source.add_argument("--problem", help="a problem written by cornell_sweep --save-problem")
    source.add_argument("--pool", nargs="+", help="pool the JSONs of runs on other seeds instead")
    ap.add_argument("--seed", type=int, default=0, help="the sweep's seed (its fit keys)")
    ap.add_argument("--out", default=str(REPO / "experiments" / "results" / "selection_rules.json"))
    args = ap.parse_args(argv)
    output_folder(Path(args.out).parent)

    if args.pool:
        runs = [json.loads(Path(f).read_text()) for f in args.pool]
        result = pool([run["rules"] for run in runs])
        meta = {"pooled": [run["_meta"] for run in runs]}
    else:
        problem = load_problem(args.problem)
        outputs, openings = run_scores(gp_outputs_method(), problem, args.seed)
        result = judge(problem, outputs, candidate_correct(problem, openings))
        meta = {"problem": str(args.problem), "seed": args.seed}
    for name, r in result.items():
        row = " ".join(f"{k}:{v['mean']:5.1f}" for k, v in r["budgets"].items())
        print(f"{name:22s} {row} | mean {r['mean_over_budgets']:5.1f}  +{r['gained']} -{r['lost']} (p {r['p']:.2g})")
    out = Path(args.out)
    out.write_text(json.dumps({"rules": result, "_meta": {**meta, "machine": machine_info()}}, indent=1))
    plot(result, out.with_suffix(".png"))


if __name__ == "__main__":
    with restart_on_cpu_stall(), bad_input_exits():
        main()
