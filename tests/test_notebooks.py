"""Every notebook runs top to bottom on the shared data (nbclient), computes what it shows, and is stored
without outputs."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("[0-9][0-9]_*.ipynb"))
# The physics notebook needs MuJoCo Menagerie, not Cornell; the fixture skips (or fails in CI) without it.
NEEDS_MENAGERIE = {"04_physics"}
# What a notebook must print, besides raising nothing.
PRINTS = {"04_physics": ("lifted: ", "largest tilt while held")}
# What a notebook must have computed: run as one more cell in its kernel after its own cells (the
# stored notebook is left as it is), so a notebook that runs but shows wrong results fails too.
CHECKS = {
    "01_quickstart": """
from lgps_jax.metrics import rectangle_match
assert selection.grasp.shape == (5,) and selection.grasp[4] == 38.0
assert np.array_equal(selection.grasp[:3], selection.candidates[selection.index])
assert selection.scores.shape == (len(selection.candidates),)
assert np.all((selection.scores >= 0) & (selection.scores <= 1))
if DEFAULT_VAE.is_file():  # the committed VAE, taught by four views of the stapler, grasps the fifth right
    assert bool(rectangle_match(selection.grasp, test.positives))
""",
    "02_label_budget_sweep": """
budgets, lgps, random = problem.budget_size[:, 0], curves["LGPS"][1], curves["random"][1]
assert budgets[:3].tolist() == [0, 10, 20] and budgets[-1] > 20  # the last is the whole pool
assert lgps[0] == random[0]  # no label: LGPS's choice is the random one (same keys, ties broken alike)
if DEFAULT_VAE.is_file():
    assert lgps[1:].mean() > random[1:].mean() + 20, (lgps, random)  # 1 of 8 test choices is 12.5 points
""",
    "03_online_correction": """
for name, tr in traces.items():
    queries = tr.n_labels - 2 * tr.corrections  # a correction is two labels, a query one
    assert np.all(np.diff(tr.corrections, axis=1) >= 0) and np.all(np.diff(queries, axis=1) >= 0)
    if name == "corrections":
        assert np.all(queries == 0)
    else:  # at most one query per scene
        assert np.all(np.diff(queries, axis=1) <= 1)
    assert np.array_equal(tr.accepted.sum(1) + tr.corrections[:, -1], (streams >= 0).sum(1))
    still = np.diff(tr.n_labels, axis=1) == 0  # no new label, no refit: the score stays
    assert np.array_equal(np.diff(tr.test_score, axis=1)[still], np.zeros(still.sum()))
    assert np.all((tr.test_score >= 0) & (tr.test_score <= 1))
assert [l.positive for l in read_labels(store)] == [True, False]
""",
    "04_physics": """
assert len(runs) == len(selections) == 4
if vae.is_file():  # two rule labels teach the handle: every new drop is grasped there and lifted
    assert preferred.all(), names
    assert all(bool(o.success) for _, _, o in runs)
""",
}


def test_notebooks_exist_and_are_stripped():
    assert [p.stem[:2] for p in NOTEBOOKS][:4] == ["01", "02", "03", "04"]
    for path in NOTEBOOKS:
        book = nbformat.read(path, as_version=4)
        nbformat.validate(book)
        code = [c for c in book.cells if c.cell_type == "code"]
        assert code and all(not c.outputs and c.execution_count is None for c in code), f"{path.name} has outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, request, monkeypatch):
    # The kernel inherits the environment: point it at the data the fixture found, headless plotting.
    if path.stem in NEEDS_MENAGERIE:
        menagerie = request.getfixturevalue("menagerie_root")
        monkeypatch.setenv("MENAGERIE_ROOT", str(menagerie))
        monkeypatch.setenv("LGPS_SHARED", str(menagerie.parent))
    else:
        monkeypatch.setenv("LGPS_SHARED", str(request.getfixturevalue("cornell_root").parents[1]))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    book = nbformat.read(path, as_version=4)
    assert path.stem in CHECKS, f"{path.name}: say in CHECKS what it must compute"
    book.cells.append(nbformat.v4.new_code_cell(CHECKS[path.stem]))
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in book.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    text = "".join(o.get("text", "") for c in book.cells if c.cell_type == "code" for o in c.outputs)
    assert "Traceback" not in text
    for expected in PRINTS.get(path.stem, ()):
        assert expected in text, f"{path.name} did not print {expected!r}"
