"""Experiment scripts end on bad input with the message and exit status 1, never a traceback."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from experiments._common import REPO, OutputError, bad_input_exits, output_folder
from lgps_jax.data.errors import DataError

SCRIPTS = sorted(p for p in (REPO / "experiments").glob("*.py") if not p.name.startswith("_"))


def test_bad_input_exits_with_the_message_and_status_1(capsys, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["experiments/some_script.py"])
    with pytest.raises(SystemExit) as stop, bad_input_exits():
        raise DataError("/data/x.npz: no such file; expected a save_problem .npz")
    assert stop.value.code == 1
    assert capsys.readouterr().err == "some_script: error: /data/x.npz: no such file; expected a save_problem .npz\n"
    with pytest.raises(KeyError), bad_input_exits():  # a bug stays a traceback
        raise KeyError("not bad input")


def test_an_output_folder_is_made_up_front_and_one_that_cannot_be_is_named(tmp_path, capsys, monkeypatch):
    assert output_folder(tmp_path / "a" / "b") == tmp_path / "a" / "b" and (tmp_path / "a" / "b").is_dir()
    (tmp_path / "file").write_text("in the way")
    for blocked in (tmp_path / "file", tmp_path / "file" / "below"):
        with pytest.raises(OutputError, match=rf"^output folder {blocked} cannot be written \(.+\); expected a folder"):
            output_folder(blocked)
    monkeypatch.setattr(sys, "argv", ["experiments/some_script.py"])
    with pytest.raises(SystemExit) as stop, bad_input_exits():
        output_folder(tmp_path / "file")
    assert stop.value.code == 1 and capsys.readouterr().err.startswith("some_script: error: output folder ")


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_every_script_runs_its_main_under_bad_input_exits(script: Path):
    tree = ast.parse(script.read_text())
    entry = [node for node in tree.body if isinstance(node, ast.If) and "__main__" in ast.unparse(node.test)]
    assert len(entry) == 1, f"{script.name}: no `if __name__ == '__main__':` block"
    withs = [node for node in ast.walk(entry[0]) if isinstance(node, ast.With)]
    assert any("bad_input_exits()" in ast.unparse(item.context_expr) for w in withs for item in w.items), \
        f"{script.name}: main() is not run under experiments._common.bad_input_exits()"
    imported = {alias.name for node in tree.body if isinstance(node, ast.ImportFrom)
                and node.module == "experiments._common" for alias in node.names}
    assert "bad_input_exits" in imported, f"{script.name}: bad_input_exits is not imported at module level"
    # Results go to a folder checked before the work, so a bad --out does not lose a long run.
    if '"--out"' in script.read_text():
        assert "output_folder" in imported and "output_folder(" in script.read_text(), \
            f"{script.name}: --out is not checked with experiments._common.output_folder"


@pytest.mark.parametrize("argv, message", [
    (["experiments.compare_predictions", "absent_a.jsonl", "absent_b.jsonl"], "absent_a.jsonl: no such file"),
    (["experiments.cornell_sweep", "--problem", "absent.npz"], "sweep problem absent.npz: no such file"),
    (["experiments.online", "--out", "in_the_way/results"], "output folder in_the_way/results cannot be written"),
])
def test_a_script_run_on_bad_input_says_so(argv, message, tmp_path):
    (tmp_path / "in_the_way").write_text("a file where a folder should go")
    done = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.returncode == 1, done.stderr
    assert f"{argv[0].split('.')[-1]}: error: {message}" in done.stderr and "Traceback" not in done.stderr
