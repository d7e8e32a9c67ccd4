"""Empty-table images for the MOG2 background cue."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def cornell_background_dir(root: str | Path) -> Path | None:
    """``<root>/backgrounds`` when it holds Cornell's empty-table images (``pcdb*r.png``), else ``None``."""
    folder = Path(root) / "backgrounds"
    return folder if folder.is_dir() and any(folder.glob("pcdb*r.png")) else None


def load_backgrounds(folder: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """Reads every ``*.png`` of ``folder`` as RGB: ``(B, H, W, 3)`` uint8 with ``(H, W) = shape``.

    Raises ``ValueError`` for a missing or empty folder, an unreadable file, or an image whose
    size is not the scene's (a background model compares pixel by pixel).
    """
    folder = Path(folder)
    files = sorted(folder.glob("*.png")) if folder.is_dir() else []
    if not files:
        raise ValueError(f"background_dir {str(folder)!r}: expected a folder of empty-table *.png images")
    images = []
    for file in files:
        bgr = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"background image {file} could not be read (corrupt or not an image)")
        if bgr.shape[:2] != tuple(shape):
            raise ValueError(
                f"background image {file} is {bgr.shape[1]}x{bgr.shape[0]}, expected the scene's "
                f"{shape[1]}x{shape[0]}"
            )
        images.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    return np.stack(images)
