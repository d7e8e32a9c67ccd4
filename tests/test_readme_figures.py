"""The result tables of the README and of ``experiments/RESULTS.md`` are the committed results' numbers.

Each table row whose method is a key of a committed results JSON must show that method's
``mean +- std`` (and, on the simulated set, its part-rule mean) at every budget, as the scripts
round them; a rerun that changes a result without the README, or an edit of the README alone, fails
here. Rows for variants kept in other files (e.g. "LGPS, labels alone") are not checked.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from experiments._common import sign_test_p

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
RESULTS = REPO / "experiments" / "results"
# The README's headline tables and the full record's copies of them.
DOCUMENTS = {"README.md": README, "experiments/RESULTS.md": (REPO / "experiments" / "RESULTS.md").read_text()}
# The same with every run of whitespace as one space: a quoted figure may break across lines.
FLAT = {name: " ".join(text.split()) for name, text in DOCUMENTS.items()}
# The full record, where the README's accounts of the missed targets, the sweep's speed and its
# variants stand in full (the README keeps short versions, checked by test_the_readme_summaries_*).
RECORD = FLAT["experiments/RESULTS.md"]


def _load(path: str) -> dict:
    """A committed results JSON, by its path under ``experiments/results``."""
    return json.loads((RESULTS / path).read_text())


def _tables(header_start: str, text: str = README) -> list[list[list[str]]]:
    """Every markdown table of ``text`` whose header row starts with ``header_start``, as rows of
    stripped cells (header first, the separator row dropped)."""
    tables, current = [], None
    for line in text.splitlines():
        line = line.strip()
        if not line.startswith("|"):
            current = None
            continue
        cells = [c.strip().strip("*").strip() for c in line.strip("|").split("|")]
        if current is None:
            if not line.startswith(header_start):
                continue
            current = [cells]
            tables.append(current)
        elif not set(line) <= set("|- "):
            current.append(cells)
    return tables


def _cell(row: dict) -> str:
    return f"{row['mean']:.1f} +- {row['std']:.1f}"


def _budget(header: str) -> str:
    """``"all (~575)"`` -> ``"all"``, ``"24 labels"`` -> ``"24"``."""
    return header.split()[0]


def _check(tables, summaries, cell) -> int:
    checked = 0
    for table in tables:
        budgets = [_budget(h) for h in table[0][1:]]
        for method, *cells in table[1:]:
            summary = next((s[method] for s in summaries if method in s), None)
            if summary is None:
                continue
            for budget, shown in zip(budgets, cells):
                if shown == "not run":
                    assert budget not in summary, f"README: {method} @{budget} 'not run', results have it"
                    continue
                assert shown == cell(summary[budget]), f"README: {method} @{budget} shows {shown!r}"
                checked += 1
    return checked


@pytest.mark.parametrize("document", DOCUMENTS)
def test_cornell_tables_match_the_committed_sweeps(document):
    tables = _tables("| method | 0 | 10 | 20 | 40 | 80 | 160 | 320 | all", DOCUMENTS[document])
    assert len(tables) == 2  # the LGPS sweep and the baselines
    summaries = [_load(f) for f in ("cornell_sweep.json", "baselines_sweep.json")]
    former = _load("implicit_negatives/former_default_table_sweep.json")
    summaries.append({"LGPS without implicit negatives": former["LGPS"]})
    m128 = _load("m128/cornell_sweep.json")
    assert m128["_meta"]["gp_config"]["num_inducing"] == 128
    summaries.append({"LGPS at 128 inducing points (the default before 2026-12-25)": m128["LGPS"]})
    # LGPS, Ours-LR and random in both tables; the two former defaults' rows in the first; Ours-CNN,
    # GG-CNN and GR-ConvNet in the second.
    assert _check(tables, summaries, _cell) == (3 + 2 + 6) * 8


@pytest.mark.parametrize("document", DOCUMENTS)
def test_simulated_set_table_matches_the_committed_sweep(document):
    tables = _tables("| method | 4 labels | 24 labels | 96 labels | all labels", DOCUMENTS[document])
    assert len(tables) == 1
    summary = _load("sim_sweep.json")
    checked = _check(tables, [summary], lambda row: f"{_cell(row)} / {row['part_rule_mean']:.1f}")
    assert checked == 5 * 4


@pytest.mark.parametrize("shown", ["86.5 +- 4.8", "not run"])
def test_a_stale_cell_fails_the_check(shown):
    text = "| method | 10 | all (~575) |\n| --- | --- | --- |\n| LGPS | **80.8 +- 5.9** | " + shown + " |\n"
    summary = {"LGPS": {"10": {"mean": 80.8, "std": 5.9}, "all": {"mean": 86.4, "std": 4.800000000000001}}}
    fresh = text.replace(shown, "86.4 +- 4.8")
    assert _check(_tables("| method | 10", fresh), [summary], _cell) == 2
    with pytest.raises(AssertionError, match="LGPS @all"):
        _check(_tables("| method | 10", text), [summary], _cell)


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_checked_method_has_a_row(document):
    text = DOCUMENTS[document]
    rows = {row[0] for table in _tables("| method | 0 | 10 |", text) for row in table[1:]}
    assert {"LGPS", "Ours-LR", "random", "Ours-CNN", "GG-CNN", "GR-ConvNet"} <= rows
    assert re.search(r"\| GR-ConvNet \|.*not run", text) is None  # every cell of the baselines has run


def test_the_headline_table_is_the_committed_results():
    (table,) = _tables("| | lgps_jax | reference")
    shown = {row[0]: row[1] for row in table[1:]}
    full, baselines, sim = _load("cornell_full_sweep.json"), _load("baselines_sweep.json"), _load("sim_sweep.json")
    online = {kind: _load(f"{name}.json")["_meta"]["target_80"] for kind, name in (("Cornell", "online"),
                                                                                  ("simulated", "online_sim"))}
    ratio = _load("cornell_sweep.json")["_meta"]["timings"]["LGPS"]["speedup"]
    table_run = _load("robot_table.json")
    hammer = [_load(name) for name in ("hammer.json", "hammer_seed100.json")]
    views = hammer[0]["views"]
    physics = _load("gpu/bench_physics_both.json")
    select_gpu = _load("gpu/bench_select_gpu.json")
    select, select_card = {"CPU": _load("bench_select_cpu.json")["stages"], "GPU": select_gpu["stages"]}, _card(select_gpu)
    preferred = [p for run in hammer for p in run["lgps"]["preferred"]]
    expected = {
        "Cornell, LGPS, test scenes right @20 labels": f"{full['LGPS']['20']['mean']:.1f} %",
        "Cornell, LGPS @70 labels": f"{full['LGPS']['70']['mean']:.1f} %",
        "Cornell, LGPS @340 labels": f"{full['LGPS']['340']['mean']:.1f} %",
        "Cornell, 0 labels (a random candidate)": f"{full['LGPS']['0']['mean']:.1f} %",
        "GR-ConvNet / GG-CNN on the same 80 labels":
            f"{baselines['GR-ConvNet']['80']['mean']:.1f} / {baselines['GG-CNN']['80']['mean']:.1f} %",
        "label-budget sweep: one vmapped call vs a loop of fits": f"{ratio:.2f}x CPU",
        "online: labels to the offline 80 % level, corrections vs random": ", ".join(
            f"{t['corrections']:.0f} vs {t['offline_labels']:.0f} ({kind})" for kind, t in online.items()),
        "simulated set, LGPS @24 / @96 labels":
            f"{sim['LGPS']['24']['mean']:.1f} / {sim['LGPS']['96']['mean']:.1f} %",
        "simulated robot table: rule matched / object lifted":
            f"{table_run['match_pct']:.0f} / {table_run['lifted_pct']:.1f} %",
        "simulated hammer: preferred part chosen":
            f"{views} / {views} in {preferred.count(views)} of {len(preferred)} trials",
        "a scene's patches + codes": f"{_ms(select['CPU']['extract_encode']['median_s'])} ms CPU, "
                                     f"{_ms(select['GPU']['extract_encode']['median_s'])} ms {select_card}",
        "GP query -> grasp": f"{_ms(select['CPU']['query']['median_s'])} ms CPU, "
                             f"{_ms(select['GPU']['query']['median_s'])} ms {select_card}",
        "256 grasps executed in MJX":
            f"{physics['mjx']['seconds']:.2f} s {_card(physics)},"
            f" the {physics['steps_per_grasp']}-step plan",
    }
    for row, cell in expected.items():
        assert shown[row] == cell or shown[row].startswith(cell + ","), f"README at a glance, {row}: {shown[row]!r}"
    former = _load("implicit_negatives/former_default_every_budget_sweep.json")["LGPS"]["340"]["mean"]
    assert shown["Cornell, LGPS @340 labels"].endswith(f", {former:.1f} % without implicit negatives")
    ratios = ", ".join(f"{t['corrections_ratio']:.2f}" for t in online.values())
    assert f"**missed** ({ratios})" in dict((r[0], r[3]) for r in table[1:])[
        "online: labels to the offline 80 % level, corrections vs random"]


def _card(run: dict) -> str:
    """The GPU a run's JSON names, as the documents write it: "NVIDIA H100 80GB HBM3" -> "H100"."""
    return run["machine"]["devices"][0].split()[1]


def _ms(seconds: float) -> str:
    """A per-scene time as the selection tables round it: whole ms from 100 ms, else 0.1 ms (0.01 under 1 ms)."""
    ms = seconds * 1e3
    return f"{ms:,.0f}" if ms >= 100 else f"{ms:.1f}" if ms >= 1 else f"{ms:.2f}"


def _times(ratio: float) -> str:
    return f"{ratio:.0f}x" if ratio >= 10 else f"{ratio:.1f}x"


SELECTION_ROWS = {"candidate generator (OpenCV, host)": "generate", "`make_image7`": "image7",
                  "patches + codes (jit + vmap)": "extract_encode",
                  "GP query -> choice -> opening -> height (jit)": "query",
                  "the two as `select` runs them (one compiled call)": "select_arrays"}


@pytest.mark.parametrize("document", DOCUMENTS)
def test_the_selection_table_quotes_both_bench_select_runs(document):
    runs = {"CPU": _load("bench_select_cpu.json"),
            "GPU": _load("gpu/bench_select_gpu.json")}
    card = _card(runs["GPU"])
    (table,) = _tables("| stage | CPU, median (max) per scene", DOCUMENTS[document])
    assert table[0][2] == f"{card}, median (max)"
    rows = {row[0]: row for row in table[1:]}
    assert set(rows) == set(SELECTION_ROWS)
    for row, stage in SELECTION_ROWS.items():
        for column, run in enumerate(runs.values(), start=1):
            times = run["stages"][stage]
            assert rows[row][column] == f"{_ms(times['median_s'])} ms ({_ms(times['max_s'])})", f"{document}, {row}"
    cpu, gpu = (run["ratios"] for run in runs.values())
    stages = {name: run["stages"] for name, run in runs.items()}
    assert (f"2 s: {_times(cpu['reference_extract_encode_over_ours'])} under on the CPU, "
            f"{_times(gpu['reference_extract_encode_over_ours'])} under on the {card}") in rows["patches + codes (jit + vmap)"][3]
    assert (f"{_ms(stages['CPU']['extract_encode_cv2_loop']['median_s'])} ms on the CPU "
            f"({_times(cpu['cv2_loop_over_ours_extract_encode'])} slower), "
            f"{_ms(stages['GPU']['extract_encode_cv2_loop']['median_s'])} ms on the {card} "
            f"({_times(gpu['cv2_loop_over_ours_extract_encode'])} slower)") in rows["patches + codes (jit + vmap)"][3]
    query = rows["GP query -> choice -> opening -> height (jit)"][3]
    assert (f"0.06 s: {_times(cpu['reference_query_over_ours'])} under on the CPU, "
            f"{_times(gpu['reference_query_over_ours'])} under on the {card}") in query
    assert (f"{_ms(stages['CPU']['query_eager']['median_s'])} ms ({_times(cpu['eager_over_jit_query'])} slower), "
            f"{_ms(stages['GPU']['query_eager']['median_s'])} ms ({_times(gpu['eager_over_jit_query'])} slower)") in query
    share = stages["GPU"]["generate"]["median_s"] / sum(stages["GPU"][k]["median_s"] for k in ("generate", "image7", "select_arrays"))
    assert re.search(rf"the host's OpenCV segmentation (\(the generator\) )?is {100 * share:.0f} % of", FLAT[document])
    assert all(run["generator_background_model"] for run in runs.values())  # "both machines run it with the MOG2 cue"
    assert all(scene["same_choice"] for run in runs.values() for scene in run["per_scene"])


@pytest.mark.parametrize("name", [f"sweep_{vae}_seed{seed}.json" for vae, seed in (
    ("b0.25", 0), ("b4", 0), ("b1_committed", 0), ("b0.25", 5), ("b1_committed", 5), ("b0.25", 10), ("b1_committed", 10))])
def test_the_beta_comparison_quotes_its_sweeps(name):
    means = _load(f"vae_beta/{name}")["LGPS"]
    quoted = " / ".join(f"{means[b]['mean']:.1f}" for b in ("10", "20", "40", "80", "160", "320", "340", "all")) + " %"
    text = RECORD
    assert quoted in text, f"RESULTS.md does not quote {name}: {quoted}"


@pytest.mark.parametrize("name, field, value, lead", [
    ("ls0.25", "lengthscale", 0.25, "0.25 gives"), ("ls0.5", "lengthscale", 0.5, "0.5 gives"),
    ("ls2.0", "lengthscale", 2.0, "2.0 gives"), ("ard", "hyperparameters", "ard", "(`--hyperparameters ard`) give"),
    ("ind64", "num_inducing", 64, "(`--inducing 64`)"), ("steps50", "steps", 50, "(`--gp-steps 50`)")])
def test_the_gp_ablations_quote_their_sweeps(name, field, value, lead):
    run = _load(f"gp_ablations/{name}_sweep.json")
    assert run["_meta"]["gp_config"][field] == value
    means = [run["LGPS"][b]["mean"] for b in ("10", "20", "40", "80", "160", "320", "all")]
    quoted = f"{lead} " + " / ".join(f"{m:.1f}" for m in means) + f" % ({sum(means) / 7:.1f} %)"
    assert quoted in RECORD, quoted


def test_the_elbo_predictive_comparison_quotes_its_sweep():
    timings = _load("elbo_predictive/elbo_predictive_sweep.json")["_meta"]["timings"]
    q, g = timings["LGPS-quadratic"], timings["LGPS"]
    faster = f"{g['sweep_seconds'] / q['sweep_seconds']:.1f}x faster vmapped"
    looped = f"{g['loop_seconds'] / q['loop_seconds']:.1f}x looped"
    assert (f"takes {q['sweep_seconds']:.1f} s vmapped and {q['loop_seconds']:.1f} s looped with the quadratic "
            f"form, against {g['sweep_seconds']:.1f} s and {g['loop_seconds']:.1f} s with gpjax's: {faster}, "
            f"{looped}") in RECORD
    assert f"({q['speedup']:.2f}x and {g['speedup']:.2f}x)" in RECORD  # loop / vmapped of each
    assert f"runs the CPU sweep {faster} and {looped}" in RECORD


FLOAT32 = RESULTS / "gpu_float32"  # the H100 runs of the present code: every GP product at full float32


def _timings(path: Path) -> dict:
    """A GPU sweep's ``timings``, checked to be an H100's with compilation excluded."""
    meta = json.loads(path.read_text())["_meta"]
    assert "H100" in meta["machine"]["devices"][0]
    assert not any(t["includes_compile"] for t in meta["timings"].values())
    return meta["timings"]


def _every_budget(folder: Path) -> tuple[dict, dict]:
    """The timings of gpjax's and the quadratic form in an every-budget GPU run (one file each)."""
    return tuple(_timings(folder / f"full_{m}_gpu_sweep.json")[m] for m in ("LGPS", "LGPS-quadratic"))


def test_the_elbo_predictive_gpu_comparison_quotes_its_h100_run():
    h100 = RESULTS / "elbo_predictive" / "h100"
    timings = _timings(h100 / "elbo_predictive_gpu_sweep.json")
    q, g = timings["LGPS-quadratic"], timings["LGPS"]
    assert (f"takes {q['sweep_seconds']:.2f} s vmapped and {q['loop_seconds']:.2f} s looped with the quadratic form "
            f"({q['speedup']:.1f}x), against {g['sweep_seconds']:.2f} s and {g['loop_seconds']:.2f} s with gpjax's "
            f"({g['speedup']:.1f}x): the vmapped call {g['sweep_seconds'] / q['sweep_seconds']:.1f}x faster") in RECORD
    paired = json.loads((h100 / "paired.json").read_text())["methods"]["LGPS"]
    assert f"gets none right that gpjax's gets wrong and {paired['lost']} the other way round" in RECORD
    assert paired["gained"] == 0
    fits = {e: json.loads((h100 / f"batching_gpu{s}.json").read_text())["fits"] for e, s in
            (("gpjax", ""), ("quadratic", "_quadratic"))}
    q_fits, g_fits = fits["quadratic"], fits["gpjax"]
    assert (f"batch {q_fits['gain']:.1f}x instead of {g_fits['gain']:.1f}x (a step of all 40 in "
            f"{q_fits['vmapped_step_ms']:.2f} ms against {g_fits['vmapped_step_ms']:.2f} ms") in RECORD


def test_the_every_budget_gpu_timings_are_quoted():
    g, q = _every_budget(RESULTS / "elbo_predictive" / "h100_every_budget")
    assert g["fits"] == q["fits"] == 290
    assert (f"LGPS takes {g['sweep_seconds']:.2f} s vmapped against {g['loop_seconds']:.2f} s looped "
            f"({g['speedup']:.1f}x) and LGPS-quadratic {q['sweep_seconds']:.2f} s against {q['loop_seconds']:.2f} s "
            f"({q['speedup']:.1f}x)") in RECORD
    assert (f"picks the same grasp in {g['loop_same_grasp']:,} (gpjax's form) and {q['loop_same_grasp']:,} "
            f"(quadratic)") in RECORD
    differ = [t["loop_right_sweep_wrong"] + t["sweep_right_loop_wrong"] for t in (g, q)]
    assert f"correctness in {differ[0]} and {differ[1]} choices" in RECORD


def _paired(name: str) -> dict:
    return json.loads((FLOAT32 / name).read_text())["methods"]


def test_the_summary_of_the_full_float32_gpu_runs_is_quoted():
    table = _timings(FLOAT32 / "table" / "table_sweep.json")
    g, q = table["LGPS"], table["LGPS-quadratic"]
    every_g, every_q = _every_budget(FLOAT32 / "every_budget")
    batching = json.loads((FLOAT32 / "table" / "batching_gpu.json").read_text())
    fits, product = batching["fits"], batching["pieces"]["product (M, M) x (M, N)"]
    cpu = _paired("table/paired_cpu_gpu.json")["LGPS"]
    assert (f"on the H100 it makes the vmapped call {g['sweep_seconds'] / q['sweep_seconds']:.1f}x faster and the "
            f"ratio {q['speedup']:.1f}x, against {g['speedup']:.1f}x") in RECORD
    assert (f"ratio is {every_g['speedup']:.1f}x with gpjax's form and "
            f"{every_q['speedup']:.1f}x with the quadratic one") in RECORD
    assert (f"({fits['loop_step_ms']:.2f} ms on the H100), and batching 40 fits makes a step "
            f"{fits['gain']:.1f}x faster") in RECORD
    needed = 40 * fits["loop_step_ms"] / 20  # a step of the 40 fits at 20x the loop's
    assert (f"{product['batch_ms']:.2f} ms for 40 on the H100 at full float32, the six take "
            f"{6 * product['batch_ms']:.1f} ms, where 20x needs the whole step of the 40 in {needed:.2f} ms") in RECORD
    assert (f"an H100 {g['sweep_seconds']:.2f} s against {g['loop_seconds']:.2f} s ({g['speedup']:.1f}x; the GPU "
            "figures below are of that run") in RECORD
    assert (f"chooses the CPU's grasp in {cpu['same_grasp']} of the 1,000 LGPS choices and changes the "
            f"correctness of one") in RECORD and cpu["gained"] + cpu["lost"] == 1


def test_the_full_float32_gpu_runs_are_quoted_in_the_record():
    cpu, tf32 = _paired("table/paired_cpu_gpu.json")["LGPS"], _paired("table/paired_cpu_tf32gpu.json")["LGPS"]
    assert (f"{cpu['same_grasp']} are the CPU's grasp and {cpu['gained'] + cpu['lost']} changes correctness "
            f"({cpu['gained']} gained, {cpu['lost']} lost") in RECORD
    assert f"the run with TF32 had {tf32['same_grasp']} and {tf32['gained'] + tf32['lost']}" in RECORD
    change, forms = _paired("every_budget/paired_tf32_float32_LGPS.json")["LGPS"], _paired("every_budget/paired_forms.json")["LGPS"]
    assert (f"full float32 against TF32 chooses the same grasp in {change['same_grasp']:,} of 7,250 choices and gains "
            f"{change['gained']} and loses {change['lost']} (p = {change['sign_test_p']:.2f}") in RECORD
    assert f"quadratic form against gpjax's there: {forms['gained']} gained, {forms['lost']} lost (p = {forms['sign_test_p']:.2f}" in RECORD
    g, q = _every_budget(FLOAT32 / "every_budget")
    assert (f"pick the same grasp in {g['loop_same_grasp']:,} of 7,250 choices and differ in correctness in "
            f"{g['loop_right_sweep_wrong'] + g['sweep_right_loop_wrong']} ({g['loop_right_sweep_wrong']} / "
            f"{g['sweep_right_loop_wrong']})") in RECORD
    assert (f"The quadratic form keeps its {q['loop_same_grasp']:,} and "
            f"{q['loop_right_sweep_wrong'] + q['sweep_right_loop_wrong']}") in RECORD
    table = _timings(FLOAT32 / "table" / "table_sweep.json")
    tg, tq = table["LGPS"], table["LGPS-quadratic"]
    assert (f"the table sweep takes {tg['sweep_seconds']:.2f} s vmapped and {tg['loop_seconds']:.2f} s looped with "
            f"gpjax's form ({tg['speedup']:.1f}x, as before) and {tq['sweep_seconds']:.2f} s and "
            f"{tq['loop_seconds']:.2f} s with the quadratic one ({tq['speedup']:.1f}x); the every-budget sweep "
            f"{g['sweep_seconds']:.2f} s and {g['loop_seconds']:.2f} s ({g['speedup']:.1f}x) and "
            f"{q['sweep_seconds']:.2f} s and {q['loop_seconds']:.2f} s ({q['speedup']:.1f}x)") in RECORD
    fits = {s: json.loads((FLOAT32 / "table" / f"batching_gpu{s}.json").read_text())["fits"] for s in ("", "_quadratic")}
    assert (f"batch {fits['']['gain']:.1f}x (a step of all 40 in {fits['']['vmapped_step_ms']:.2f} ms) and "
            f"{fits['_quadratic']['gain']:.1f}x ({fits['_quadratic']['vmapped_step_ms']:.2f} ms), at "
            f"{fits['']['loop_step_ms']:.2f} and {fits['_quadratic']['loop_step_ms']:.2f} ms per fit-step") in RECORD
    det, default = _paired("deterministic/paired_det1_det2.json"), _paired("deterministic/paired_default_det1.json")
    assert all(det[m]["same_grasp"] == det[m]["trials"] == 1000 for m in ("LGPS", "LGPS-quadratic"))
    assert (f"against the default flags {default['LGPS']['same_grasp']} (gpjax's form) and "
            f"{default['LGPS-quadratic']['same_grasp']} (quadratic)") in RECORD


def test_the_mjx_precision_comparison_is_quoted():
    runs = {p: json.loads((FLOAT32 / "physics" / f"bench_physics_both_{p}.json").read_text()) for p in ("default", "highest")}
    assert all("H100" in r["machine"]["devices"][0] and r["batch"] == 256 for r in runs.values())
    d, h = runs["default"], runs["highest"]
    assert (f"takes {h['mjx']['seconds']:.2f} s against {d['mjx']['seconds']:.2f} s, agrees on the same "
            f"{round(h['outcome_agreement'] * 256)} outcomes, and keeps the arm within "
            f"{h['max_abs_qpos_diff_arm']:.4f} rad against {d['max_abs_qpos_diff_arm']:.4f}") in RECORD
    assert h["outcome_agreement"] == d["outcome_agreement"]


FRESH = RESULTS / "implicit_negatives" / "fresh_splits"  # split seeds 30-59, with and without them
FRESH_SEEDS, FRESH_BUDGETS = (30, 35, 40, 45, 50, 55), ("10", "20", "40", "80", "160", "320", "all")


def _fresh_means() -> tuple[np.ndarray, np.ndarray]:
    """LGPS's mean scores ``(groups, budgets)`` on the fresh splits without and with implicit negatives."""
    return tuple(np.array([[json.loads((FRESH / f"s{s}_n{n}_sweep.json").read_text())["LGPS"][b]["mean"]
                            for b in FRESH_BUDGETS] for s in FRESH_SEEDS]) for n in (0, 10))


def _short_p(p: float) -> str:
    """A p-value as the documents write small ones: 6e-5, not 6e-05."""
    mantissa, exponent = f"{p:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def test_the_implicit_negatives_fresh_splits_are_quoted():
    seeds, budgets, (off, on) = FRESH_SEEDS, FRESH_BUDGETS, _fresh_means()
    paired = [json.loads((FRESH / f"paired_s{s}.json").read_text())["methods"]["LGPS"] for s in seeds]

    def counts(keep):
        return tuple(sum(p["per_budget"][b][k] for p in paired for b in keep) for k in ("gained", "lost"))

    few, many = counts(budgets[:3]), counts(budgets[3:])
    gained, lost = (sum(p[k] for p in paired) for k in ("gained", "lost"))
    assert f"it scores {on.mean():.1f} % against {off.mean():.1f} % over budgets 10 ... all" in RECORD
    assert (f"and {on[:, 5].mean():.1f} / {on[:, 6].mean():.1f} % against {off[:, 5].mean():.1f} / "
            f"{off[:, 6].mean():.1f} % at 320 / all labels") in RECORD
    assert f"paired, {many[0]} choices gained and {many[1]} lost from 80 labels on, {few[0]} / {few[1]} below" in RECORD
    groups = " / ".join(f"{v:.1f}" for v in on.mean(1)) + " % against " + " / ".join(f"{v:.1f}" for v in off.mean(1))
    assert f"Mean over budgets 10 ... all: {on.mean():.1f} % against {off.mean():.1f} %. Per group: {groups} %" in RECORD
    assert (f"Paired: {gained} choices gained and {lost} lost (p = {_short_p(sign_test_p(gained, lost))}; per group "
            + ", ".join(f"{p['gained']} / {p['lost']}" for p in paired)) in RECORD
    assert (f"Up to 40 labels {few[0]} / {few[1]} (p = {sign_test_p(*few):.2f}), from 80 labels on "
            f"{many[0]} / {many[1]} (p = {_short_p(sign_test_p(*many))})") in RECORD


def test_the_encoder_precision_check_is_quoted():
    gpu = _load("gpu/encoder_precision_gpu.json")
    cpu = _load("encoder_precision_cpu.json")
    assert gpu["scenes"] == cpu["scenes"] and gpu["codes"] == cpu["codes"]
    assert cpu["default_vs_highest"]["max_row_distance"] == 0.0  # the CPU computes float32 in full
    card, tf32, full = _card(gpu["_meta"]), gpu["default_vs_highest"], gpu["highest_vs_reference"]
    assert (f"moves a candidate's code by at most {tf32['max_row_distance']:.4f}, where two candidates' codes lie "
            f"{gpu['mean_pairwise_distance']:.1f} apart on average (`python -m experiments.encoder_precision`, {card})"
            ) in FLAT["README.md"]
    assert (f"On the {gpu['codes']:,} candidates of {len(gpu['scenes'])} Cornell scenes (every 13th) TF32 moves a code "
            f"value by at most {tf32['max_abs']:.4f} (RMS {tf32['rms']:.5f}), and a candidate's code by at most "
            f"{tf32['max_row_distance']:.4f} (median {tf32['median_row_distance']:.4f}). Two candidates' codes lie "
            f"{gpu['mean_pairwise_distance']:.1f} apart on average") in RECORD
    assert f"At full float32 the {card}'s codes are the CPU's to within {full['max_abs']:.6f}" in RECORD
    seconds = gpu["seconds"]
    assert (f"take {1e3 * seconds['default']:.1f} ms to encode in TF32 and {1e3 * seconds['highest']:.1f} ms in full "
            f"float32 ({seconds['highest'] / seconds['default']:.2f}x)") in RECORD


def test_the_online_miss_on_cornell_is_explained_with_its_figures():
    run = _load("online.json")

    def score(mode: str, labels: int) -> float:
        curve = run[mode]
        return curve["score_mean"][curve["labels"].index(labels)]

    level = run["_meta"]["target_80"]["level"]
    assert (f"would need the first correction (one negative, one positive) to score {level:.1f} %. It scores "
            f"{score('corrections', 2):.1f} %, where random labels themselves score "
            f"{score('offline (random labels)', 2):.1f} % with 2 labels and {score('offline (random labels)', 4):.1f} % "
            f"with 4") in RECORD


def test_the_negatives_only_comparison_is_quoted():
    from lgps_jax import gp

    rules = _load("negatives_only.json")["rules"]
    means = {rule: [v["mean"] for v in by_size.values()] for rule, by_size in rules.items()}
    # Without a positive LGPS chooses at random: its score is the random candidate's for every K.
    np.testing.assert_allclose(means["LGPS"], means["random"], atol=1e-9)
    span = {r: f"{min(m):.1f}-{max(m):.1f} %" for r, m in means.items()}
    listed = {r: " / ".join(f"{x:.1f}" for x in m) for r, m in means.items()}
    random = means["random"][0]
    assert (f"bound's choice is right on {span['lcb 2']} of the test scenes and the highest probability's on "
            f"{span['probability']}; a random candidate is right on {random:.1f} %") in RECORD
    assert (f"bound's choice is right on {listed['lcb 2']} % of the test scenes, the highest probability's on "
            f"{listed['probability']} % and the highest mean's on {span['latent mean']}, where a random candidate "
            f"is right on {random:.1f} %") in RECORD
    rounded = {r: f"{min(means[r]):.0f}-{max(means[r]):.0f} %" for r in ("lcb 2", "probability")}
    assert (f"the bound chose right on {rounded['lcb 2']} of the test scenes and the probability on "
            f"{rounded['probability']}, where a random candidate is right on {random:.0f} %"
            ) in " ".join(gp.selection_key.__doc__.split())


def test_the_twenty_replicate_online_run_is_quoted():
    run = _load("online_20/online_20.json")
    target = run["_meta"]["target_80"]
    assert run["_meta"]["replicates"] == 20 and target["offline_labels"] == target["corrections"]
    # Rerun at the default 256 inducing points: the sessions keep their own count, so only the
    # offline curve, beyond 128 labels' worth of codes, may move.
    before = _load("m128/online_20/online_20.json")
    assert run["_meta"]["gp_config"]["num_inducing"] == 256 and before["_meta"]["gp_config"]["num_inducing"] == 128
    assert all(run[mode] == before[mode] for mode in ("corrections", "corrections + active (BALD)"))
    assert run["_meta"]["target_80"] == before["_meta"]["target_80"]
    now, then = run["offline (random labels)"], before["offline (random labels)"]
    moved = [n for n, a, b in zip(now["labels"], then["score_mean"], now["score_mean"], strict=True) if a != b]
    assert min(moved) > 128

    def at(mode, counts):
        curve = run[mode]
        return " / ".join(f"{curve['score_mean'][curve['labels'].index(n)]:.1f}" for n in counts)

    counts = (2, 4, 6, 8)
    assert (f"random labels and corrections both reach the level ({target['level']:.1f} %) after "
            f"{target['corrections']:.0f} labels (ratio {target['corrections_ratio']:.1f}): corrections score "
            f"{at('corrections', counts)} % at 2 / 4 / 6 / 8 labels against {at('offline (random labels)', counts)} %"
            ) in RECORD
    counts = (2, 4, 6, 8, 10, 20)
    assert (f"corrections score {at('corrections', counts)} % at 2 / 4 / 6 / 8 / 10 / 20 labels, random labels "
            f"{at('offline (random labels)', counts)} %") in RECORD
    end, n = np.asarray(run["corrections"]["final_score"]), run["corrections"]["final_labels"]
    assert (f"The stream ends at {end.mean():.1f} +- {end.std():.1f} % with {min(n)}-{max(n)} labels"
            ) in RECORD


def test_the_online_runs_are_quoted():
    runs = {name: _load(f"{name}.json") for name in ("online", "online_sim")}
    readme = FLAT["README.md"]

    def end(run, mode):
        scores = np.asarray(run[mode]["final_score"])
        return f"{scores.mean():.1f} +- {scores.std():.1f} %"

    cornell, sim = runs["online"], runs["online_sim"]
    assert (f"At the end of the stream corrections score {end(cornell, 'corrections')} with "
            f"{min(cornell['corrections']['final_labels'])}-{max(cornell['corrections']['final_labels'])} labels") in readme
    bald = cornell["corrections + active (BALD)"]

    def early(run):  # the BALD curve at 1-10 labels
        curve = run["corrections + active (BALD)"]
        values = [curve["score_mean"][curve["labels"].index(k)] for k in (1, 2, 3, 4, 6, 8, 10)]
        return f"{min(values):.1f}-{max(values):.1f} %"

    assert (f"to {early(cornell)} on Cornell and from 30.7-71.4 % to {early(sim)} on the simulated set; it reaches "
            f"the level after {cornell['_meta']['target_80']['corrections + active (BALD)']:.0f} labels instead of "
            f"14 on Cornell and after {sim['_meta']['target_80']['corrections + active (BALD)']:.0f} instead of 24"
            ) in RECORD
    target = sim["_meta"]["target_80"]
    assert (f"the level is {target['level']:.1f} %. Random labels reach it after {target['offline_labels']:.0f} labels, "
            f"corrections after {target['corrections']:.0f} (ratio {target['corrections_ratio']:.2f}), corrections + "
            f"BALD after {target['corrections + active (BALD)']:.0f}. Corrections end at {end(sim, 'corrections')[:-2]}"
            ) in readme
    assert (f"corrections + BALD {end(cornell, 'corrections + active (BALD)')} with "
            f"{min(bald['final_labels'])}-{max(bald['final_labels'])} labels") in RECORD
    assert f"corrections + BALD {end(sim, 'corrections + active (BALD)')} with" in RECORD


def test_the_default_sweep_speed_is_quoted():
    cpu = _load("cornell_sweep.json")["_meta"]["timings"]["LGPS"]
    gpu = {name: _load(f"gpu/table_h200_{name}_sweep.json")["_meta"]
           for name in ("default", "without")}
    for name, meta in gpu.items():
        assert _card(meta) == "H200" and (meta["implicit_negatives"] is None) == (name == "without")
    assert (f"it is {cpu['sweep_seconds']:.1f} s against {cpu['loop_seconds']:.1f} s on the CPU "
            f"({cpu['speedup']:.2f}x, both with their compilation)") in RECORD
    lgps = {name: m["timings"]["LGPS"] for name, m in gpu.items()}
    assert (f"An earlier H200 run at one size took {lgps['default']['sweep_seconds']:.2f} s against "
            f"{lgps['default']['loop_seconds']:.2f} s ({lgps['default']['speedup']:.1f}x") in RECORD
    assert (f"that H200 call {lgps['without']['sweep_seconds']:.2f} s against "
            f"{lgps['without']['loop_seconds']:.2f} s ({lgps['without']['speedup']:.1f}x") in RECORD
    quadratic = {name: m["timings"]["LGPS-quadratic"]["speedup"] for name, m in gpu.items()}
    assert f"on an H200: {quadratic['default']:.1f}x against {lgps['default']['speedup']:.1f}x" in RECORD


def test_the_size_groups_gpu_speed_is_quoted():
    """The H200 figures of four size groups against one size, both from one session's calls."""
    runs = {(name, g): _load(f"gpu/size_groups_h200/{name}_g{g}_sweep.json")["_meta"]
            for name in ("table", "every_budget") for g in (1, 4)}
    cpu = _load("cornell_sweep.json")["_meta"]["timings"]["LGPS"]
    t = {key: meta["timings"] for key, meta in runs.items()}
    for (name, g), meta in runs.items():
        assert _card(meta) == "H200" and meta["implicit_negatives"] is not None
        assert all(m["size_groups"] == g and m["includes_compile"] is False for m in t[name, g].values())

    def pair(key, method="LGPS"):
        m = t[key][method]
        return f"{m['sweep_seconds']:.2f} s against {m['loop_seconds']:.2f} s ({m['speedup']:.1f}x)"

    assert (f"the groups take {pair(('table', 4))}, where one padded size in the same session took "
            f"{pair(('table', 1))}") in RECORD
    assert f"Over every budget they take {pair(('every_budget', 4))}, one size {pair(('every_budget', 1))}" in RECORD
    speed = {key: t[key]["LGPS"]["speedup"] for key in t}
    quad = {key: t[key]["LGPS-quadratic"]["speedup"] for key in t}
    assert (f"H200, {speed['table', 4]:.1f}x on the table and {speed['every_budget', 4]:.1f}x over every budget, against "
            f"{speed['table', 1]:.1f}x and {speed['every_budget', 1]:.1f}x at one size in the same session (the quadratic "
            f"form, whose vmapped call they hardly change, {quad['table', 4]:.1f}x and {quad['every_budget', 4]:.1f}x, against {quad['table', 1]:.1f}x and "
            f"{quad['every_budget', 1]:.1f}x)") in RECORD
    pairs = {name: _load(f"gpu/size_groups_h200/paired_{name}.json")["methods"]["LGPS"]
             for name in ("table", "every_budget")}
    p, e = pairs["table"], pairs["every_budget"]
    assert (f"the same grasp in {p['same_grasp']} of {p['trials']:,}, {p['gained']} verdicts gained, {p['lost']} lost; "
            f"every budget: {e['same_grasp']:,} of {e['trials']:,}, {e['gained']} and {e['lost']})") in RECORD
    for name, fits in (("table", 40), ("every_budget", 290)):
        assert all(m["fits"] == fits for g in (1, 4) for m in t[name, g].values())
        lead = "table (40 fits), vmapped against looped" if name == "table" else "every budget (290 fits)"
        assert f"{lead}: LGPS {pair((name, 4))}" in RECORD
        assert f"LGPS-quadratic {pair((name, 4), 'LGPS-quadratic')}" in RECORD
    full = _load("gpu/size_groups_h200/every_budget_g4_sweep.json")["LGPS"]["340"]
    assert f"in four groups an H200 gives {full['mean']:.1f} %" in RECORD


def test_the_gpu_sweep_at_the_default_256_inducing_points_is_quoted():
    """The H200 ratios at today's default, from the CPU's saved problems, and how far the card chose
    as the CPU did (the committed CPU runs are of the same problems)."""
    folder = RESULTS / "gpu" / "m256_h200"
    runs = {name: json.loads((folder / f"{name}_sweep.json").read_text())["_meta"]
            for name in ("table_m256", "full_m256", "full_quadratic_m256")}
    for meta in runs.values():
        assert _card(meta) == "H200" and meta["gp_config"]["num_inducing"] == 256
        assert meta["implicit_negatives"] is not None
        assert all(m["includes_compile"] is False and m["size_groups"] == 4 for m in meta["timings"].values())
    table, full = runs["table_m256"]["timings"], runs["full_m256"]["timings"]["LGPS"]
    quad_full = runs["full_quadratic_m256"]["timings"]["LGPS-quadratic"]
    cpu = _load("cornell_sweep.json")["_meta"]["timings"]["LGPS"]

    def pair(m):
        return f"{m['sweep_seconds']:.2f} s against {m['loop_seconds']:.2f} s ({m['speedup']:.1f}x)"

    assert (f"{table['LGPS']['speedup']:.1f}x on the table ({table['LGPS']['sweep_seconds']:.2f} s against "
            f"{table['LGPS']['loop_seconds']:.2f} s) and {full['speedup']:.1f}x over every budget "
            f"({full['sweep_seconds']:.2f} s against {full['loop_seconds']:.2f} s), the quadratic form "
            f"{table['LGPS-quadratic']['speedup']:.1f}x and {quad_full['speedup']:.1f}x") in RECORD
    assert f"(H200, the same problems, `gpu/m256_h200/`), {pair(table['LGPS'])} and over every budget {pair(full)}" in RECORD
    assert (f"| {cpu['speedup']:.2f}x CPU, {table['LGPS']['speedup']:.1f}x H200 ({full['speedup']:.1f}x over every "
            f"budget); {table['LGPS-quadratic']['speedup']:.1f}x H200 with the opt-in quadratic predictive "
            f"({quad_full['speedup']:.1f}x) |") in README  # at a glance
    pairs = {name: json.loads((folder / f"paired_cpu_{name}.json").read_text())["methods"]["LGPS"]
             for name in ("table", "every_budget")}
    p, e = pairs["table"], pairs["every_budget"]
    assert (f"the H200 chose the CPU's grasp in {p['same_grasp']} of the table's {p['trials']:,} LGPS choices "
            f"({p['gained']} verdicts gained, {p['lost']} lost) and in {e['same_grasp']:,} of the every-budget "
            f"sweep's {e['trials']:,} ({e['gained']} / {e['lost']})") in RECORD


def test_the_size_groups_speed_and_choices_are_quoted():
    # Measured at the default of the time, 128 inducing points, as the one-size runs were.
    cpu = _load("m128/cornell_sweep.json")["_meta"]["timings"]["LGPS"]
    full = _load("m128/cornell_full_sweep.json")["_meta"]["timings"]["LGPS"]
    one = {name: _load(f"size_groups/one_size_{name}_sweep.json")["_meta"]["timings"]
           for name in ("table", "every_budget")}
    assert cpu["size_groups"] == full["size_groups"] == 4 and "in four groups of similar label counts" in RECORD
    assert f"{cpu['padded_rows']:,} label rows computed instead of {one['table']['LGPS']['fits'] * 7539:,}" in RECORD
    table = one["table"]["LGPS"]
    assert (f"the same sweep took {table['sweep_seconds']:.1f} s against {table['loop_seconds']:.1f} s "
            f"({table['speedup']:.2f}x): the groups make it {table['sweep_seconds'] / cpu['sweep_seconds']:.1f}x faster, "
            f"and the every-budget sweep's call "
            f"{one['every_budget']['LGPS']['sweep_seconds'] / full['sweep_seconds']:.1f}x "
            f"({full['sweep_seconds']:.0f} s instead of {one['every_budget']['LGPS']['sweep_seconds']:,.0f} s; "
            f"{full['padded_rows']:,} rows") in RECORD
    pairs = {name: _load(f"size_groups/paired_{name}.json")["methods"]
             for name in ("table", "every_budget")}
    t, e = pairs["table"]["LGPS"], pairs["every_budget"]["LGPS"]
    assert (f"of the table's {t['trials']:,} LGPS choices {t['same_grasp']} are the same grasp as at one size "
            f"({t['gained']} verdicts gained, {t['lost']} lost), of the every-budget sweep's {e['trials']:,} "
            f"{e['same_grasp']:,} ({e['gained']} gained, {e['lost']} lost;") in RECORD
    for pair in pairs.values():  # no ELBO fit chooses for Ours-LR or random: grouping leaves their choices
        assert all(pair[m]["same_grasp"] == pair[m]["trials"] for m in ("Ours-LR", "random"))


def test_the_default_against_the_former_default_is_quoted():
    pairs = {name: _load(f"implicit_negatives/paired_default_{name}.json")["methods"]
             for name in ("table", "every_budget")}
    table, every = pairs["table"]["LGPS"], pairs["every_budget"]["LGPS"]
    assert (f"the default gains {table['gained']} choices and loses {table['lost']} "
            f"(p = {sign_test_p(table['gained'], table['lost']):.2f};") in RECORD
    assert (f"paired, the default gains {every['gained']} choices and loses {every['lost']} of "
            f"{every['trials']:,} (p = {_short_p(sign_test_p(every['gained'], every['lost']))})") in RECORD
    lr = pairs["every_budget"]["Ours-LR"]
    assert (f"{every['gained']} gained and {every['lost']} lost (p = {_short_p(sign_test_p(every['gained'], every['lost']))}); "
            f"Ours-LR {lr['gained']} and {lr['lost']}") in RECORD


def test_the_every_budget_h100_runs_of_the_default_are_quoted():
    runs = {name: _load(f"gpu/every_budget_h100_{name}_sweep.json")
            for name in ("default", "without")}
    for name, run in runs.items():
        assert _card(run["_meta"]) == "H100" and (run["_meta"]["implicit_negatives"] is None) == (name == "without")
    h100 = runs["default"]["LGPS"]["340"]["mean"]
    at340 = {m: _load(f"{folder}/cornell_full_sweep.json")["LGPS"]["340"]["mean"]
             for m, folder in ((256, "."), (128, "m128"))}
    h200 = [_load(path)["LGPS"]["340"]["mean"]
            for path in ("inducing512/s0_m256_sweep.json", "gpu/m256_h200/full_m256_sweep.json")]
    # The H100 ran the fits padded to one size, as the CPU did before size groups: one choice apart.
    one_size = _load("size_groups/one_size_every_budget_sweep.json")
    assert h100 == pytest.approx(one_size["LGPS"]["340"]["mean"] + 100 / 125)
    assert at340[256] >= 90 and f"| {at340[256]:.1f} %, " in README
    assert (f">= 90 %: met ({at340[128]:.1f} % with the 128 inducing points of the default before 2026-12-25) |"
            ) in README
    assert (f"the every-budget sweep scores {at340[256]:.1f} % @340 on the CPU ({h200[0]:.1f} and {h200[1]:.1f} % "
            f"in two H200 runs, `inducing512/s0_m256_sweep.json`, `gpu/m256_h200/full_m256_sweep.json`); with the "
            f"former 128, {at340[128]:.1f} % on the CPU and "
            f"{h100:.1f} % on an H100") in RECORD
    t = {name: run["_meta"]["timings"] for name, run in runs.items()}
    assert (f"with the implicit negatives {t['default']['LGPS']['speedup']:.1f}x and "
            f"{t['default']['LGPS-quadratic']['speedup']:.1f}x (`gpu/every_budget_h100_default_sweep.json`)") in RECORD
    for name, lead in (("default", "Speed: "), ("without", "without the implicit negatives in the same call ")):
        g, q = t[name]["LGPS"], t[name]["LGPS-quadratic"]
        assert (f"{lead}{g['sweep_seconds']:.2f} s {'vmapped ' if name == 'default' else ''}against "
                f"{g['loop_seconds']:.2f} s {'looped ' if name == 'default' else ''}({g['speedup']:.1f}x)") in RECORD
        assert f"{q['sweep_seconds']:.2f} s against {q['loop_seconds']:.2f} s ({q['speedup']:.1f}x)" in RECORD


def test_the_online_target_read_as_a_score_of_80_percent_is_quoted():
    def first(curve, level=80.0):
        return next(n for n, score in zip(curve["labels"], curve["score_mean"]) if score >= level)

    shown = []
    for name in ("online", "online_sim"):
        run = _load(f"{name}.json")
        offline, corrections = first(run["offline (random labels)"]), first(run["corrections"])
        shown.append((offline, corrections, corrections / offline))
    (co, cc, cr), (so, sc, sr) = shown
    assert (f"on Cornell random labels reach it after {co:.0f} labels, corrections after {cc:.0f} (ratio {cr:.2f}, "
            f"missed); on the simulated set after {so:.0f} and {sc:.0f} ({sr:.2f}, met)") in RECORD
    assert cr > 0.5 >= sr


def _many_labels(budget: str) -> bool:
    """The inducing-point runs' split of the budgets: from 110 labels on (and all)."""
    return budget == "all" or int(budget) >= 110


def _counts_by_labels(per_budget: dict) -> list[int]:
    """Gained and lost from 110 labels on, then gained and lost up to 100, of a paired file's budgets."""
    return [sum(v[k] for b, v in per_budget.items() if sel(b))
            for sel in (_many_labels, lambda b: not _many_labels(b)) for k in ("gained", "lost")]


def test_the_inducing_points_runs_are_quoted():
    """512 against 128 inducing points with the implicit negatives: paired counts and means, as quoted."""
    folder = RESULTS / "inducing512"
    counts, means = {}, {}
    for seed in (0, 5, 10, 15):
        per_budget = json.loads((folder / f"paired_s{seed}.json").read_text())["methods"]["LGPS"]["per_budget"]
        counts[seed] = _counts_by_labels(per_budget)
        assert per_budget["10"]["same_grasp"] == per_budget["10"]["trials"]  # both exact GPs at 10 labels
        for m in (128, 512):
            run = json.loads((folder / f"s{seed}_m{m}_sweep.json").read_text())
            assert _card(run["_meta"]) == "H100" and run["_meta"]["gp_config"]["num_inducing"] == m
            assert run["_meta"]["implicit_negatives"] is not None
            lgps = run["LGPS"]
            means[seed, m] = (np.mean([v["mean"] for b, v in lgps.items() if _many_labels(b)]), lgps["340"]["mean"])
    gained, lost = (sum(counts[s][i] for s in (5, 10, 15)) for i in (0, 1))
    few_gained, few_lost = (sum(counts[s][i] for s in (5, 10, 15)) for i in (2, 3))
    assert f"from 110 labels on, they gain {gained} choices and lose {lost} (p = {sign_test_p(gained, lost):.0e})" in RECORD
    assert f"`--inducing 512` (the sweeps and `lgps fit`) gained {gained} choices and lost {lost} from 110" in RECORD
    assert (f"512 points gain {gained} choices and lose {lost} (p = {sign_test_p(gained, lost):.0e})" in RECORD
            and f"they gain {few_gained} and lose {few_lost} (p = {sign_test_p(few_gained, few_lost):.2f})" in RECORD)
    validation = " / ".join(f"{means[s, 512][0]:.1f}" for s in (5, 10, 15))
    assert f"is {validation} % against {' / '.join(f'{means[s, 128][0]:.1f}' for s in (5, 10, 15))} %" in RECORD
    (m128, at340_128), (m512, at340_512) = means[0, 128], means[0, 512]
    assert (f"they score {m512:.1f} % against {m128:.1f} % from 110 labels on, but {at340_512:.1f} % against "
            f"{at340_128:.1f} % at 340 labels") in RECORD
    cpu = json.loads((folder / "table_cpu_m512_sweep.json").read_text())
    committed = _load("m128/cornell_sweep.json")  # the 128-point default of the time
    seconds = (cpu["_meta"]["timings"]["LGPS"]["sweep_seconds"], committed["_meta"]["timings"]["LGPS"]["sweep_seconds"])
    assert cpu["_meta"]["gp_config"]["num_inducing"] == 512 and cpu["_meta"]["machine"]["backend"] == "cpu"
    assert f"takes {seconds[0]:.1f} s against {seconds[1]:.1f} s at 128 ({seconds[0] / seconds[1]:.1f}x)" in RECORD
    scores = " / ".join(f"{cpu['LGPS'][b]['mean']:.1f}" for b in ("10", "20", "40", "80", "160", "320", "all"))
    assert f"It scores {scores} % at 10 ... all labels" in RECORD
    paired = json.loads((folder / "paired_table_cpu.json").read_text())["methods"]["LGPS"]
    assert f"it gains {paired['gained']} choices and loses {paired['lost']} (p = {paired['sign_test_p']:.2f}" in RECORD


def test_the_256_inducing_points_runs_are_quoted():
    """256 inducing points against 128 (paired files) and the means from 110 labels on, as quoted."""
    folder = RESULTS / "inducing512"
    counts = np.zeros(4, int)
    for seed in (5, 10, 15):
        counts += _counts_by_labels(json.loads((folder / f"paired_m256_s{seed}.json").read_text())["methods"]["LGPS"]
                                    ["per_budget"])
    means = {}
    for seed in (0, 5, 10, 15):
        run = json.loads((folder / f"s{seed}_m256_sweep.json").read_text())
        assert _card(run["_meta"]) == "H200" and run["_meta"]["gp_config"]["num_inducing"] == 256
        means[seed] = np.mean([v["mean"] for b, v in run["LGPS"].items() if _many_labels(b)]), run["LGPS"]["340"]["mean"]
    gained, lost, few_gained, few_lost = counts
    assert (f"they gain {gained} choices and lose {lost} against 128 (p = {sign_test_p(gained, lost):.0e})" in RECORD
            and f"100 labels {few_gained} / {few_lost} against 128" in RECORD)
    assert f"they score {' / '.join(f'{means[s][0]:.1f}' for s in (5, 10, 15))} %, against" in RECORD
    assert f"{means[0][0]:.1f} % against 88.5 %), and @340 score {means[0][1]:.1f} %" in RECORD
    # The CPU table sweep at 256 against 128 in the same session, and paired with the committed table.
    seconds = {m: json.loads((folder / f"table_cpu_{m}_sweep.json").read_text())["_meta"]["timings"]["LGPS"]["sweep_seconds"]
               for m in ("m256", "m128_rerun")}
    ratio = seconds["m256"] / seconds["m128_rerun"]
    paired = json.loads((folder / "paired_table_cpu_m256.json").read_text())["methods"]["LGPS"]
    assert (f"takes {seconds['m256']:.1f} s against {seconds['m128_rerun']:.1f} s at 128 in the same session "
            f"({ratio:.1f}x" in RECORD)
    assert f"{paired['gained']} choices gained and {paired['lost']} lost (`paired_table_cpu_m256.json`)" in RECORD
    assert f"256 points tie with it (LGPS {paired['gained']} choices gained, {paired['lost']} lost)" in RECORD
    # The default's every-budget run against 128 points, from the same saved problem.
    every = json.loads((folder / "paired_every_budget_cpu_m256.json").read_text())["methods"]
    lgps = every["LGPS"]
    e_gained, e_lost, e_few_gained, e_few_lost = _counts_by_labels(lgps["per_budget"])
    p = sign_test_p(lgps["gained"], lgps["lost"])
    assert f"paired, 256 points gain {lgps['gained']} choices and lose {lgps['lost']} (p = {p:.3f};" in RECORD
    assert (f"{lgps['gained']} choices gained and {lgps['lost']} lost (p = {p:.3f}), "
            f"{e_gained} / {e_lost} from 110 labels on and {e_few_gained} / {e_few_lost} up to 100; Ours-LR "
            f"{every['Ours-LR']['gained']} / {every['Ours-LR']['lost']}") in RECORD
    assert (f"`--inducing 256` gained {gained} and lost {lost} there against 128 (H200), and took "
            f"{ratio:.1f}x as long as 128 on the CPU table sweep") in RECORD


def test_the_minibatch_runs_are_quoted():
    """Minibatched ELBO steps against the exact ones: times, ratios, scores and paired counts, as quoted."""
    folder = RESULTS / "minibatch"

    def run(name: str) -> tuple[dict, dict, dict]:
        payload = json.loads((folder / f"{name}_sweep.json").read_text())
        (method,) = [k for k in payload if not k.startswith("_")]
        return payload[method], payload["_meta"]["timings"][method], payload["_meta"]

    def paired(name: str) -> dict:
        return json.loads((folder / f"{name}.json").read_text())["methods"]["LGPS"]

    committed = _load("m128/cornell_sweep.json")  # the 128-point default of the time
    cpu = {b: run(f"cpu/b{b}_s100") for b in (512, 1024, 2048)}
    for b, (scores, timing, meta) in cpu.items():
        assert meta["gp_config"]["batch_size"] == b and meta["machine"]["backend"] == "cpu"
        # Budgets of at most B codes are exact: they choose as the committed run does.
        assert [scores[k]["mean"] for k in ("0", "10", "20", "40")] == [committed["LGPS"][k]["mean"] for k in ("0", "10", "20", "40")]
    assert ("take " + ", ".join(f"{cpu[b][1]['sweep_seconds']:.1f}" for b in (512, 1024)) +
            f" and {cpu[2048][1]['sweep_seconds']:.1f} s, against the committed "
            f"{committed['_meta']['timings']['LGPS']['sweep_seconds']:.1f} s") in RECORD
    shown = [" / ".join(f"{s[k]['mean']:.1f}" for k in ("160", "320", "all")) for s, _, _ in cpu.values()]
    assert f"They score {shown[0]} %, {shown[1]} % and {shown[2]} % at 160 / 320 / all labels" in RECORD
    counts = [paired(f"cpu/paired_b{b}_s100") for b in (512, 1024, 2048)]
    assert (f"they gain {counts[0]['gained']} choices and lose {counts[0]['lost']} (p = {counts[0]['sign_test_p']:.3f}), "
            f"{counts[1]['gained']} / {counts[1]['lost']} (p = {counts[1]['sign_test_p']:.2f})") in RECORD
    (exact, exact_t, _), (batched, batched_t, _) = run("cpu/back_to_back_exact"), run("cpu/back_to_back_b512")
    assert exact == committed["LGPS"] and batched == cpu[512][0]  # the same choices as the runs above
    e, b = exact_t["sweep_seconds"], batched_t["sweep_seconds"]
    assert f"the exact fits took {e:.1f} s and B = 512 {b:.1f} s ({e / b:.1f}x faster)" in RECORD
    assert f"the table sweep {e / b:.1f}x faster ({b:.1f} s against {e:.1f} s, back to back)" in RECORD
    loop = run("cpu/b512_loop")[1]
    assert f"takes {loop['sweep_seconds']:.1f} s against {loop['loop_seconds']:.1f} s ({loop['speedup']:.1f}x)" in RECORD

    batch = {"table_bfull": None, "table_b2048": 2048, "table_b512": 512, "table_b512_quadratic": 512,
             "full_bfull": None, "full_b512": 512, "full_b512_quadratic": 512}
    h100 = {name: run(f"h100/{name}") for name in batch}
    for name, (_, timing, meta) in h100.items():
        assert _card(meta) == "H100" and not timing["includes_compile"] and meta["gp_config"]["batch_size"] == batch[name]
        assert f"{timing['sweep_seconds']:.2f} s against {timing['loop_seconds']:.2f} s ({timing['speedup']:.1f}x" in RECORD
    q = h100["full_b512_quadratic"][1]["speedup"]
    assert f"{h100['full_b512'][1]['speedup']:.1f}x with gpjax's form and {q:.1f}x with the quadratic one" in RECORD
    assert q < 20
    every = paired("h100/paired_full_b512")
    assert f"128 gained and 197 lost (p = {every['sign_test_p']:.0e})" in RECORD and (every["gained"], every["lost"]) == (128, 197)
    assert every["sign_test_p"] < 0.001
    exact, batched = h100["full_bfull"][0], h100["full_b512"][0]
    assert f"{batched['340']['mean']:.1f} % against {exact['340']['mean']:.1f} % at 340 labels" in RECORD


def _sci(x: float, digits: int = 2) -> str:
    """8.32e13, as the documents write a flop count."""
    mantissa, exponent = f"{x:.{digits}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def test_the_flop_floor_of_the_gpu_sweeps_is_quoted():
    """experiments/flop_floor.py on the H200 runs: what bounds the ratio at 256 points by arithmetic."""
    floor = _load("gpu/flop_floor.json")
    runs = {(Path(r["run"]).stem.removesuffix("_sweep"), r["method"]): r for r in floor["runs"]}
    assert floor["peak_tflops"] == 66.9 and all(r["device"] == "NVIDIA H200" for r in runs.values())
    for r in runs.values():  # each bound from its own committed run's timings
        timing = json.loads((REPO / r["run"]).read_text())["_meta"]["timings"][r["method"]]
        assert r["loop_seconds"] == timing["loop_seconds"] and r["padded_rows"] == timing["padded_rows"]
        assert r["bound_ratio"] == pytest.approx(r["loop_seconds"] / r["floor_seconds"])
    gpjax, quad = runs["full_m256", "LGPS"], runs["full_quadratic_m256", "LGPS-quadratic"]
    assert gpjax["bound_ratio"] < 20 < max(r["bound_ratio"] for r in runs.values() if r["num_inducing"] == 128)
    assert (f"XLA counts {_sci(gpjax['total_flops'])} flops for the sweep's 100 steps with gpjax's form (its triangular "
            f"solves not even counted) and {_sci(quad['total_flops'])} with the quadratic one") in RECORD
    assert f"then make {_sci(gpjax['total_flops'])} and {_sci(quad['total_flops'])} flops" in RECORD
    assert (f"that is {gpjax['floor_seconds']:.3f} and {quad['floor_seconds']:.3f} s at least, so against the loops' "
            f"{gpjax['loop_seconds']:.2f} and {quad['loop_seconds']:.2f} s the ratio is bounded by "
            f"{gpjax['bound_ratio']:.1f}x and {quad['bound_ratio']:.1f}x; the vmapped calls reach "
            f"{100 * gpjax['peak_fraction']:.0f} and {100 * quad['peak_fraction']:.0f} %") in RECORD
    assert (f"{gpjax['flops_per_row_step'] / 256**2:.2f} M^2 flops a row with gpjax's predictive") in RECORD
    assert f"no program of these fits could run more than {gpjax['bound_ratio']:.1f}x and {quad['bound_ratio']:.1f}x" in RECORD
    low = [r["bound_ratio"] for r in runs.values() if r["num_inducing"] == 128 or r["run"].endswith("table_m256_sweep.json")]
    assert f"the bounds are {min(low):.0f}-{max(low):.0f}x" in RECORD


def test_the_cpu_flop_floor_is_quoted():
    """flop_floor on the CPU's steady table run, at this machine's own measured product rate."""
    floor = _load("cpu_floor/flop_floor_cpu.json")
    (run,) = floor["runs"]
    assert run["device"] == "cpu" and run["includes_compile"] is False and floor["peak_source"].startswith("measured")
    need = run["floor_seconds"] / (run["loop_seconds"] / 3)  # the peak fraction that 3x would take
    assert (f"the table's fits take {run['sweep_seconds']:.1f} s vmapped and {run['loop_seconds']:.1f} s looped "
            f"({run['measured_ratio']:.2f}x), both at {100 * run['peak_fraction']:.0f} % of this machine's own float32 "
            f"product rate ({floor['peak_tflops']:.3f} TFLOP/s") in RECORD
    assert f"where 3x would need the vmapped call at {100 * need:.0f} % of it (the bound, {run['bound_ratio']:.1f}x" in RECORD
    assert f"the table's {_sci(run['total_flops'], 1)} flops take at least {run['floor_seconds']:.1f} s there" in RECORD
    assert f"no program could beat that loop by more than {run['bound_ratio']:.1f}x" in RECORD
    assert run["loop_seconds"] / run["sweep_seconds"] < 3 < run["bound_ratio"]


def test_the_readme_summaries_of_the_targets_quote_the_committed_runs():
    """The README's short account of the targets missed or met narrowly (the record has it in full)."""
    readme = FLAT["README.md"]
    full, m128 = _load("cornell_full_sweep.json")["LGPS"], _load("m128/cornell_full_sweep.json")["LGPS"]
    h200 = [_load(path)["LGPS"]["340"]["mean"] for path in ("inducing512/s0_m256_sweep.json", "gpu/m256_h200/full_m256_sweep.json")]
    assert (f"(2026-12-25): {full['340']['mean']:.1f} % on the CPU, {h200[0]:.1f} and {h200[1]:.1f} % in two H200 runs; "
            f"{m128['340']['mean']:.1f} % with the former 128.") in readme
    late = [full[b]["mean"] for b in full if b.isdigit() and int(b) >= 110] + [full["all"]["mean"]]
    assert f"flat at {min(late):.1f}-{max(late):.1f} % (mean {np.mean(late):.1f} %)" in readme
    assert f"(oracle recall {100 * _load('generator_report.json')['edge_skeleton']['summary']['oracle_recall']:.0f} %)" in readme
    report = _load("failure_report_full.json")
    objects = report["wrong_by_object"]["LGPS"]
    assert report["min_budget"] == 110 and len(objects) == 25
    assert f"{sum(o['wrong'] == 0 for o in objects)} of the 25 objects are never wrong there" in readme
    worst = sorted(objects, key=lambda o: -o["wrong"])[:3]
    assert [o["object"] for o in worst] == ["sneaker", "yellow_sunglasses", "blue_goggles"]
    assert 0.5 <= sum(o["wrong"] for o in worst) / sum(o["wrong"] for o in objects) < 0.55  # "half of the misses"

    cpu = _load("cornell_sweep.json")["_meta"]["timings"]["LGPS"]
    m256 = {name: _load(f"gpu/m256_h200/{name}_sweep.json")["_meta"]["timings"]
            for name in ("table_m256", "full_m256", "full_quadratic_m256")}
    floor = {r["method"]: r for r in _load("gpu/flop_floor.json")["runs"] if Path(r["run"]).stem.startswith("full_")
             and r["num_inducing"] == 256}
    minibatch = _load("minibatch/h100/full_b512_quadratic_sweep.json")["_meta"]["timings"]["LGPS-quadratic"]
    assert (f"no faster than the loop ({cpu['speedup']:.2f}x). On an H200 it is "
            f"{m256['table_m256']['LGPS']['speedup']:.1f}x on the table and {m256['full_m256']['LGPS']['speedup']:.1f}x "
            f"over every budget ({m256['full_quadratic_m256']['LGPS-quadratic']['speedup']:.1f}x with the opt-in "
            f"quadratic predictive). There XLA's count of the fits' flops bounds any program of them at "
            f"{floor['LGPS']['bound_ratio']:.1f}x over every budget ({floor['LGPS-quadratic']['bound_ratio']:.1f}x "
            f"with the quadratic form) at the card's float32 peak. Opt-in 512-code minibatches reach "
            f"{minibatch['speedup']:.1f}x (H100, 128 inducing points)") in readme

    online, online_20, sim = (_load(p)["_meta"]["target_80"] for p in ("online.json", "online_20/online_20.json",
                                                                       "online_sim.json"))
    curve = _load("online.json")["corrections"]
    first = curve["score_mean"][curve["labels"].index(2)]
    assert (f"(ratio {online['corrections_ratio']:.2f}; {online_20['corrections_ratio']:.1f} over 20 replicates; "
            f"met on the simulated set, {sim['corrections_ratio']:.2f}). Random labels reach the level after "
            f"{online['offline_labels']:.0f} labels, so half as many would need the first correction to score "
            f"{online['level']:.1f} %. It scores {first:.1f} %") in readme
    assert (f"Over 20 replicates (split seeds 0-19, `online_20/`) both reach the level, there {online_20['level']:.1f} %, "
            f"after {online_20['corrections']:.0f} labels (ratio {online_20['corrections_ratio']:.1f}).") in readme
    assert online_20["offline_labels"] == online_20["corrections"]


def test_the_readme_summaries_of_the_sweep_quote_the_committed_runs():
    readme = FLAT["README.md"]
    full, m128 = _load("cornell_full_sweep.json"), _load("m128/cornell_full_sweep.json")["LGPS"]
    lgps = full["LGPS"]
    assert (f"{full['_meta']['timings']['LGPS']['fits']} fits per method in one call of "
            f"{full['_meta']['timings']['LGPS']['sweep_seconds']:,.0f} s") in readme
    assert (f"the curve: {lgps['20']['mean']:.1f} % @20, {lgps['70']['mean']:.1f} % @70, "
            f"{lgps['340']['mean']:.1f} % @340.") in readme
    gaps = [lgps[b]["mean"] - full["Ours-LR"][b]["mean"] for b in lgps if b.isdigit() and 0 < int(b) <= 100]
    assert f"Ours-LR is {min(gaps):.1f} to {max(gaps):.1f} points below LGPS at every budget up to 100" in readme
    assert (f"scored {m128['20']['mean']:.1f} % @20, {m128['70']['mean']:.1f} % @70 and {m128['340']['mean']:.1f} % "
            f"@340") in readme
    paired = _load("inducing512/paired_every_budget_cpu_m256.json")["methods"]["LGPS"]
    assert (f"paired, 256 points gain {paired['gained']} choices and lose {paired['lost']} "
            f"(p = {sign_test_p(paired['gained'], paired['lost']):.3f})") in readme

    off, on = _fresh_means()
    assert f"LGPS scores {on.mean():.1f} % with them against {off.mean():.1f} % without over budgets 10 ... all" in readme

    cpu = _load("cornell_sweep.json")["_meta"]["timings"]["LGPS"]
    one_size = _load("size_groups/one_size_table_sweep.json")["_meta"]["timings"]["LGPS"]
    m256 = {name: _load(f"gpu/m256_h200/{name}_sweep.json")["_meta"]["timings"]["LGPS"] for name in ("table_m256", "full_m256")}

    def pair(t):
        return f"{t['sweep_seconds']:.2f} s against {t['loop_seconds']:.2f} s ({t['speedup']:.1f}x)"

    assert f"compute {cpu['padded_rows']:,} label rows instead of {one_size['fits'] * 7539:,} at one padded size" in readme
    assert (f"the table takes {cpu['sweep_seconds']:.1f} s against {cpu['loop_seconds']:.1f} s on the CPU "
            f"({cpu['speedup']:.2f}x, both with their compilation), and on an H200 (`--steady`, compilation "
            f"excluded) {pair(m256['table_m256'])}; over every budget {pair(m256['full_m256'])}") in readme
    engine = _load("gp_engine.json")["sizes"]["583"]["fit_speedup"]
    assert f"makes a 583-label fit {engine:.1f}x faster than gpjax's pair-by-pair kernel" in readme
    sim = _load("sim_sweep.json")["_meta"]["timings"]["LGPS"]
    assert f"in one call of {sim['sweep_first_call_seconds']:.0f} s on the 2-core CPU" in readme


def test_the_openblas_comparison_is_quoted():
    """One OpenBLAS thread against the default: timings, the environment each run recorded, choices."""
    folder = RESULTS / "openblas"
    runs = {name: json.loads((folder / f"{name}_table_sweep.json").read_text())["_meta"]
            for name in ("default", "one_thread", "pair1/default", "pair1/one_thread")}
    assert {n: m["machine"].get("environment", {}).get("OPENBLAS_NUM_THREADS") for n, m in runs.items()} == {
        "default": None, "one_thread": "1", "pair1/default": None, "pair1/one_thread": None}  # pair1: not recorded
    t = {name: meta["timings"]["LGPS"] for name, meta in runs.items()}

    def times(name):
        return f"{t[name]['sweep_seconds']:.1f} s and {t[name]['loop_seconds']:.1f} s"

    assert (f"took {t['one_thread']['sweep_seconds']:.1f} s vmapped and {t['one_thread']['loop_seconds']:.1f} s looped, "
            f"against {times('default')} with OpenBLAS's default") in RECORD
    assert f"(`openblas/pair1/`), {times('pair1/one_thread')} against {times('pair1/default')}" in RECORD
    assert (f"({t['one_thread']['speedup']:.2f}x and {t['pair1/one_thread']['speedup']:.2f}x, against "
            f"{t['default']['speedup']:.2f}x and {t['pair1/default']['speedup']:.2f}x)") in RECORD
    gains = [t[f"{p}default"][k] / t[f"{p}one_thread"][k] for p in ("", "pair1/") for k in ("sweep_seconds", "loop_seconds")]
    assert 1.05 < min(gains) and max(gains) < 1.35  # "1.1-1.3x faster on both sides"
    committed = _load("cornell_sweep.json")["LGPS"]
    assert json.loads((folder / "default_table_sweep.json").read_text())["LGPS"] == committed  # reproduces it
    paired = json.loads((folder / "paired_one_thread.json").read_text())["methods"]["LGPS"]
    assert (f"the same grasp in {paired['same_grasp']} of the {paired['trials']:,} LGPS choices, {paired['gained']} "
            f"verdicts gained and {paired['lost']} lost (p = {paired['sign_test_p']:.2f}") in RECORD
    assert f"({paired['same_grasp']} of {paired['trials']:,} the same grasp)" in FLAT["README.md"]
