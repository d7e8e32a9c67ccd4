"""The README's result tables are the committed results' numbers.

Each table row whose method is a key of a committed results JSON must show that method's
``mean +- std`` (and, on the simulated set, its part-rule mean) at every budget, as the scripts
round them; a rerun that changes a result without the README, or an edit of the README alone, fails
here. Rows for variants kept in other files (e.g. "LGPS, labels alone") are not checked.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
RESULTS = REPO / "experiments" / "results"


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


def test_cornell_tables_match_the_committed_sweeps():
    tables = _tables("| method | 0 | 10 | 20 | 40 | 80 | 160 | 320 | all")
    assert len(tables) == 2  # the LGPS sweep and the baselines
    summaries = [json.loads((RESULTS / f).read_text()) for f in ("cornell_sweep.json", "baselines_sweep.json")]
    # LGPS, Ours-LR and random in both tables; Ours-CNN, GG-CNN and GR-ConvNet in the second.
    assert _check(tables, summaries, _cell) == (3 + 6) * 8


def test_simulated_set_table_matches_the_committed_sweep():
    tables = _tables("| method | 4 labels | 24 labels | 96 labels | all labels")
    assert len(tables) == 1
    summary = json.loads((RESULTS / "sim_sweep.json").read_text())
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


def test_every_checked_method_has_a_row():
    rows = {row[0] for table in _tables("| method | 0 | 10 |") for row in table[1:]}
    assert {"LGPS", "Ours-LR", "random", "Ours-CNN", "GG-CNN", "GR-ConvNet"} <= rows
    assert re.search(r"\| GR-ConvNet \|.*not run", README) is None  # every cell of the baselines has run
