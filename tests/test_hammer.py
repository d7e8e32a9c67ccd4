"""The hammer trial's pieces: the expert's two labels, the part rule, and what physics makes of them."""

import lgps_jax  # noqa: F401
import lgps_jax.sim  # noqa: F401  (sets MUJOCO_GL before mujoco loads)

import numpy as np
import pytest

from lgps_jax.demo import DemoConfig, allowed, expert_pair, make_executor, parts_at, rest_data, touches, view_seed
from lgps_jax.sim.dataset import make_view
from lgps_jax.sim.objects import make_object
from lgps_jax.sim.scene import build_scene


@pytest.fixture(scope="module")
def hammer(menagerie_root):
    scene = build_scene(make_object("hammer", 0), menagerie_root=menagerie_root)
    view = make_view(scene, view_seed(0, 0), DemoConfig().dataset)
    return scene, view


def test_parts_at_tolerance_and_outside():
    parts = np.full((20, 30), -1, np.int16)
    parts[5:10, 5:10] = 0
    parts[5:10, 20:25] = 1
    xy = np.array([[7, 7], [11.2, 7], [13, 7], [22, 8], [-3, 7], [np.nan, 1]])
    np.testing.assert_array_equal(parts_at(parts, xy, tolerance=2.5), [0, 0, -1, 1, -1, -1])
    np.testing.assert_array_equal(parts_at(parts, xy, tolerance=0.0), [0, -1, -1, 1, -1, -1])
    with pytest.raises(ValueError, match="no part pixel"):
        parts_at(np.full((4, 4), -1), xy, 1.0)


def test_allowed_follows_the_rule():
    obj = make_object("hammer", 0)  # parts: head, handle_near, handle_far; the rule grasps handle_near only
    np.testing.assert_array_equal(allowed(obj, np.array([0, 1, 2, -1])), [False, True, False, False])


def test_touches_covers_the_rectangle():
    parts = np.full((40, 40), -1, np.int16)
    parts[18:22, 30:34] = 2
    grasps = np.array([[20, 20, 0.0, 24, 6], [20, 20, 0.0, 12, 6], [20, 20, np.pi / 2 - 1e-3, 24, 6]])
    # closing along x reaches column 32 only when 24 px wide; turned 90 degrees it spans rows instead
    np.testing.assert_array_equal(touches(parts, grasps, [2]), [True, False, False])
    np.testing.assert_array_equal(touches(parts, grasps, [0]), [False, False, False])


def test_expert_pair_near_head_and_far_end(hammer):
    scene, view = hammer
    grasps, is_positive = expert_pair(scene, view)
    assert grasps.shape == (2, 5) and is_positive.tolist() == [True, False]
    part = parts_at(view.frame.parts, grasps[:, :2], DemoConfig().part_tolerance)
    assert [scene.obj.part_names[p] for p in part] == ["handle_near", "handle_far"]
    head = scene.obj.part_index("head")
    assert not touches(view.frame.parts, grasps[:1], [head])[0]  # its jaws clear the head
    head_xy = np.argwhere(view.frame.parts == head).mean(axis=0)[::-1]
    d = np.linalg.norm(grasps[:, :2] - head_xy, axis=1)
    # of all the rule's labels on each part, the closest clear positive and the farthest negative
    far = parts_at(view.frame.parts, view.negatives[:, :2], 3.0) == scene.obj.part_index("handle_far")
    assert d[1] == pytest.approx(np.linalg.norm(view.negatives[far, :2] - head_xy, axis=1).max(), abs=1.0)
    assert d[0] < d[1] / 2


def test_near_head_lifts_far_end_does_not(hammer):
    """The paper's motivation in physics: held at the far end, the heavy head swings it out of the grip."""
    scene, view = hammer
    grasps, _ = expert_pair(scene, view)
    config = DemoConfig()
    outcome, controls = make_executor(scene, 2, config.plan, config.outcome, "c")(scene, rest_data(scene, view), grasps,
                                                                                 view.frame.depth)
    assert controls.shape[0] == 2
    assert np.asarray(outcome.success).tolist() == [True, False]
    assert float(outcome.height[0]) > 0.12
    assert float(outcome.max_tilt[1]) > 2 * float(outcome.max_tilt[0])  # the far-end grip swings


def test_expert_pair_needs_both_labels(hammer):
    scene, view = hammer
    empty = type(view)(view.frame, view.positives, view.negatives[:0], view.object_pose, view.seed)
    with pytest.raises(ValueError, match="0 negative labels"):
        expert_pair(scene, empty)


def test_executor_rejects_unknown_backend(hammer):
    scene, _ = hammer
    with pytest.raises(ValueError, match="expected 'c' or 'mjx'"):
        make_executor(scene, 1, DemoConfig().plan, DemoConfig().outcome, "gpu")
