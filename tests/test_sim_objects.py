"""The object library and the expert's rules (no MuJoCo needed)."""

import lgps_jax  # noqa: F401

from collections import Counter

import mujoco
import numpy as np
import pytest

from lgps_jax.sim.camera import Camera

from lgps_jax.sim.objects import ObjectSpec, Part, make_object, object_library
from lgps_jax.sim.rules import RULES, LabelConfig, extent, part_grasps, rule_for


def test_library_size_categories_variants():
    lib = object_library()
    assert len(lib) == 28
    counts = Counter(o.category for o in lib)
    assert len(counts) >= 8 and min(counts.values()) >= 3
    assert len({o.name for o in lib}) == 28
    # variants differ in proportions
    hammers = [o for o in lib if o.category == "hammer"]
    assert len({o.parts[0].size for o in hammers}) == len(hammers)


def test_library_is_deterministic_in_seed():
    a, b, c = object_library(0), object_library(0), object_library(1)
    assert a == b and a != c


def test_hammer_mass_is_in_the_head():
    for hammer in (o for o in object_library() if o.category == "hammer"):
        head = hammer.parts[hammer.part_index("head")].mass
        assert head > 0.6 * hammer.mass


@pytest.mark.parametrize("obj", object_library(), ids=lambda o: o.name)
def test_allowed_parts_fit_the_panda(obj):
    """Across its long axis (or at some angle for a round part) every allowed part fits 8 cm with margins."""
    cfg = LabelConfig()
    rule = rule_for(obj)
    for name in rule.grasp:
        part = obj.parts[obj.part_index(name)]
        # Lying in its object frame, seen from above.
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array(part.quat))
        pos = np.array(part.pos) + np.array([0.5, 0.0, 0.05])
        _, opening = part_grasps(Camera(), part.shape, part.size, pos, rot.reshape(3, 3), cfg)
        assert opening.min() <= cfg.max_opening, (obj.name, name, opening)


def test_extent_of_primitives():
    eye = np.eye(3)
    d = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(extent("box", (0.1, 0.02, 0.03), eye, d), [0.2, 0.06])
    np.testing.assert_allclose(extent("capsule", (0.01, 0.05, 0), eye, d), [0.02, 0.12])
    np.testing.assert_allclose(extent("cylinder", (0.01, 0.05, 0), eye, d), [0.02, 0.1])
    np.testing.assert_allclose(extent("ellipsoid", (0.1, 0.02, 0.03), eye, d), [0.2, 0.06])


def test_rules_name_existing_parts_and_errors():
    for obj in object_library():
        rule = rule_for(obj)
        assert rule.grasp and not set(rule.grasp) & set(rule.avoid)
    assert set(RULES) >= {o.category for o in object_library()}
    with pytest.raises(ValueError, match="category 'anvil'"):
        make_object("anvil", 0)
    with pytest.raises(ValueError, match="repeat"):
        ObjectSpec("x", "knife", (Part("a", "box", (0.01,) * 3, (0,) * 3, 0.1, (1,) * 4),) * 2)
    with pytest.raises(ValueError, match="shape 'cone'"):
        Part("a", "cone", (0.01,) * 3, (0,) * 3, 0.1, (1,) * 4)
    with pytest.raises(ValueError, match="mass"):
        Part("a", "box", (0.01,) * 3, (0,) * 3, 0.0, (1,) * 4)
    odd = ObjectSpec("odd_knife", "knife", (Part("grip", "box", (0.01,) * 3, (0,) * 3, 0.1, (1,) * 4),))
    with pytest.raises(ValueError, match=r"rule names parts \['handle', 'blade'\]"):
        rule_for(odd)
    with pytest.raises(KeyError, match="no rule for category"):
        rule_for(ObjectSpec("b", "box", odd.parts))
