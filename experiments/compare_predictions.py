"""Paired comparison of two sweeps' predictions: which test-scene choices one gets right and the other wrong.

    python -m experiments.compare_predictions A_predictions.jsonl.gz B_predictions.jsonl[.gz] [--methods LGPS]
    python -m experiments.compare_predictions P.jsonl P.jsonl --methods LGPS --b-methods LGPS-quadratic

Two sweeps on the same problem (same splits, label draws and fit keys) differ only where the change
between them acts, so per-budget means hide most of the signal in replicate noise while the pairs
do not: each (method, budget, replicate, test scene) is one trial, "gained" where B is right and A
wrong, "lost" the other way round, and an exact two-sided sign test (binomial, p = 1/2) on the
discordant pairs says how likely that split is by chance. It also counts the trials where both
chose the same grasp (the same candidate: x, y and theta equal), which two runs of one computation
on two machines should share. Prints one line per method and writes ``--out`` (JSON: per method the
totals and the per-budget counts). ``--b-methods`` pairs each of A's methods with another of B's,
e.g. two variants that one sweep ran side by side.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

from experiments._common import bad_input_exits, output_folder, read_prediction_rows, sign_test_p


class Choice(NamedTuple):
    """One test-scene choice of a sweep: whether it was right, and the grasp ``(x, y, theta)`` chosen."""

    correct: bool
    grasp: tuple[float, float, float]


def read_predictions(path: Path) -> dict[tuple, Choice]:
    """``{(method, budget, replicate, scene): Choice}`` of a ``*_predictions.jsonl`` (or ``.gz``) file."""
    return {(r["method"], str(r["budget"]), int(r["replicate"]), r["scene"]):
            Choice(bool(r["correct"]), (float(r["x"]), float(r["y"]), float(r["theta"])))
            for r in read_prediction_rows(path)}


def paired_counts(a: dict[tuple, Choice], b: dict[tuple, Choice], methods: list[str],
                  b_methods: list[str] | None = None) -> dict:
    """Per method: trials, gained (b right, a wrong), lost, the sign test's p, the trials where both
    chose the same grasp, and the same per budget.

    ``b_methods`` (default ``methods``) names, for each of A's methods, the method of B it pairs with.
    Raises ``ValueError`` when the two runs do not hold the same trials of a method.
    """
    b_methods = methods if b_methods is None else b_methods
    if len(b_methods) != len(methods):
        raise ValueError(f"b_methods {b_methods}: expected one per method of {methods}")
    result = {}
    for method, b_method in zip(methods, b_methods):
        keys_a = {k for k in a if k[0] == method}
        keys_b = {(method,) + k[1:] for k in b if k[0] == b_method}
        if not keys_a or keys_a != keys_b:
            raise ValueError(f"method {method}: {len(keys_a)} trials in A and {len(keys_b)} in B, "
                             f"{len(keys_a ^ keys_b)} in one only; expected the same sweep run twice")
        per_budget = defaultdict(lambda: {"gained": 0, "lost": 0, "same_grasp": 0, "trials": 0})
        for key in sorted(keys_a):
            cell = per_budget[key[1]]
            choice_a, choice_b = a[key], b[(b_method,) + key[1:]]
            cell["trials"] += 1
            cell["gained"] += choice_b.correct and not choice_a.correct
            cell["lost"] += choice_a.correct and not choice_b.correct
            cell["same_grasp"] += choice_a.grasp == choice_b.grasp
        gained, lost, same = (sum(c[k] for c in per_budget.values()) for k in ("gained", "lost", "same_grasp"))
        result[method] = {"trials": len(keys_a), "gained": gained, "lost": lost, "sign_test_p": sign_test_p(gained, lost),
                          "same_grasp": same, "per_budget": dict(per_budget)}
    return result


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path, help="the reference run's predictions")
    ap.add_argument("b", type=Path, help="the changed run's predictions")
    ap.add_argument("--methods", default="LGPS", help="comma-separated")
    ap.add_argument("--b-methods", default=None, help="B's method for each of --methods (default: the same)")
    ap.add_argument("--out", type=Path, default=None, help="JSON of the counts")
    args = ap.parse_args(argv)
    if args.out:
        output_folder(args.out.parent)
    counts = paired_counts(read_predictions(args.a), read_predictions(args.b), args.methods.split(","),
                           args.b_methods.split(",") if args.b_methods else None)
    for method, c in counts.items():
        print(f"{method}: {c['trials']} paired choices, the same grasp in {c['same_grasp']}, B right where A "
              f"wrong {c['gained']}, A right where B wrong {c['lost']}, sign test p = {c['sign_test_p']:.2g}")
    if args.out:
        args.out.write_text(json.dumps({"a": str(args.a), "b": str(args.b), "methods": counts}, indent=1))


if __name__ == "__main__":
    with bad_input_exits():
        main()
