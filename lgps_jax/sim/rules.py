"""The simulated expert: per category, the parts to grasp and the parts to avoid, and the labels it draws.

Labels are image grasps ``(K, 5)`` placed on a part's visible top surface, closing across the
part's long axis (or at several angles for a part seen end-on, such as an upright mug body), with
an opening that fits the part's cross-section plus a margin on each side. Positives go on allowed
parts where that opening fits the Panda; negatives on forbidden parts. A label is kept only where
the pixel under its centre shows its part, so occluded parts get no labels.
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np

from lgps_jax.geometry import wrap_angle
from lgps_jax.sim.camera import Camera, project, to_pixels
from lgps_jax.sim.objects import ObjectSpec


@dataclasses.dataclass(frozen=True)
class Rule:
    """An expert's preference for one category: part names to grasp, and to avoid."""

    grasp: tuple[str, ...]
    avoid: tuple[str, ...]


RULES = types.MappingProxyType({
    # The paper's motivating case: near the heavy head, or the hammer swings out of the hand.
    "hammer": Rule(grasp=("handle_near",), avoid=("handle_far", "head")),
    "knife": Rule(grasp=("handle",), avoid=("blade",)),
    "screwdriver": Rule(grasp=("handle",), avoid=("shaft", "tip")),
    "spatula": Rule(grasp=("handle",), avoid=("blade", "neck")),
    # A top-down pinch on a mug's handle twists the heavy body out; take the body.
    "mug": Rule(grasp=("body",), avoid=("handle",)),
    "brush": Rule(grasp=("handle",), avoid=("bristles",)),
    # Held by the cap, a full bottle can unscrew itself.
    "bottle": Rule(grasp=("body",), avoid=("cap", "neck")),
    "pliers": Rule(grasp=("handles",), avoid=("jaws",)),
})


def rule_for(obj: ObjectSpec) -> Rule:
    """The rule of ``obj``'s category, checked against its part names."""
    if obj.category not in RULES:
        raise KeyError(f"object {obj.name!r}: no rule for category {obj.category!r}; rules exist for {sorted(RULES)}")
    rule = RULES[obj.category]
    missing = [n for n in rule.grasp + rule.avoid if n not in obj.part_names]
    if missing:
        raise ValueError(f"object {obj.name!r}: rule names parts {missing}, but its parts are {obj.part_names}")
    return rule


@dataclasses.dataclass(frozen=True)
class LabelConfig:
    """How the expert draws labels.

    Attributes:
      samples_along: grasps per elongated part, spread along its axis.
      angles_round: grasps (closing angles) per part seen end-on.
      margin: free space (m) left on each side of the part inside the opening.
      jaw: finger pad size (m) across the closing axis; gives the rectangle's height.
      max_opening: the Panda's largest opening (m).
      elongation: a part counts as elongated when its seen half-length exceeds this multiple of its half-width.
    """

    samples_along: int = 5
    angles_round: int = 4
    margin: float = 0.008
    jaw: float = 0.02
    max_opening: float = 0.08
    elongation: float = 1.2


def extent(shape: str, size, rot, direction) -> np.ndarray:
    """Full width ``(D,)`` (m) of a primitive along unit world directions ``(D, 3)``.

    ``size`` are its MuJoCo half-sizes ``(3,)``, ``rot`` its world rotation ``(3, 3)`` (columns = local axes).
    """
    local = np.asarray(direction) @ np.asarray(rot)  # (D, 3): direction in the part's frame
    s = np.asarray(size)
    if shape == "box":
        return 2 * np.abs(local) @ s
    if shape == "ellipsoid":
        return 2 * np.sqrt((local**2) @ s**2)
    if shape == "sphere":
        return np.full(len(local), 2 * s[0])
    along = np.abs(local[:, 2])
    if shape == "cylinder":
        return 2 * (s[0] * np.sqrt(np.clip(1 - along**2, 0, 1)) + s[1] * along)
    if shape == "capsule":
        return 2 * (s[0] + s[1] * along)
    raise ValueError(f"shape {shape!r}; expected box, capsule, cylinder, ellipsoid or sphere")


def _long_axis(shape: str, size) -> tuple[int, float]:
    """(local axis index, half-length over which a grasp centre may slide)."""
    if shape in ("capsule", "cylinder"):
        return 2, float(size[1])
    if shape == "sphere":
        return 2, 0.0
    k = int(np.argmax(size))
    return k, float(size[k])


def part_grasps(camera: Camera, shape: str, size, pos, rot, config: LabelConfig = LabelConfig()):
    """Candidate labels on one part: (image grasps ``(N, 5)``, openings ``(N,)`` m before any clipping)."""
    pos, rot = np.asarray(pos, float), np.asarray(rot, float)
    k, half = _long_axis(shape, size)
    axis = rot[:, k]
    flat = np.array([axis[0], axis[1], 0.0])
    seen_half = half * np.linalg.norm(flat)
    across0 = np.array([-flat[1], flat[0], 0.0]) / max(np.linalg.norm(flat), 1e-9)
    if seen_half > config.elongation * extent(shape, size, rot, across0[None])[0] / 2:
        slide = max(half - (config.jaw / 2 if shape == "box" else 0.0), 0.0)
        centres = pos + np.linspace(-slide, slide, config.samples_along)[:, None] * axis
        closing = np.repeat(across0[None], config.samples_along, axis=0)
    else:
        phi = np.arange(config.angles_round) * np.pi / config.angles_round
        centres = np.repeat(pos[None], config.angles_round, axis=0)
        closing = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
    opening = extent(shape, size, rot, closing) + 2 * config.margin
    top = extent(shape, size, rot, np.array([[0.0, 0.0, 1.0]]))[0] / 2
    uv, depth = project(camera, centres + np.array([0.0, 0.0, top]))
    theta = wrap_angle(np.arctan2(closing[:, 1], closing[:, 0]))
    width = to_pixels(camera, np.minimum(opening, config.max_opening), depth)
    height = to_pixels(camera, config.jaw, depth)
    return np.concatenate([uv, theta[:, None], width[:, None], height[:, None]], axis=-1), opening


def label_object(
    camera: Camera, obj: ObjectSpec, part_pos, part_rot, parts_image, config: LabelConfig = LabelConfig()
):
    """The expert's labels on one view: (positives ``(K, 5)``, negatives ``(M, 5)``) float32 image grasps.

    ``part_pos`` ``(P, 3)`` / ``part_rot`` ``(P, 3, 3)``: world pose of each part (its visual geom),
    ``parts_image`` ``(H, W)``: the part segmentation (:class:`lgps_jax.sim.render.Frame`).
    """
    rule = rule_for(obj)
    parts_image = np.asarray(parts_image)
    if parts_image.shape != (camera.height, camera.width):
        raise ValueError(f"part image of shape {parts_image.shape}; expected {(camera.height, camera.width)}")
    out = {True: [], False: []}
    for positive, names in ((True, rule.grasp), (False, rule.avoid)):
        for name in names:
            i = obj.part_index(name)
            part = obj.parts[i]
            grasps, opening = part_grasps(camera, part.shape, part.size, part_pos[i], part_rot[i], config)
            col = np.rint(grasps[:, 0]).astype(int)
            row = np.rint(grasps[:, 1]).astype(int)
            inside = (col >= 0) & (col < camera.width) & (row >= 0) & (row < camera.height)
            seen = np.zeros(len(grasps), bool)
            seen[inside] = parts_image[row[inside], col[inside]] == i
            keep = seen & (opening <= config.max_opening) if positive else seen
            out[positive].append(grasps[keep])
    return tuple(np.concatenate(out[p]).reshape(-1, 5).astype(np.float32) for p in (True, False))
