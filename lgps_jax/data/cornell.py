"""Loader for the Cornell grasping dataset in its raw layout (as GG-CNN and GR-ConvNet read it).

Layout: ``root/NN/pcdXXXX{r.png, d.tiff, cpos.txt, cneg.txt}`` for numbered folders ``01 .. 10``,
plus an optional ``root/objects.csv`` (``scene,object_id,object_name``). Each label file holds
4 lines ``x y`` per rectangle, the corners in image pixels.
"""

from __future__ import annotations

import csv
import re
import warnings
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from lgps_jax.data.errors import DataError, DataWarning
from lgps_jax.data.readers import read_depth, read_rgb, read_rows, require_file
from lgps_jax.data.scene import Scene

# Every Cornell view is a 640x480 Kinect frame; anything else is a wrong file.
CORNELL_SHAPE = (480, 640)

_SCENE_FILE = re.compile(r"^(pcd\d+)(?:r\.png|d\.tiff|cpos\.txt|cneg\.txt)$")
_RGB_FILE = re.compile(r"^(pcd\d+)r\.png$")


def load_cornell(root: str | Path, scene_ids: Iterable[str] | None = None) -> list[Scene]:
    """Loads every scene (or the listed ``scene_ids``) under ``root``, sorted by scene id.

    ``root`` is either the dataset folder holding numbered sub-folders (``01``, ``02``, ...) or one
    numbered folder itself. Object ids come from ``objects.csv`` in the dataset folder when it
    exists (``None`` otherwise, and for scenes it does not list). Scenes are read eagerly: about
    2.2 MB each, so the 100 scenes of folder 01 take ~220 MB and the full 885 about 2 GB.

    Rectangles with NaN/inf corners (``pcd0132cpos.txt``, ``pcd0165cpos.txt`` in the original data)
    are skipped with a :class:`DataWarning`; every other defect raises :class:`DataError`.
    """
    root = Path(root)
    if not root.is_dir():
        raise DataError(
            f"{root}: folder not found; expected the Cornell dataset folder or one of its numbered folders"
        )
    folders = sorted(p for p in root.iterdir() if p.is_dir() and p.name.isdigit()) or [root]
    csv_path = objects_csv(root)
    rgb_paths = _scene_rgb_paths(root, folders)
    if isinstance(scene_ids, str):
        raise TypeError(f"scene_ids = {scene_ids!r}; expected a collection of ids such as [{scene_ids!r}]")
    if scene_ids is not None:
        wanted = set(scene_ids)
        unknown = sorted(wanted - rgb_paths.keys())
        if unknown:
            raise DataError(f"{root}: scene ids {unknown} not found; expected ids like {min(rgb_paths)!r}")
        rgb_paths = {sid: path for sid, path in rgb_paths.items() if sid in wanted}
    object_ids = read_object_ids(csv_path) if csv_path.is_file() else {}
    order = sorted(rgb_paths)
    # Threads, because PNG decoding dominates and OpenCV releases the GIL while it decodes.
    with ThreadPoolExecutor() as pool:
        return list(pool.map(load_cornell_scene, [rgb_paths[s] for s in order], map(object_ids.get, order)))


def load_cornell_scene(rgb_path: str | Path, object_id: int | None = None) -> Scene:
    """Loads one scene from its ``pcdXXXXr.png``; the depth and label files sit next to it."""
    rgb_path = Path(rgb_path)
    match = _RGB_FILE.match(rgb_path.name)
    if match is None:
        raise DataError(f"{rgb_path}: not a Cornell RGB file name; expected 'pcdXXXXr.png'")
    scene_id = match.group(1)
    folder = rgb_path.parent
    return Scene(
        scene_id=scene_id,
        object_id=object_id,
        rgb=read_rgb(rgb_path, CORNELL_SHAPE),
        depth=read_depth(folder / f"{scene_id}d.tiff", CORNELL_SHAPE),
        positive_rects=read_cornell_rects(folder / f"{scene_id}cpos.txt"),
        negative_rects=read_cornell_rects(folder / f"{scene_id}cneg.txt"),
        path=rgb_path,
    )


def read_cornell_rects(path: str | Path) -> np.ndarray:
    """Reads a ``cpos.txt`` / ``cneg.txt`` file into ``(K, 4, 2)`` float32 corners (x, y).

    Rectangles with a non-finite corner are dropped with a :class:`DataWarning` naming the file
    and the rectangle's 0-based index in it.
    """
    path = Path(path)
    corners = read_rows(path, n_columns=2)
    if len(corners) % 4:
        raise DataError(
            f"{path}: {len(corners)} corner lines; expected a multiple of 4 (4 corners per rectangle), "
            "so the file is truncated"
        )
    rects = corners.reshape(-1, 4, 2)
    finite = np.isfinite(rects).all(axis=(1, 2))
    for index in np.flatnonzero(~finite):
        warnings.warn(
            f"{path}: rectangle {index} has non-finite corners {rects[index].tolist()}; skipped",
            DataWarning,
            stacklevel=2,
        )
    return rects[finite].astype(np.float32)


def objects_csv(root: str | Path) -> Path:
    """Where the ``objects.csv`` of a Cornell ``root`` lies: in it when it holds numbered folders
    (the dataset folder), else beside it (``root`` is one numbered folder)."""
    root = Path(root)
    dataset = root.is_dir() and any(p.is_dir() and p.name.isdigit() for p in root.iterdir())
    return (root if dataset else root.parent) / "objects.csv"


def _read_objects(path: str | Path) -> list[tuple[str, int, str | None]]:
    """``objects.csv`` (``scene,object_id,object_name``) as ``(scene, object_id, object_name or None)`` rows."""
    path = Path(path)
    with require_file(path).open(newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None or not {"scene", "object_id"} <= set(reader.fieldnames):
            raise DataError(
                f"{path}: header {reader.fieldnames}; expected columns 'scene,object_id,object_name'"
            )
        rows = []
        for row in reader:
            try:
                rows.append((row["scene"], int(row["object_id"]), row.get("object_name") or None))
            except (TypeError, ValueError):
                raise DataError(
                    f"{path}, line {reader.line_num}: object_id {row['object_id']!r}; expected an integer"
                ) from None
    return rows


def read_object_ids(path: str | Path) -> dict[str, int]:
    """Reads ``objects.csv`` (``scene,object_id,object_name``) into ``{scene_id: object_id}``."""
    return {scene: object_id for scene, object_id, _ in _read_objects(path)}


def read_object_names(path: str | Path) -> dict[int, str]:
    """Reads ``objects.csv`` into ``{object_id: object_name}`` (the id itself where a row has no name)."""
    return {object_id: name or str(object_id) for _, object_id, name in _read_objects(path)}


def _scene_rgb_paths(root: Path, folders: list[Path]) -> dict[str, Path]:
    """``{scene_id: rgb path}`` for every scene with any of its four files in ``folders``."""
    rgb_paths: dict[str, Path] = {}
    for folder in folders:
        for scene_id in sorted({m.group(1) for p in folder.iterdir() if (m := _SCENE_FILE.match(p.name))}):
            if scene_id in rgb_paths:
                raise DataError(
                    f"{folder}: scene {scene_id} also in {rgb_paths[scene_id].parent}; expected unique ids"
                )
            # A scene seen only through its labels or depth still lands here, so its missing PNG is reported.
            rgb_paths[scene_id] = folder / f"{scene_id}r.png"
    if not rgb_paths:
        raise DataError(
            f"{root}: no Cornell scenes found; expected numbered folders (01, 02, ...) of pcdXXXXr.png files"
        )
    return rgb_paths
