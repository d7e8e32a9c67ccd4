"""The simulated preference dataset, written in the Cornell layout so the Cornell loader reads it unchanged.

``root/NN/pcdXXXX{r.png, d.tiff, cpos.txt, cneg.txt}`` (``d.tiff``: float32 metres), plus per scene
``pcdXXXXsim.json`` (camera, object, category, rule, pose, seed) and ``pcdXXXXparts.png`` (uint8:
0 = background, ``k + 1`` = part ``k`` of the JSON's ``parts``), and ``root/objects.csv``.
Scene numbers start at 100, as in Cornell's folder 01; folder ``NN`` holds numbers ``NN00-NN99``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import tifffile

from lgps_jax.geometry import grasp_to_rect
from lgps_jax.sim.drop import DropConfig, drop_object
from lgps_jax.sim.objects import ObjectSpec, object_library
from lgps_jax.sim.render import Frame, render
from lgps_jax.sim.rules import LabelConfig, label_object, rule_for
from lgps_jax.sim.scene import SceneConfig, SimScene, build_scene


@dataclasses.dataclass(frozen=True)
class DatasetConfig:
    """The dataset.

    Attributes:
      n_scenes: views in all, spread over the objects as evenly as possible (91 over 28, as in the paper).
      seed: everything (object variants, drops) follows from it.
      max_attempts: drops tried per view until one comes to rest showing at least one positive label.
      scene, drop, labels: the work cell, the drop, the expert.
    """

    n_scenes: int = 91
    seed: int = 0
    max_attempts: int = 5
    scene: SceneConfig = SceneConfig()
    drop: DropConfig = DropConfig()
    labels: LabelConfig = LabelConfig()


@dataclasses.dataclass(frozen=True, eq=False)
class SimView:
    """One labelled view.

    Attributes:
      frame: the rendered RGB, depth (m) and part image.
      positives, negatives: ``(K, 5)`` float32 image grasps.
      object_pose: ``(7,)`` settled pose [x y z qw qx qy qz].
      seed: the drop seed that produced it.
    """

    frame: Frame
    positives: np.ndarray
    negatives: np.ndarray
    object_pose: np.ndarray
    seed: int


def views_per_object(n_objects: int, n_scenes: int) -> list[int]:
    """How many views each object gets: ``n_scenes`` spread evenly, the first objects one more."""
    if n_objects <= 0 or n_scenes < n_objects:
        raise ValueError(f"{n_scenes} scenes over {n_objects} objects; expected at least one view per object")
    base, extra = divmod(n_scenes, n_objects)
    return [base + (i < extra) for i in range(n_objects)]


def scene_id(number: int) -> tuple[str, str]:
    """(folder, scene id) of scene ``number``: 123 -> ('01', 'pcd0123')."""
    return f"{number // 100:02d}", f"pcd{number:04d}"


def make_view(scene: SimScene, seed: int, config: DatasetConfig = DatasetConfig()) -> SimView:
    """Drops ``scene``'s object (trying seeds ``seed, seed + 1, ...``), renders it and labels it."""
    for attempt in range(config.max_attempts):
        try:
            data = drop_object(scene, seed + attempt, config.drop)
        except RuntimeError:  # it kept rolling: drop it again
            continue
        frame = render(scene, data)
        pos, neg = label_object(
            scene.camera, scene.obj, data.geom_xpos[scene.visual_geoms],
            data.geom_xmat[scene.visual_geoms].reshape(-1, 3, 3), frame.parts, config.labels,
        )
        if len(pos):
            return SimView(frame, pos, neg, data.qpos[scene.object_qpos].copy(), seed + attempt)
    raise RuntimeError(
        f"object {scene.obj.name!r}: no resting drop with a positive label in {config.max_attempts} drops "
        f"from seed {seed}; expected it to come to rest with its allowed parts visible and graspable"
    )


def _write_rects(path: Path, grasps: np.ndarray) -> None:
    corners = grasp_to_rect(np.asarray(grasps, np.float64)).reshape(-1, 2)
    path.write_text("".join(f"{x:.2f} {y:.2f}\n" for x, y in corners))


def write_view(folder: Path, sid: str, scene: SimScene, view: SimView, object_id: int) -> None:
    """Writes one view's files into ``folder``."""
    frame = view.frame
    if not cv2.imwrite(str(folder / f"{sid}r.png"), frame.rgb[..., ::-1]):
        raise OSError(f"{folder / f'{sid}r.png'}: could not be written")
    tifffile.imwrite(folder / f"{sid}d.tiff", frame.depth.astype(np.float32))
    cv2.imwrite(str(folder / f"{sid}parts.png"), (frame.parts + 1).astype(np.uint8))
    _write_rects(folder / f"{sid}cpos.txt", view.positives)
    _write_rects(folder / f"{sid}cneg.txt", view.negatives)
    rule = rule_for(scene.obj)
    meta = {
        "scene": sid,
        "object_id": object_id,
        "object_name": scene.obj.name,
        "category": scene.obj.category,
        "parts": [dataclasses.asdict(p) for p in scene.obj.parts],
        "rule": dataclasses.asdict(rule),
        "object_pose": view.object_pose.tolist(),
        "seed": view.seed,
        "camera": scene.camera.to_dict(),
        "depth_units": "metres",
    }
    (folder / f"{sid}sim.json").write_text(json.dumps(meta, indent=1))


def write_dataset(
    root: str | Path,
    config: DatasetConfig = DatasetConfig(),
    objects: tuple[ObjectSpec, ...] | None = None,
    menagerie_root: str | Path | None = None,
    progress=None,
) -> list[str]:
    """Generates and writes the whole dataset under ``root``; returns the scene ids.

    ``objects`` defaults to :func:`object_library` of ``config.seed``; ``progress`` wraps the object
    iterator (e.g. ``tqdm.tqdm``).
    """
    root = Path(root)
    objects = object_library(config.seed) if objects is None else objects
    counts = views_per_object(len(objects), config.n_scenes)
    rows, number = [], 100
    items = list(enumerate(zip(objects, counts)))
    for object_id, (obj, n_views) in progress(items) if progress else items:
        scene = build_scene(obj, config.scene, menagerie_root)
        for v in range(n_views):
            folder, sid = scene_id(number)
            (root / folder).mkdir(parents=True, exist_ok=True)
            seed = int(np.random.SeedSequence([config.seed, object_id, v]).generate_state(1)[0])
            write_view(root / folder, sid, scene, make_view(scene, seed, config), object_id)
            rows.append((sid, object_id, obj.name))
            number += 1
    with (root / "objects.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["scene", "object_id", "object_name"])
        writer.writerows(rows)
    return [r[0] for r in rows]
