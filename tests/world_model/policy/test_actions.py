"""Half-turn twins of a top-down parallel gripper: the loss, the decoding and the draws' average."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from world_model.policy.actions import ActionCodec, action_loss, yaw_ranges_of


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


def test_yaw_ranges_are_each_tasks_top_down_yaws():
    a = actions(top_down(-89), top_down(10), top_down(89), top_down(-90), top_down(30), SIDE)
    ranges = yaw_ranges_of(a, ["knife", "knife", "knife", "jar", "jar", "water"])
    assert set(ranges) == {"knife", "jar"}                                   # a side grasp has no yaw range
    assert np.degrees(ranges["knife"]) == pytest.approx([-89, 89], abs=1e-4)
    assert np.degrees(ranges["jar"]) == pytest.approx([-90, 30], abs=1e-4)
    codec = ActionCodec.fit(a, tasks=["knife"] * 3 + ["jar"] * 2 + ["water"])
    assert codec.yaw_ranges == ranges and ActionCodec(**codec.to_dict()) == codec        # stored in the run
    assert ActionCodec.fit(a).yaw_ranges is None
    with pytest.raises(ValueError, match="6 actions but 2 task names"):
        yaw_ranges_of(a, ["knife", "jar"])


def test_decoding_for_a_task_takes_the_twin_inside_its_range():
    """Knife grasps span the cut ([-90, 90)); jar grasps [-45, 45] and the twist to -90 (a habit at
    the cut's edge). Hand-worked: yaw 100 is 10 outside the knife's range, its twin -80 inside ->
    -80, and -95 -> 85 likewise (the old rule keeps both: under 105). For the jar -95 is 5 outside,
    its twin 85 40 outside -> stays; 100 is 55 outside, -80 inside -> -80."""
    demos = actions(top_down(-90), top_down(89.9), top_down(-45), top_down(45), top_down(-90))
    codec = ActionCodec.fit(demos, tasks=["knife", "knife", "jar", "jar", "jar"])
    asked = actions(top_down(100), top_down(-95), top_down(-95), top_down(20))
    out = codec.encode(asked)
    out[:, 10] = -5.0                                                        # the logit: no twin
    yaws = lambda task: [hand_yaw_deg(x) for x in codec.decode(out, task)]   # noqa: E731
    assert yaws("knife")[:2] == pytest.approx([-80, 85], abs=1e-3)
    assert yaws("jar")[:2] == pytest.approx([-80, -95], abs=1e-3)
    assert yaws(None)[:2] == pytest.approx([100, -95], abs=1e-3)             # unknown task: as before
    assert yaws("open_box")[:2] == pytest.approx([100, -95], abs=1e-3)       # a task it has no range of
    wide = ActionCodec(codec.mean, codec.spread, True, {"any": [-np.pi, np.pi]})
    out[3, 10] = 5.0                                                         # both twins inside: the logit
    assert hand_yaw_deg(wide.decode(out, "any")[3]) == pytest.approx(-160, abs=1e-3)


def test_average_of_twin_draws_is_a_grasp_not_a_cancellation():
    a = actions(top_down(89), top_down(-91))                  # two draws either side of a cut
    codec = ActionCodec.fit(a)
    out = codec.encode(a)
    avg = codec.average(out)
    assert avg.shape == (1, 11)
    assert torch.allclose(avg[0, 3:9], out[0, 3:9], atol=1e-6)
    assert ActionCodec(codec.mean, codec.spread).average(out)[0, 3:9].abs().max() < 1e-6   # old: they cancel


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


def fit_mlp(twins: bool):
    """A small MLP from (heading, task) to the experts' grasps: the knife's (a cut at +-90 degrees)
    and two habits at the cut itself, open jar's -90 and close box's +90 whatever the heading."""
    torch.manual_seed(0)
    h = np.random.default_rng(0).uniform(-np.pi, np.pi, 3 * 256)
    x = torch.cat([inputs(h[:256], 0), inputs(h[256:512], 1), inputs(h[512:], 2)])
    a = np.concatenate([knife_targets(h[:256]), actions(*[top_down(-90)] * 256), actions(*[top_down(90)] * 256)])
    codec = ActionCodec.fit(a, half_turn_twins=twins)
    y = codec.encode(a)
    net = torch.nn.Sequential(torch.nn.Linear(5, 64), torch.nn.Tanh(), torch.nn.Linear(64, 11))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(800):
        loss, _ = action_loss(net(x), y, half_turn_twins=twins)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return codec, net


@pytest.mark.parametrize("twins", [True, False])
def test_a_network_learns_the_grasp_across_the_cut_with_twins(twins):
    """With twins the knife's rotation near the expert's cut comes out right up to the half turn;
    without, the two sides blur into each other. Either way the habits come back as the expert's."""
    codec, net = fit_mlp(twins)
    near_cut = np.radians([86.0, 88.0, 92.0, 94.0, -86.0, -88.0, -92.0, -94.0])
    with torch.no_grad():
        knife = codec.decode(net(inputs(near_cut, 0)))
        jar, box = codec.decode(net(inputs(near_cut, 1))), codec.decode(net(inputs(near_cut, 2)))
    want = knife_targets(near_cut)
    off = [abs((hand_yaw_deg(g) - hand_yaw_deg(w) + 90) % 180 - 90) for g, w in zip(knife, want)]   # modulo the twin
    assert (max(off) < 5) if twins else (max(off) > 15)     # measured: 3.8 and 40 degrees
    assert [hand_yaw_deg(j) for j in jar] == pytest.approx([-90] * 8, abs=3)       # not +90, its twin
    assert [hand_yaw_deg(b) for b in box] == pytest.approx([90] * 8, abs=3)


def test_the_twin_logit_picks_the_twin_and_flips_with_a_draw():
    a = actions(top_down(-90), top_down(90))
    codec = ActionCodec.fit(a)
    out = codec.encode(a)
    out[0, 10] = 3.0                                          # "the expert's rotation is this output's twin"
    assert [hand_yaw_deg(x) for x in codec.decode(out)] == pytest.approx([90, 90], abs=1e-3)
    avg = codec.average(out)                                  # draw 1 is draw 0's twin: turned, logit negated
    assert avg[0, 10].item() == pytest.approx(1.5) and hand_yaw_deg(codec.decode(avg)[0]) == pytest.approx(90, abs=1e-3)


def test_a_run_from_before_the_twin_logit_is_named_as_such(tmp_path):
    """A checkpoint with 10 outputs (no twin logit) and a codec without the entry: InputError that
    says why it does not load and what to do, not a bare state-dict mismatch."""
    from dataengine.errors import InputError
    from world_model.policy.protocol import make_policy
    from world_model.policy.run_folder import load_policy, save_run

    cfg = {"model": "image_bc", "preset": "tiny"}
    model = make_policy(cfg)
    model.head[-1] = torch.nn.Linear(model.head[-1].in_features, 10)      # the old action layout
    save_run(tmp_path / "old", 1, model, {"policy": cfg, "codec": {"mean": [0.0] * 3, "spread": [1.0] * 3},
                                          "cameras": ["front"], "height": 64, "width": 64}, [])
    with pytest.raises(InputError, match="before the half-turn twin logit.*train it again"):
        load_policy(tmp_path / "old")
