"""Every notebook runs top to bottom (nbclient), on the shared data, and is stored without outputs."""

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
    NotebookClient(book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    errors = [o for c in book.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    text = "".join(o.get("text", "") for c in book.cells if c.cell_type == "code" for o in c.outputs)
    assert "Traceback" not in text
    for expected in PRINTS.get(path.stem, ()):
        assert expected in text, f"{path.name} did not print {expected!r}"
