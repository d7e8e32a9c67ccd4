"""Where results go: an output folder made and test-written before the work that fills it."""

from __future__ import annotations

import tempfile
from pathlib import Path


class OutputError(OSError):
    """An output folder that cannot be made or written to (a file in the way, no permission)."""


def output_folder(path: str | Path) -> Path:
    """Makes ``path`` a folder this process can write to, so that a run's minutes of work are not lost
    to an output path it cannot use. Raises :class:`OutputError` naming the folder otherwise."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        raise OutputError(f"output folder {path} cannot be written ({e.strerror or e}); "
                          "expected a folder, or a path where one can be made") from None
    return path
