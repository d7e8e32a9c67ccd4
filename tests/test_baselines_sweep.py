"""Merging baselines-sweep results that ran side by side (one GPU process per method and budgets)."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from experiments.baselines_sweep import (METHODS, STEPS, TINY_STEPS, make_configs, merge_folders, parse_dtypes,
                                        parse_steps)

TEST_SCENES = [[0, 4, 9], [1, 5, 8]]  # (R, T)


def write_run(folder, rows: dict, seed: int = 0, seconds: float = 1.0, device: str = "cuda:0"):
    """A ``baselines_sweep.py --out folder`` result: ``rows`` ``{method: {budget: mean}}``."""
    folder.mkdir()
    budgets = sorted({b for per in rows.values() for b in per})
    payload = {m: {b: {"mean": v, "std": 0.0, "scores": [v, v], "n_labels": [0 if b == "0" else 7] * 2}
                   for b, v in per.items()} for m, per in rows.items()}
    payload["_meta"] = {"seed": seed, "replicates": 2, "budgets": budgets, "tiny": False,
                        "test_scenes": TEST_SCENES, "n_labels": 40, "machine": {"devices": [device]},
                        "draws_match_cornell_sweep": True, "configs": {m: {} for m in rows},
                        "timings": {m: {"seconds": seconds} for m in rows}}
    (folder / "baselines_sweep.json").write_text(json.dumps(payload))
    lines = [json.dumps({"method": m, "budget": b, "replicate": r, "scene": str(s), "correct": v > 50}) + "\n"
             for m, per in rows.items() for b, v in per.items() for r in range(2) for s in TEST_SCENES[r]]
    (folder / "baselines_predictions.jsonl").write_text("".join(lines))
    return lines


def test_merge_joins_methods_and_budget_groups_in_budget_order(tmp_path):
    a = write_run(tmp_path / "a", {"GG-CNN": {"320": 40.0, "0": 4.0}})
    b = write_run(tmp_path / "b", {"GG-CNN": {"all": 48.0, "10": 8.0}}, seconds=3.0)
    c = write_run(tmp_path / "c", {"Ours-CNN": {"0": 30.0, "10": 50.0}}, device="cpu")
    out = tmp_path / "merged"
    merged = merge_folders([tmp_path / "a", tmp_path / "b", tmp_path / "c"], out)

    assert list(merged["GG-CNN"]) == ["0", "10", "320", "all"]
    assert [r["mean"] for r in merged["GG-CNN"].values()] == [4.0, 8.0, 40.0, 48.0]
    assert merged["Ours-CNN"]["10"]["mean"] == 50.0
    assert merged["_meta"]["budgets"] == ["0", "10", "320", "all"]
    assert merged["_meta"]["merged_from"][str(tmp_path / "b")]["timings"] == {"GG-CNN": {"seconds": 3.0}}
    assert [f["machine"]["devices"] for f in merged["_meta"]["merged_from"].values()] == [["cuda:0"]] * 2 + [["cpu"]]
    assert json.loads((out / "baselines_sweep.json").read_text()) == merged
    assert sorted((out / "baselines_predictions.jsonl").read_text().splitlines(True)) == sorted(a + b + c)
    assert (out / "baselines_sweep.png").stat().st_size > 10_000


def test_merge_refuses_repeated_budgets_and_other_protocols(tmp_path):
    write_run(tmp_path / "a", {"GG-CNN": {"10": 8.0}})
    write_run(tmp_path / "b", {"GG-CNN": {"10": 9.0, "20": 12.0}})
    write_run(tmp_path / "c", {"GR-ConvNet": {"10": 9.0}}, seed=1)
    with pytest.raises(SystemExit, match=r"repeats GG-CNN at budgets \['10'\]"):
        merge_folders([tmp_path / "a", tmp_path / "b"], tmp_path / "out")
    with pytest.raises(SystemExit, match=r"differs from .*a in \['seed'\]"):
        merge_folders([tmp_path / "a", tmp_path / "c"], tmp_path / "out")
    (tmp_path / "d").mkdir()
    with pytest.raises(SystemExit, match=r"no results at \[.*d/baselines_sweep.json"):
        merge_folders([tmp_path / "a", tmp_path / "d"], tmp_path / "out")


def test_steps_name_any_network_and_only_typos_fail():
    # One --steps string serves a queue of GG-CNN and GR-ConvNet jobs, each job one method.
    text = "GG-CNN=10000,GR-ConvNet=5000"
    assert parse_steps(text, ["GG-CNN"], tiny=False) == {"GG-CNN": 10000}
    assert parse_steps(text, ["GR-ConvNet", "Ours-CNN"], tiny=False) == {"GR-ConvNet": 5000, "Ours-CNN": STEPS["Ours-CNN"]}
    assert parse_steps(None, ["GG-CNN"], tiny=True) == {"GG-CNN": TINY_STEPS}
    assert parse_steps("300", ["GG-CNN", "Ours-CNN"], tiny=False) == {"GG-CNN": 300, "Ours-CNN": 300}
    with pytest.raises(SystemExit, match="unknown method 'GG-CCN'"):
        parse_steps("GG-CCN=100", ["GG-CNN"], tiny=False)
    assert parse_dtypes("GR-ConvNet=bfloat16", ["GG-CNN", "GR-ConvNet"]) == {"GG-CNN": "float32", "GR-ConvNet": "bfloat16"}
    with pytest.raises(SystemExit, match="expected float32 or bfloat16"):
        parse_dtypes("GR-ConvNet=fp16", ["GR-ConvNet"])


def test_the_committed_sim_sweep_carries_the_committed_baseline_jobs(tmp_path):
    """sim_sweep.json's GG-CNN and GR-ConvNet rows are the merge of the job folders committed beside it."""
    results = Path(__file__).resolve().parents[1] / "experiments" / "results"
    merged = merge_folders(sorted((results / "sim_baselines_jobs").glob("bs_*")), tmp_path / "merged")
    sweep = json.loads((results / "sim_sweep.json").read_text())
    predictions = [json.loads(line) for line in (results / "sim_predictions.jsonl").read_text().splitlines()]
    n_predictions = np.size(sweep["_meta"]["test_scenes"])  # replicates x test scenes
    for method in ("GG-CNN", "GR-ConvNet"):
        assert list(sweep[method]) == list(merged[method])
        for budget, row in merged[method].items():
            assert sweep[method][budget]["scores"] == row["scores"]
            assert sweep[method][budget]["n_labels"] == sweep["LGPS"][budget]["n_labels"]
            assert sum(p["method"] == method and p["budget"] == budget for p in predictions) == n_predictions


def test_script_defaults_are_the_committed_sweep_s_protocol():
    """``baselines_sweep.py`` run without step or patience flags trains as every committed job did
    (a job at budget 0 trains nothing, so its configuration is not the protocol)."""
    defaults = make_configs(METHODS, parse_steps(None, METHODS, tiny=False), tiny=False, vmap=False)
    results = Path(__file__).resolve().parents[1] / "experiments" / "results"
    jobs = sorted(results.glob("*baselines_jobs/bs_*/baselines_sweep.json"))
    checked = 0
    for job in jobs:
        meta = json.loads(job.read_text())["_meta"]
        if meta["budgets"] == ["0"]:
            continue
        for method, recorded in meta["configs"].items():
            expected = json.loads(json.dumps(dataclasses.asdict(defaults[method]), default=str))
            if "compute_dtype" in expected:  # jobs written before the field existed ran float32
                recorded = {"compute_dtype": "float32", **recorded}
            assert recorded == expected, (job, method)
            checked += 1
    assert checked >= 29  # Cornell: GG-CNN 7, GR-ConvNet 7, Ours-CNN 7; the simulated set: GG-CNN 4, GR-ConvNet 4
