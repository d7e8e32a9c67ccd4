"""A compact single-file archive of scenes, for shipping a dataset to a remote (GPU) machine.

RGB is stored as lossless WebP and depth as 16-bit PNG of ``round(depth / depth_step)``, so the
only loss is depth quantisation to ``depth_step`` (1e-4 by default: Cornell's relative depth spans
~0.03..2.04, simulated depth is in metres). The 100 Cornell scenes of folder 01 pack to ~50 MB,
against ~160 MB raw. Labels, ids and paths travel exactly.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from lgps_jax.data.errors import DataError
from lgps_jax.data.readers import read_npz
from lgps_jax.data.scene import Scene

_MAX_DEPTH_CODE = np.iinfo(np.uint16).max
_KEYS = ("rgb", "depth", "pos", "neg")


def pack_scenes(scenes: list[Scene], path: str | Path, depth_step: float = 1e-4, rgb_quality: int = 101) -> None:
    """Writes ``scenes`` to one ``.npz`` file at ``path``.

    ``rgb_quality``: WebP quality, 101 = lossless (the default); lower trades exact colours for size.
    """
    arrays, index = {}, []
    for i, s in enumerate(scenes):
        ok, rgb = cv2.imencode(".webp", cv2.cvtColor(s.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_WEBP_QUALITY, rgb_quality])
        codes = np.round(np.asarray(s.depth, np.float64) / depth_step)
        if not ok or codes.min() < 0 or codes.max() > _MAX_DEPTH_CODE:
            raise DataError(
                f"pack_scenes: scene {s.scene_id} depth spans {s.depth.min()}..{s.depth.max()}, which does "
                f"not fit 16 bits at depth_step={depth_step}; expected 0..{_MAX_DEPTH_CODE * depth_step:g}"
            )
        ok, depth = cv2.imencode(".png", codes.astype(np.uint16), [cv2.IMWRITE_PNG_COMPRESSION, 9])
        arrays[f"rgb{i}"], arrays[f"depth{i}"] = rgb, depth
        arrays[f"pos{i}"], arrays[f"neg{i}"] = s.positive_rects, s.negative_rects
        index.append({"scene_id": s.scene_id, "object_id": s.object_id, "path": str(s.path) if s.path else None})
    _write(path, depth_step, index, arrays)


def _write(path: str | Path, depth_step: float, index: list[dict], arrays: dict[str, np.ndarray]) -> None:
    meta = json.dumps({"depth_step": depth_step, "scenes": index})
    np.savez(path, meta=np.frombuffer(meta.encode(), np.uint8), **arrays)


def _read(path: Path) -> tuple[float, list[dict], list[dict[str, np.ndarray]]]:
    """``(depth_step, index, stored)`` of a pack: per scene its encoded arrays ``{rgb, depth, pos, neg}``."""
    arrays = read_npz(path, "scene pack", "expected a pack written by pack_scenes")
    try:
        meta = json.loads(arrays["meta"].tobytes().decode())
        stored = [{key: arrays[f"{key}{i}"] for key in _KEYS} for i in range(len(meta["scenes"]))]
        return meta["depth_step"], meta["scenes"], stored
    except (KeyError, ValueError) as e:
        raise DataError(f"scene pack {path} is corrupt or not a scene pack: {e}") from e


def merge_packs(paths: list[str | Path], path: str | Path) -> None:
    """Concatenates packs written by :func:`pack_scenes` into one at ``path``, without re-encoding.

    A transfer limit may force a dataset into parts; this puts it back together on the other side.
    """
    arrays, index, step = {}, [], None
    for part in map(Path, paths):
        part_step, entries, stored = _read(part)
        if step is not None and part_step != step:
            raise DataError(f"merge_packs: {part} has depth_step {part_step}, the packs before it {step}; "
                            "expected one depth step")
        step = part_step
        for entry, scene in zip(entries, stored):
            arrays.update({f"{key}{len(index)}": value for key, value in scene.items()})
            index.append(entry)
    _write(path, step, index, arrays)


def load_pack(path: str | Path) -> list[Scene]:
    """Reads scenes written by :func:`pack_scenes`."""
    path = Path(path)
    depth_step, entries, stored = _read(path)
    scenes = []
    try:
        for entry, scene in zip(entries, stored):
            bgr = cv2.imdecode(scene["rgb"], cv2.IMREAD_COLOR)
            codes = cv2.imdecode(scene["depth"], cv2.IMREAD_UNCHANGED)
            scenes.append(Scene(
                scene_id=entry["scene_id"], object_id=entry["object_id"],
                rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
                depth=(codes.astype(np.float64) * depth_step).astype(np.float32),
                positive_rects=scene["pos"].astype(np.float32), negative_rects=scene["neg"].astype(np.float32),
                path=Path(entry["path"]) if entry["path"] else None,
            ))
    except (KeyError, ValueError, cv2.error, AttributeError) as e:  # imdecode returns None on bad bytes
        raise DataError(f"scene pack {path} is corrupt or not a scene pack: {e}") from e
    return scenes
