"""The README's Python example runs as written, and its choice on a new view of the stapler is right."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from lgps_jax.metrics import rectangle_match

REPO = Path(__file__).resolve().parents[1]


def readme_python_blocks() -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", (REPO / "README.md").read_text(), flags=re.S | re.M)


def test_readme_example_fits_and_selects(cornell_root, monkeypatch, capsys):
    (block,) = readme_python_blocks()
    monkeypatch.setenv("LGPS_SHARED", str(cornell_root.parents[1]))
    namespace: dict = {}
    # GrabCut draws from OpenCV's process-wide RNG; reset it to a fresh process's state, in which a
    # user runs the block, whatever other tests of this worker ran before.
    cv2.setRNGSeed(0)
    exec(compile(block, "README.md", "exec"), namespace)
    choice, test = namespace["choice"], namespace["test"]
    # The choice is one of the generator's candidates, with the GP's opening and the fixed jaw height.
    assert 0 <= choice.index < len(choice.candidates) == len(choice.scores)
    np.testing.assert_allclose(choice.grasp[:3], choice.candidates[choice.index], atol=1e-5)
    assert choice.grasp[4] == 38.0 and 20.0 < choice.grasp[3] < 80.0
    assert np.all((choice.scores >= 0) & (choice.scores <= 1))
    # Two labelled views teach the committed model where this stapler is grasped.
    assert bool(rectangle_match(choice.grasp, test.positives))
    assert capsys.readouterr().out.rstrip().endswith("right: True")
