"""Half-turn twins of a top-down parallel gripper: the loss, the decoding and the draws' average."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from world_model.policy.actions import ActionCodec, action_loss


def top_down(yaw_deg: float) -> np.ndarray:
    """Rotation vector of the hand pointing down, fingers along yaw (robot.top_down's convention)."""
    return Rotation.from_euler("xyz", [np.pi, 0.0, np.radians(yaw_deg)]).as_rotvec()


SIDE = Rotation.from_euler("xyz", [np.pi, np.pi / 2, 0.0]).as_rotvec()     # approach axis horizontal


def actions(*rotvecs) -> np.ndarray:
    return np.array([[0.1, 0.0, 0.2, *r, 1.0] for r in rotvecs], np.float32)


def hand_yaw_deg(a: np.ndarray) -> float:
    m = Rotation.from_rotvec(a[3:6]).as_matrix()
    return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))


def test_twin_of_a_top_down_target_costs_nothing_with_twins_only():
    codec = ActionCodec.fit(actions(top_down(100)))
    target = codec.encode(actions(top_down(100)))
    twin = codec.encode(actions(top_down(-80)))             # the same grasp turned half a turn
    assert torch.allclose(twin[:, 3:9], -target[:, 3:9], atol=1e-6)
    assert action_loss(twin, target, half_turn_twins=True)[1]["rotation"] == pytest.approx(0.0, abs=1e-10)
    # without twins: mean((-t - t)^2) = 4 mean(t^2) = 4 * 2/6 (two unit columns in six numbers)
    assert action_loss(twin, target, half_turn_twins=False)[1]["rotation"] == pytest.approx(4 / 3, rel=1e-5)


def test_a_side_grasp_keeps_the_experts_own_turn():
    codec = ActionCodec.fit(actions(SIDE))
    target = codec.encode(actions(SIDE))
    twin = target.clone()
    twin[:, 3:9] *= -1
    assert action_loss(twin, target, half_turn_twins=True)[1]["rotation"] == pytest.approx(4 / 3, rel=1e-5)


def test_decoding_turns_a_top_down_hand_into_the_experts_yaw_range():
    a = actions(top_down(170), top_down(-150), top_down(100), top_down(30), SIDE)
    codec = ActionCodec.fit(a)
    out = codec.encode(a)
    out[:, 9] = 5.0
    yaws = [hand_yaw_deg(x) for x in codec.decode(out)]
    assert yaws[:4] == pytest.approx([-10, 30, 100, 30], abs=1e-3)        # 170 and -150 beyond 105: twins
    side = codec.decode(out)[4, 3:6]
    assert (Rotation.from_rotvec(side).inv() * Rotation.from_rotvec(SIDE)).magnitude() < 1e-5
    old = ActionCodec(mean=codec.mean, spread=codec.spread)                 # a run trained before twins
    assert not old.half_turn_twins and hand_yaw_deg(old.decode(out)[0]) == pytest.approx(170, abs=1e-3)


def test_average_of_twin_draws_is_a_grasp_not_a_cancellation():
    a = actions(top_down(89), top_down(-91))                  # two draws either side of a cut
    codec = ActionCodec.fit(a)
    out = codec.encode(a)
    avg = codec.average(out)
    assert avg.shape == (1, 10)
    assert torch.allclose(avg[0, 3:9], out[0, 3:9], atol=1e-6)
    assert ActionCodec(codec.mean, codec.spread).average(out)[0, 3:9].abs().max() < 1e-6   # old: they cancel


def knife_targets(headings: np.ndarray) -> np.ndarray:
    """The put-knife expert's grasp: the hand's yaw is the knife's heading modulo 180 degrees, in
    [-90, 90) (knife.wrap), which jumps by 180 degrees where the heading crosses +-90."""
    yaws = (np.degrees(headings) + 90) % 180 - 90
    return actions(*[top_down(y) for y in yaws])


@pytest.mark.parametrize("twins", [True, False])
def test_a_network_learns_the_grasp_across_the_cut_with_twins(twins):
    """A small MLP from the knife's heading to the expert's grasp: with twins the rotation near the
    expert's cut comes out right up to the half turn; without, the two sides blur into each other."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    train = rng.uniform(-np.pi, np.pi, 512)
    codec = ActionCodec.fit(knife_targets(train), half_turn_twins=twins)
    x = torch.tensor(np.stack([np.cos(train), np.sin(train)], 1), dtype=torch.float32)
    y = codec.encode(knife_targets(train))
    net = torch.nn.Sequential(torch.nn.Linear(2, 64), torch.nn.Tanh(), torch.nn.Linear(64, 10))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(600):
        loss, _ = action_loss(net(x), y, half_turn_twins=twins)
        opt.zero_grad()
        loss.backward()
        opt.step()
    near_cut = np.radians([86.0, 88.0, 92.0, 94.0, -86.0, -88.0, -92.0, -94.0])
    with torch.no_grad():
        got = codec.decode(net(torch.tensor(np.stack([np.cos(near_cut), np.sin(near_cut)], 1), dtype=torch.float32)))
    want = knife_targets(near_cut)
    off = [abs((hand_yaw_deg(g) - hand_yaw_deg(w) + 90) % 180 - 90) for g, w in zip(got, want)]   # modulo the twin
    assert (max(off) < 2) if twins else (max(off) > 15)      # measured: 0.2 and 25 degrees
