"""Loader for the Jacquard dataset (Depierre et al., 2018): positive grasps only.

Layout: ``root/<object>/<i>_<object>_{RGB.png, perfect_depth.tiff | stereo_depth.tiff, grasps.txt}``,
one folder per object. Each line of ``grasps.txt`` is ``x;y;theta;opening;jaw_size`` in pixels and
degrees.

Angle convention: Jacquard measures ``theta`` in image coordinates (y down), so a positive angle
turns the closing axis clockwise on screen: it points along ``(cos theta, sin theta)`` in image
(x, y). Our grasps use ``(cos t, -sin t)`` (see :mod:`lgps_jax.geometry`), hence
``t = -radians(theta)``, wrapped to ``[-pi/2, pi/2)``; this is GG-CNN's reading
(``Grasp(center, -theta / 180 * pi, w, h)`` in ``load_from_jacquard_file``).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from lgps_jax.data.errors import DataError, DataWarning
from lgps_jax.data.readers import read_depth, read_rgb, read_rows, require_file
from lgps_jax.data.scene import Scene
from lgps_jax.geometry import grasp_to_rect, wrap_angle

_SCENE_FILE = re.compile(r"^(\d+)_(.+)_(?:RGB\.png|perfect_depth\.tiff|stereo_depth\.tiff|grasps\.txt)$")
# Preferred first: the rendered depth is noise-free; the stereo one is what a real sensor gives.
_DEPTH_SUFFIXES = ("_perfect_depth.tiff", "_stereo_depth.tiff")


def load_jacquard(root: str | Path) -> list[Scene]:
    """Loads every scene under ``root``, sorted by object folder then view index.

    ``object_id`` is the index of the scene's object folder among the sorted folders that hold
    scenes; ``scene_id`` is ``"<i>_<object>"``. Jacquard has no negatives: ``negative_rects`` is
    ``(0, 4, 2)``. Scenes are read eagerly (a 1024x1024 view takes ~7 MB).
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(f"{root}: folder not found; expected a Jacquard folder of per-object folders")
    # A view seen through any of its files counts, so that its missing RGB or depth is reported.
    objects = [(folder, _views(folder)) for folder in sorted(p for p in root.iterdir() if p.is_dir())]
    objects = [(folder, views) for folder, views in objects if views]
    scenes = [
        load_jacquard_scene(folder / f"{i}_{name}_RGB.png", object_id)
        for object_id, (folder, views) in enumerate(objects)
        for i, name in views
    ]
    if not scenes:
        raise DataError(f"{root}: no Jacquard scenes found; expected <object>/<i>_<object>_RGB.png files")
    return scenes


def load_jacquard_scene(rgb_path: str | Path, object_id: int | None = None) -> Scene:
    """Loads one view from its ``<i>_<object>_RGB.png``; depth and grasps sit next to it."""
    rgb_path = Path(rgb_path)
    if not rgb_path.name.endswith("_RGB.png"):
        raise DataError(f"{rgb_path}: not a Jacquard RGB file name; expected '<i>_<object>_RGB.png'")
    stem = rgb_path.name.removesuffix("_RGB.png")
    rgb = read_rgb(rgb_path)
    depth_paths = [rgb_path.with_name(stem + suffix) for suffix in _DEPTH_SUFFIXES]
    depth_path = next((p for p in depth_paths if p.is_file()), None)
    if depth_path is None:
        raise DataError(
            f"{depth_paths[0]}: file not found (nor {depth_paths[1].name}); expected a depth TIFF"
        )
    return Scene(
        scene_id=stem,
        object_id=object_id,
        rgb=rgb,
        depth=read_depth(depth_path, rgb.shape[:2]),
        positive_rects=grasp_to_rect(read_jacquard_grasps(rgb_path.with_name(stem + "_grasps.txt"))),
        negative_rects=np.zeros((0, 4, 2), np.float32),
        path=rgb_path,
    )


def _views(folder: Path) -> list[tuple[int, str]]:
    """Sorted ``(i, object)`` of every view with at least one of its files in ``folder``."""
    matches = (_SCENE_FILE.match(p.name) for p in folder.iterdir())
    return sorted({(int(m.group(1)), m.group(2)) for m in matches if m})


def read_jacquard_grasps(path: str | Path) -> np.ndarray:
    """Reads a ``grasps.txt`` into our grasps ``(K, 5)`` float32 = [x, y, theta, opening, jaw].

    Lines with a non-finite value are dropped with a :class:`DataWarning`.
    """
    path = Path(path)
    rows = read_rows(require_file(path), n_columns=5, sep=";")
    finite = np.isfinite(rows).all(axis=1)
    for index in np.flatnonzero(~finite):
        warnings.warn(f"{path}: grasp {index} is {rows[index].tolist()}; skipped", DataWarning, stacklevel=2)
    x, y, theta_deg, opening, jaw = rows[finite].T
    theta = wrap_angle(-np.deg2rad(theta_deg))
    return np.stack([x, y, theta, opening, jaw], axis=-1).astype(np.float32)
