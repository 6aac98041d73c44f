"""The action codec: the hand as approach axis + finger line + side (a parallel gripper's half-turn
twins share the first two), decoding into the experts' yaw range, the draws' average, and old runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from world_model.policy.actions import AXIS, LINE, OUT_DIM, ROT, SIDE, ActionCodec, action_loss


def top_down(yaw_deg: float) -> np.ndarray:
    """Rotation vector of the hand pointing down, fingers along yaw (robot.top_down's convention)."""
    return Rotation.from_euler("xyz", [np.pi, 0.0, np.radians(yaw_deg)]).as_rotvec()


SIDE_GRASP = Rotation.from_euler("xyz", [np.pi, np.pi / 2, 0.0]).as_rotvec()     # approach axis horizontal


def actions(*rotvecs) -> np.ndarray:
    return np.array([[0.1, 0.0, 0.2, *r, 1.0] for r in rotvecs], np.float32)


def hand_yaw_deg(a: np.ndarray) -> float:
    m = Rotation.from_rotvec(a[3:6]).as_matrix()
    return float(np.degrees(np.arctan2(m[1, 0], m[0, 0])))


def turned(a: np.ndarray, deg: float) -> float:
    """Degrees between two actions' hand rotations."""
    return float(np.degrees((Rotation.from_rotvec(a[3:6]).inv() * Rotation.from_rotvec(deg)).magnitude()))


def test_hand_computed_encoding_of_a_top_down_hand():
    """top_down(0): x = (1, 0, 0), z = (0, 0, -1); x x^T has one non-zero entry; SIDE_HINT made
    orthogonal to z is (1, -1, 0) / sqrt(2), so x . u > 0: side 1."""
    t = ActionCodec.fit(actions(top_down(0))).encode(actions(top_down(0)))[0]
    assert t.shape == (OUT_DIM,)
    assert torch.allclose(t[AXIS], torch.tensor([0.0, 0.0, -1.0]), atol=1e-6)
    assert torch.allclose(t[LINE], torch.tensor([1.0, 0, 0, 0, 0, 0]), atol=1e-6)
    assert t[SIDE].item() == 1.0
    # yaw 90: x = (0, 1, 0), x . u = -1/sqrt(2) < 0; the line's (y, y) entry
    t = ActionCodec.fit(actions(top_down(90))).encode(actions(top_down(90)))[0]
    assert torch.allclose(t[LINE], torch.tensor([0.0, 1, 0, 0, 0, 0]), atol=1e-6) and t[SIDE].item() == 0.0


def test_twins_share_axis_and_line_and_differ_in_side_only():
    codec = ActionCodec.fit(actions(top_down(100)))
    target = codec.encode(actions(top_down(100)))
    twin = codec.encode(actions(top_down(-80)))             # the same grasp turned half a turn
    assert torch.allclose(twin[:, ROT], target[:, ROT], atol=1e-6)
    assert twin[0, SIDE] != target[0, SIDE]
    assert action_loss(twin, target)[1]["rotation"] == pytest.approx(0.0, abs=1e-10)


def test_round_trip_of_any_hand_and_into_the_experts_yaw_range():
    rots = Rotation.random(64, random_state=3).as_rotvec()
    a = actions(*rots, top_down(170), top_down(-150), top_down(100), top_down(30), SIDE_GRASP)
    codec = ActionCodec.fit(a)
    back = codec.decode(codec.encode(a))
    assert np.abs(back[:, :3] - a[:, :3]).max() < 1e-5 and (back[:, 6] == a[:, 6]).all()
    for got, want in zip(back[:64], a[:64]):
        m = Rotation.from_rotvec(want[3:6]).as_matrix()
        yaw = np.degrees(np.arctan2(m[1, 0], m[0, 0]))
        turn = 180.0 if m[2, 2] < -0.5 and abs(yaw) > 105 else 0.0       # a top-down hand beyond +-105: its twin
        assert turned(got, want[3:6]) == pytest.approx(turn, abs=1e-3)
    assert [hand_yaw_deg(x) for x in back[64:68]] == pytest.approx([-10, 30, 100, 30], abs=1e-3)
    assert turned(back[68], SIDE_GRASP) < 1e-3


def test_the_side_logit_picks_the_sign_of_the_fingers():
    a = actions(top_down(-90), SIDE_GRASP)
    codec = ActionCodec.fit(a)
    out = codec.encode(a)
    out[:, SIDE] = 1.0 - 2 * out[:, SIDE]                      # logits for the other side
    back = codec.decode(out)
    assert hand_yaw_deg(back[0]) == pytest.approx(90, abs=1e-3)
    assert turned(back[1], SIDE_GRASP) == pytest.approx(180, abs=1e-3)   # a side grasp: the other posture, as asked


def test_average_of_twin_draws_is_a_grasp_not_a_cancellation():
    a = actions(top_down(89), top_down(-91))                  # two draws either side of a cut
    codec = ActionCodec.fit(a)
    out = codec.encode(a)
    out[:, SIDE] = torch.tensor([-2.0, 1.0])                # yaw 89: x . u < 0, side 0 on average
    avg = codec.average(out)
    assert avg.shape == (1, OUT_DIM) and torch.allclose(avg[0, ROT], out[0, ROT], atol=1e-6)
    assert hand_yaw_deg(codec.decode(avg)[0]) == pytest.approx(89, abs=1e-3)


def knife_targets(headings: np.ndarray) -> np.ndarray:
    """The put-knife expert's grasp: the hand's yaw is the knife's heading modulo 180 degrees, in
    [-90, 90) (knife.wrap), which jumps by 180 degrees where the heading crosses +-90."""
    yaws = (np.degrees(headings) + 90) % 180 - 90
    return actions(*[top_down(y) for y in yaws])


def inputs(headings: np.ndarray, task: int) -> torch.Tensor:
    """The heading's cos and sin and a one-hot task: 0 knife, 1 jar (twists to -90), 2 box (+90)."""
    onehot = np.eye(3)[np.full(len(headings), task)]
    return torch.tensor(np.concatenate([np.cos(headings)[:, None], np.sin(headings)[:, None], onehot], 1),
                        dtype=torch.float32)


def fit_mlp(plain_rot6: bool = False):
    """A small MLP from (heading, task) to the experts' grasps: the knife's (a cut at +-90 degrees)
    and two habits at the cut itself, open jar's -90 and close box's +90 whatever the heading.
    `plain_rot6`: the same net regressing the 6-D rotation (two matrix columns) instead, for contrast."""
    torch.manual_seed(0)
    h = np.random.default_rng(0).uniform(-np.pi, np.pi, 3 * 256)
    x = torch.cat([inputs(h[:256], 0), inputs(h[256:512], 1), inputs(h[512:], 2)])
    a = np.concatenate([knife_targets(h[:256]), actions(*[top_down(-90)] * 256), actions(*[top_down(90)] * 256)])
    codec = ActionCodec.fit(a)
    y = rot6(a) if plain_rot6 else codec.encode(a)
    net = torch.nn.Sequential(torch.nn.Linear(5, 64), torch.nn.Tanh(), torch.nn.Linear(64, y.shape[1]))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(800):
        loss = torch.nn.functional.mse_loss(net(x), y) if plain_rot6 else action_loss(net(x), y)[0]
        opt.zero_grad()
        loss.backward()
        opt.step()
    return codec, net


def rot6(a: np.ndarray) -> torch.Tensor:
    return torch.tensor(Rotation.from_rotvec(a[:, 3:6]).as_matrix()[:, :, :2].transpose(0, 2, 1).reshape(-1, 6),
                        dtype=torch.float32)


def from_rot6(r: torch.Tensor) -> np.ndarray:
    """[B, 6] -> [B, 7] actions (Gram-Schmidt), position and gripper zero."""
    b1 = torch.nn.functional.normalize(r[:, :3], dim=1)
    b2 = torch.nn.functional.normalize(r[:, 3:] - (b1 * r[:, 3:]).sum(1, keepdim=True) * b1, dim=1)
    m = torch.stack([b1, b2, torch.cross(b1, b2, dim=1)], dim=2).numpy()
    return np.concatenate([np.zeros((len(m), 3)), Rotation.from_matrix(m).as_rotvec(), np.zeros((len(m), 1))], 1)


def knife_error_near_cut(codec, net, plain_rot6: bool) -> float:
    near_cut = np.radians([86.0, 88.0, 92.0, 94.0, -86.0, -88.0, -92.0, -94.0])
    with torch.no_grad():
        out = net(inputs(near_cut, 0))
    knife = from_rot6(out) if plain_rot6 else codec.decode(out)
    off = [abs((hand_yaw_deg(g) - hand_yaw_deg(w) + 90) % 180 - 90) for g, w in zip(knife, knife_targets(near_cut))]
    return max(off)                                            # modulo the twin: either is a grasp


def test_a_network_learns_the_grasp_across_the_cut_and_keeps_the_habits():
    """The axis and line are continuous where the expert's yaw jumps: near the knife's cut the grasp
    comes out right up to the half turn, while the 6-D rotation blurs the two sides (measured: 1 and
    40 degrees). The jar's -90 and the box's +90 come back as the expert's, not as their twins."""
    codec, net = fit_mlp()
    assert knife_error_near_cut(codec, net, False) < 5
    with torch.no_grad():
        near_cut = np.radians([86.0, 88.0, 92.0, 94.0, -86.0, -88.0, -92.0, -94.0])
        jar, box = codec.decode(net(inputs(near_cut, 1))), codec.decode(net(inputs(near_cut, 2)))
    assert [hand_yaw_deg(j) for j in jar] == pytest.approx([-90] * 8, abs=3)       # not +90, its twin
    assert [hand_yaw_deg(b) for b in box] == pytest.approx([90] * 8, abs=3)
    assert knife_error_near_cut(*fit_mlp(plain_rot6=True), True) > 15


def test_a_run_from_before_the_axis_line_rotation_is_named_as_such(tmp_path):
    """A checkpoint whose codec has no 'rotation' entry (10 or 11 outputs: the 6-D rotation):
    InputError that says why it does not load and what to do, not a bare state-dict mismatch."""
    from dataengine.errors import InputError
    from world_model.policy.protocol import make_policy
    from world_model.policy.run_folder import load_policy, save_run

    cfg = {"model": "image_bc", "preset": "tiny"}
    model = make_policy(cfg)
    model.head[-1] = torch.nn.Linear(model.head[-1].in_features, 11)      # the old action layout
    codec = {"mean": [0.0] * 3, "spread": [1.0] * 3, "half_turn_twins": True}
    save_run(tmp_path / "old", 1, model, {"policy": cfg, "codec": codec}, [])
    with pytest.raises(InputError, match="older version.*train it again"):
        load_policy(tmp_path / "old")
