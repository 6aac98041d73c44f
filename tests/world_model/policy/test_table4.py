"""Wilson intervals (reference values), the Table 4 layout and the action codec's round trip."""

from __future__ import annotations

import numpy as np
import pytest

from world_model.policy.actions import ActionCodec
from world_model.policy.table4 import format_table, task_entry, wilson


def test_wilson_reference_values():
    assert wilson(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)


def test_task_entry_keeps_each_episode_in_order():
    entry = task_entry([True, False, True])
    assert entry["successes"] == 2 and entry["per_episode"] == [True, False, True]


def test_table_has_the_papers_columns():
    rows = {"image_bc": {"tasks": {"close_box": task_entry([True, False]), "lid_off": task_entry([False])}}}
    text = format_table(rows, ["close_box", "take_off_scale", "lid_off"])
    assert "close box" in text and "weighing off" in text and "| image_bc | 50 [" in text


def test_action_codec_round_trip_near_pi():
    """Top-down grasps sit at |rotvec| = pi, where axis-angle wraps: the 6-D form does not."""
    a = np.array([[0.1, -0.2, 0.3, np.pi, 0.0, 0.0, 1.0], [0.0, 0.1, 0.2, 2.2, 2.2, 0.0, 0.0],
                  [0.3, 0.0, 0.1, 0.0, 0.3, -0.2, 1.0]], np.float32)
    codec = ActionCodec.fit(a)
    enc = codec.encode(a)
    enc[:, 9] = enc[:, 9] * 20 - 10                   # targets {0, 1} -> logits
    b = codec.decode(enc)
    from scipy.spatial.transform import Rotation

    assert np.allclose(b[:, :3], a[:, :3], atol=1e-5) and np.array_equal(b[:, 6], a[:, 6])
    ra, rb = Rotation.from_rotvec(a[:, 3:6]), Rotation.from_rotvec(b[:, 3:6])
    assert np.all((ra.inv() * rb).magnitude() < 1e-5)
