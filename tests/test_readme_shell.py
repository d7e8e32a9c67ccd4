"""The README's shell example runs as written: three labels, a fit, and a right choice on a new view."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import cv2
import numpy as np

from lgps_jax import cli
from lgps_jax.data import load_cornell
from lgps_jax.labels import read_labels
from lgps_jax.metrics import rectangle_match

REPO = Path(__file__).resolve().parents[1]


def readme_shell_commands() -> tuple[str, list[str]]:
    """The folder the README's label-fit-select block sets ``C`` to, and its ``lgps`` lines (comments cut)."""
    (block,) = [b for b in re.findall(r"^```bash\n(.*?)^```$", (REPO / "README.md").read_text(), flags=re.S | re.M)
                if "lgps label" in b]
    lines = [line.split("#")[0].strip() for line in block.splitlines()]
    (folder,) = [line.removeprefix("C=") for line in lines if line.startswith("C=")]
    return folder, [line for line in lines if line.startswith("lgps ")]


def test_readme_shell_example_labels_fits_and_selects(cornell_root, tmp_path, monkeypatch, capsys):
    folder, commands = readme_shell_commands()
    assert folder == "../shared/data/cornell/01" and [c.split()[1] for c in commands] == [
        "label", "label", "label", "fit", "select"]
    monkeypatch.chdir(tmp_path)
    cv2.setRNGSeed(0)  # GrabCut's RNG as a fresh process has it (see test_readme_python)
    for command in commands:
        argv = shlex.split(command.replace("$C", str(cornell_root / "01")))[1:]
        assert cli.main(argv) == 0, command
    out = capsys.readouterr().out.strip().splitlines()

    labels = read_labels(tmp_path / "labels.jsonl")
    assert [label.positive for label in labels] == [True, True, False] and {label.who for label in labels} == {"alice"}
    assert out[3].startswith("stapler.model: fitted on 3 labels (2 positive) from 1 scene")
    # The labels are pcd0101's rectangles, to the pixel and the hundredth of a radian the README gives.
    (pcd0101,) = load_cornell(cornell_root, scene_ids=["pcd0101"])
    given, rectangles = np.array([label.grasp for label in labels]), np.stack([*pcd0101.positives[:2], pcd0101.negatives[0]])
    np.testing.assert_allclose(given[:, [0, 1, 3]], rectangles[:, [0, 1, 3]], atol=0.5)
    np.testing.assert_allclose(given[:, 2], rectangles[:, 2], atol=0.005)

    result = json.loads(out[-1])
    (pcd0100,) = load_cornell(cornell_root, scene_ids=["pcd0100"])
    grasp = np.array([result[k] for k in ("x", "y", "theta", "opening", "height")])
    assert result["chosen_by"] == "lcb" and result["n_candidates"] > 0 and (tmp_path / "choice.png").stat().st_size > 0
    assert bool(rectangle_match(grasp, pcd0100.positives))  # as the README says: right on pcd0100
