"""The simulated object library: tools and household objects built from named primitive parts.

Each object is one rigid body made of parts; every part has its own mass, so the centre of mass is
where the physics puts it (a hammer's heavy head, a full bottle's body), not at the middle. Object
frames: elongated tools lie along their x axis, upright objects (mugs) stand along z.

Sizes are MuJoCo half-sizes (metres): box ``(hx, hy, hz)``; capsule and cylinder ``(radius,
half_length, 0)`` along the part's z axis; ellipsoid radii ``(rx, ry, rz)``; sphere ``(r, 0, 0)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

SHAPES = ("box", "capsule", "cylinder", "ellipsoid", "sphere")

# A part's own frame turned so that its z axis (capsule / cylinder axis) runs along object x or y.
ALONG_X = (0.7071067811865476, 0.0, 0.7071067811865476, 0.0)
ALONG_Y = (0.7071067811865476, -0.7071067811865476, 0.0, 0.0)
UPRIGHT = (1.0, 0.0, 0.0, 0.0)


@dataclasses.dataclass(frozen=True)
class Part:
    """One named primitive of an object, in the object's frame.

    Attributes:
      name: unique within the object; rules refer to it.
      shape: one of ``SHAPES``.
      size: MuJoCo half-sizes ``(3,)`` (see the module docstring).
      pos: centre ``(3,)`` in the object frame (metres).
      quat: orientation ``(w, x, y, z)`` in the object frame.
      mass: kilograms.
      rgba: colour.
    """

    name: str
    shape: str
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    mass: float
    rgba: tuple[float, float, float, float]
    quat: tuple[float, float, float, float] = UPRIGHT

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(f"part {self.name!r}: shape {self.shape!r}; expected one of {SHAPES}")
        if not self.mass > 0:
            raise ValueError(f"part {self.name!r}: mass {self.mass!r} kg; expected > 0")
        if len(self.size) != 3 or min(self.size[: _n_size(self.shape)]) <= 0:
            raise ValueError(f"part {self.name!r}: size {self.size!r}; expected positive half-sizes")


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """One object of the library.

    Attributes:
      name: e.g. ``"hammer_2"`` (category + variant).
      category: e.g. ``"hammer"``; selects the expert's rule (:mod:`lgps_jax.sim.rules`).
      parts: the object's parts, names unique.
    """

    name: str
    category: str
    parts: tuple[Part, ...]

    def __post_init__(self):
        names = [p.name for p in self.parts]
        if not names:
            raise ValueError(f"object {self.name!r}: no parts; expected at least one")
        if len(set(names)) != len(names):
            raise ValueError(f"object {self.name!r}: part names {names} repeat; expected unique names")

    @property
    def part_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parts)

    @property
    def mass(self) -> float:
        return float(sum(p.mass for p in self.parts))

    def part_index(self, name: str) -> int:
        if name not in self.part_names:
            raise KeyError(f"object {self.name!r} has no part {name!r}; its parts are {self.part_names}")
        return self.part_names.index(name)


def _n_size(shape: str) -> int:
    return {"box": 3, "ellipsoid": 3, "capsule": 2, "cylinder": 2, "sphere": 1}[shape]


def bounding_radius(obj: ObjectSpec) -> float:
    """Radius (metres) of a sphere about the object origin that holds every part."""
    return float(max(np.linalg.norm(p.pos) + np.linalg.norm(p.size) + (p.size[1] if p.shape == "capsule" else 0)
                     for p in obj.parts))


# ----------------------------------------------------------------------------------------------
# Category builders. Each takes a variant's random generator and returns its parts; the draws set
# proportions, sizes and colours. Parts to be grasped stay thinner than the Panda's 8 cm opening
# minus the label margin, which tests/test_sim_objects.py checks for the whole library.

_METAL = (0.55, 0.57, 0.6, 1.0)
_STEEL = (0.75, 0.77, 0.8, 1.0)


def _colour(rng: np.random.Generator) -> tuple[float, float, float, float]:
    palette = np.array([
        [0.80, 0.15, 0.12], [0.12, 0.35, 0.80], [0.95, 0.70, 0.10], [0.10, 0.60, 0.25],
        [0.55, 0.30, 0.15], [0.20, 0.20, 0.22], [0.85, 0.40, 0.05], [0.50, 0.15, 0.60],
    ])
    r, g, b = palette[rng.integers(len(palette))] * rng.uniform(0.85, 1.0)
    return (float(r), float(g), float(b), 1.0)


def _hammer(rng):
    length = rng.uniform(0.24, 0.32)  # handle length
    r = rng.uniform(0.011, 0.014)
    head_w = rng.uniform(0.045, 0.06)  # half-length of the head, across the handle
    head_t = rng.uniform(0.013, 0.017)
    half = length / 4
    colour = _colour(rng)
    return (
        Part("head", "box", (head_t, head_w, head_t), (length / 2 + head_t, 0.0, 0.0), rng.uniform(0.35, 0.5), _METAL),
        Part("handle_near", "capsule", (r, half - r / 2, 0), (half, 0.0, 0.0), 0.05, colour, ALONG_X),
        Part("handle_far", "capsule", (r, half - r / 2, 0), (-half, 0.0, 0.0), 0.05, colour, ALONG_X),
    )


def _knife(rng):
    blade = rng.uniform(0.06, 0.09)
    handle = rng.uniform(0.045, 0.06)
    return (
        Part("blade", "box", (blade, rng.uniform(0.01, 0.016), 0.0015), (blade, 0.0, 0.0), 0.04, _STEEL),
        Part("handle", "box", (handle, rng.uniform(0.009, 0.012), rng.uniform(0.007, 0.009)), (-handle, 0.0, 0.0),
             rng.uniform(0.05, 0.08), _colour(rng)),
    )


def _screwdriver(rng):
    handle = rng.uniform(0.045, 0.06)
    shaft = rng.uniform(0.04, 0.07)
    r = rng.uniform(0.013, 0.017)
    return (
        # A cylinder, so that its (box) collision stand-in keeps it from rolling off the table.
        Part("handle", "cylinder", (r, handle, 0), (-handle, 0.0, 0.0), rng.uniform(0.06, 0.09), _colour(rng), ALONG_X),
        Part("shaft", "capsule", (0.0035, shaft, 0), (shaft, 0.0, 0.0), 0.02, _STEEL, ALONG_X),
        Part("tip", "box", (0.008, 0.004, 0.0015), (2 * shaft + 0.008, 0.0, 0.0), 0.005, _STEEL),
    )


def _spatula(rng):
    handle = rng.uniform(0.06, 0.08)
    neck = rng.uniform(0.02, 0.03)
    blade = rng.uniform(0.035, 0.05)
    colour = _colour(rng)
    return (
        Part("handle", "box", (handle, rng.uniform(0.008, 0.011), 0.006), (-handle, 0.0, 0.0), 0.04, colour),
        Part("neck", "capsule", (0.004, neck, 0), (neck, 0.0, 0.0), 0.01, _STEEL, ALONG_X),
        Part("blade", "box", (blade, rng.uniform(0.03, 0.04), 0.002), (2 * neck + blade, 0.0, 0.0), 0.03, colour),
    )


def _mug(rng):
    r = rng.uniform(0.027, 0.031)
    h = rng.uniform(0.04, 0.05)
    colour = _colour(rng)
    return (
        Part("body", "cylinder", (r, h, 0), (0.0, 0.0, h), rng.uniform(0.2, 0.3), colour),
        Part("handle", "box", (0.012, 0.005, h * 0.6), (r + 0.012, 0.0, h), 0.03, colour),
    )


def _brush(rng):
    handle = rng.uniform(0.06, 0.08)
    head = rng.uniform(0.025, 0.035)
    return (
        Part("handle", "box", (handle, rng.uniform(0.008, 0.012), 0.008), (-handle, 0.0, 0.0), 0.04, _colour(rng)),
        Part("ferrule", "box", (0.01, 0.016, 0.01), (0.01, 0.0, 0.0), 0.03, _METAL),
        Part("bristles", "box", (head, rng.uniform(0.018, 0.024), 0.012), (0.02 + head, 0.0, 0.002), 0.02,
             (0.9, 0.85, 0.7, 1.0)),
    )


def _bottle(rng):
    r = rng.uniform(0.022, 0.027)
    body = rng.uniform(0.05, 0.07)
    neck = 0.015
    return (
        Part("body", "cylinder", (r, body, 0), (0.0, 0.0, 0.0), rng.uniform(0.25, 0.4), _colour(rng), ALONG_X),
        Part("neck", "cylinder", (0.011, neck, 0), (body + neck, 0.0, 0.0), 0.01, (0.9, 0.9, 0.95, 1.0), ALONG_X),
        Part("cap", "cylinder", (0.013, 0.008, 0), (body + 2 * neck + 0.008, 0.0, 0.0), 0.01, _colour(rng), ALONG_X),
    )


def _pliers(rng):
    handle = rng.uniform(0.05, 0.065)
    jaw = rng.uniform(0.025, 0.035)
    colour = _colour(rng)
    return (
        Part("handles", "box", (handle, rng.uniform(0.012, 0.016), 0.006), (-handle, 0.0, 0.0), 0.06, colour),
        Part("pivot", "cylinder", (0.011, 0.007, 0), (0.005, 0.0, 0.0), 0.03, _METAL),
        Part("jaws", "box", (jaw, 0.008, 0.006), (0.01 + jaw, 0.0, 0.0), rng.uniform(0.08, 0.12), _METAL),
    )


CATEGORY_BUILDERS = {
    "hammer": _hammer,
    "knife": _knife,
    "screwdriver": _screwdriver,
    "spatula": _spatula,
    "mug": _mug,
    "brush": _brush,
    "bottle": _bottle,
    "pliers": _pliers,
}

# 28 objects, as in the paper's second dataset.
DEFAULT_COUNTS = (
    ("hammer", 4), ("knife", 4), ("screwdriver", 4), ("pliers", 4),
    ("spatula", 3), ("mug", 3), ("brush", 3), ("bottle", 3),
)


def make_object(category: str, variant: int, seed: int = 0) -> ObjectSpec:
    """One object: ``category``'s builder drawn with a generator seeded by ``(seed, category, variant)``."""
    if category not in CATEGORY_BUILDERS:
        raise ValueError(f"category {category!r}; expected one of {sorted(CATEGORY_BUILDERS)}")
    key = sorted(CATEGORY_BUILDERS).index(category)
    rng = np.random.default_rng([seed, key, variant])
    return ObjectSpec(f"{category}_{variant}", category, CATEGORY_BUILDERS[category](rng))


def object_library(seed: int = 0, counts=DEFAULT_COUNTS) -> tuple[ObjectSpec, ...]:
    """The whole library, ``counts`` = ``((category, n_variants), ...)``; deterministic in ``seed``."""
    return tuple(make_object(category, v, seed) for category, n in counts for v in range(n))
