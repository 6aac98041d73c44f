"""Training on real demonstrations: a policy overfits one task's two demos, and the same seed gives
the same weights and actions."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from world_model.policy.actions import ActionCodec
from world_model.policy.demos import load_demos
from world_model.policy.protocol import make_policy
from world_model.policy.text import InstructionEmbedder
from world_model.policy.training import TrainConfig, pairs_of, train_model

EMBED = InstructionEmbedder()


def _train(demos, model: str, steps: int, seed: int = 0, noise: float = 0.0, **extra):
    pairs = pairs_of(demos)
    codec = ActionCodec.fit(np.stack([p.action for p in pairs]))
    torch.manual_seed(seed)
    m = make_policy({"model": model, "preset": "tiny", "noise": noise, "points": 128, **extra})
    hist = train_model(m, pairs, codec, EMBED, TrainConfig(steps=steps, batch_size=16, lr=3e-3, seed=seed),
                       progress=False)
    return m, codec, pairs, hist


def _predict(m, codec, pairs):
    with torch.no_grad():
        inputs = m.inputs([p.now for p in pairs], [p.future for p in pairs], np.random.default_rng(0), False)
        return codec.decode(m(inputs, EMBED([p.instruction for p in pairs])))


def test_demos_have_first_frame_keyframes_and_actions(pick_demos):
    demos = load_demos(pick_demos, ["front"])
    assert len(demos) == 2 and all(d.task == "pick_and_place" for d in demos)
    for d in demos:
        assert d.frames[0] == 0 and len(d.states) == len(d.actions) + 1 and d.actions.shape[1] == 7
        cloud = d.states[0].cloud()
        assert cloud.shape[1] == 6 and len(cloud) > 100 and cloud[:, 2].min() >= -0.011   # floor removed


def test_a_policy_overfits_one_tasks_demos(pick_demos):
    """The 2D inverse dynamics model (the fastest to train here) learns two demos' actions; the
    point-cloud model's fit is measured in docs/policy.md (slower: sampled points change each step)."""
    demos = load_demos(pick_demos, ["front"])
    m, codec, pairs, hist = _train(demos, "image_id", steps=300)
    assert hist[-1]["loss"] < 0.1 * hist[0]["loss"]
    pred, act = _predict(m, codec, pairs), np.stack([p.action for p in pairs])
    assert np.median(np.linalg.norm(pred[:, :3] - act[:, :3], axis=1)) < 0.02      # metres
    assert (pred[:, 6] == act[:, 6]).mean() >= 0.9


@pytest.mark.parametrize("extra", [{}, {"head": "global", "change": False}], ids=["vote", "paper_head"])
def test_pointnet_id_learns(pick_demos, extra):
    demos = load_demos(pick_demos, ["front"])
    m, codec, pairs, hist = _train(demos, "pointnet_id", steps=60, **extra)
    assert hist[-1]["loss"] < 0.7 * hist[0]["loss"]
    if not extra:      # the vote's world positions are put in the codec's units by training
        assert torch.allclose(m.position_mean, torch.tensor(codec.mean, dtype=torch.float32))


def test_refinement_sees_the_gripper_relative_to_the_vote(pick_demos):
    """The second look reads points in coordinates relative to the coarse vote: moving the cloud and
    the vote together by 5 cm leaves its correction unchanged (the residual it regresses does not
    depend on where in the workspace the gripper is), and points beyond its radius do not count."""
    from world_model.policy.pointnet import LOCAL_RADIUS, PointCloudID

    demos = load_demos(pick_demos, ["front"])
    pair = pairs_of(demos)[0]
    torch.manual_seed(0)
    m = PointCloudID(points=64, widths=(16, 32), hidden=32).eval()
    pts = m.inputs([pair.now], [pair.future], np.random.default_rng(0), train=False)["near"]
    coarse, ctx = pts[:, 5, :3].clone(), torch.randn(1, 32)
    shift = torch.tensor([0.0, 0.08, 0.0])
    moved = pts.clone()
    moved[..., :3] += shift
    with torch.no_grad():
        a, b = m._refine(pts, coarse, ctx), m._refine(moved, coarse + shift, ctx)
        far = pts.clone()
        far_mask = (pts[..., :3] - coarse[:, None]).norm(dim=2) >= LOCAL_RADIUS
        far[far_mask] += 10.0                                   # move what it should not see far away
        c = m._refine(far, coarse, ctx)
    for x, y in ((a, b), (a, c)):
        for part_x, part_y in zip(x, y):
            torch.testing.assert_close(part_x, part_y, atol=1e-5, rtol=0)


def test_same_seed_same_weights_and_actions(pick_demos):
    demos = load_demos(pick_demos, ["front"])
    a = _train(demos, "image_id", steps=4, seed=5, noise=0.2)
    b = _train(demos, "image_id", steps=4, seed=5, noise=0.2)
    c = _train(demos, "image_id", steps=4, seed=6, noise=0.2)
    sa, sb, sc = a[0].state_dict(), b[0].state_dict(), c[0].state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    assert np.array_equal(_predict(*a[:3]), _predict(*b[:3]))


def test_change_features_cached_up_front_train_the_same_without_the_trees(pick_demos):
    """train_model computes every pair's change features before the first step (pointnet.prepare)
    and drops the KD-trees: the weights come out identical to the lazy computation's, and no
    state keeps a tree."""
    prepared = _train(load_demos(pick_demos, ["front"]), "pointnet_id", steps=5)
    pairs = prepared[2]
    assert all(s._tree is None for p in pairs for s in (p.now, p.future))
    assert all(id(p.future) in p.now._changes and id(p.now) in p.future._changes for p in pairs)
    lazy_pairs = pairs_of(load_demos(pick_demos, ["front"]))
    torch.manual_seed(0)
    lazy = make_policy({"model": "pointnet_id", "preset": "tiny", "noise": 0.0, "points": 128})
    lazy.prepare = lambda pairs, progress: None                                      # the lazy path, as before
    train_model(lazy, lazy_pairs, prepared[1], EMBED, TrainConfig(steps=5, batch_size=16, lr=3e-3, seed=0),
                progress=False)
    assert any(s._tree is not None for p in lazy_pairs for s in (p.now, p.future))
    for (name, a), b in zip(prepared[0].state_dict().items(), lazy.state_dict().values()):
        assert torch.equal(a, b), name


def test_policy_names_tell_variants_apart():
    from world_model.policy.protocol import policy_name

    assert policy_name({"model": "pointnet_id", "preset": "tiny"}) == "pointnet_id"
    assert policy_name({"model": "pointnet_id", "preset": "tiny", "head": "global", "change": False}) \
        == "pointnet_id/global/no-change"
    assert policy_name({"model": "image_bc", "preset": "tiny"}) == "image_bc"
    assert policy_name({"model": "pointnet_id", "preset": "tiny", "head": "global", "change": False,
                        "proprio": False}) == "pointnet_id/global/no-change/no-proprio"
    assert policy_name({"model": "image_id", "preset": "tiny", "proprio": False}) == "image_id/no-proprio"
    assert policy_name({"model": "pointnet_id", "preset": "tiny", "anchor": True}) == "pointnet_id/anchor"
    assert policy_name({"model": "pointnet_id", "preset": "tiny", "head": "global", "anchor": True}) \
        == "pointnet_id/global"


def test_demo_states_carry_the_hands_measured_pose(pick_demos):
    """Each demo state's `hand` is the shards' ee_pose at its frame: a rigid transform whose
    position the keyframe's own recorded waypoint (the previous action) reaches within a centimetre."""
    demos = load_demos(pick_demos, ["front"], lead_frames=1)
    for d in demos:
        assert all(s.hand.shape == (4, 4) for s in d.states + [x for row in d.leads for x in row])
        for s, a in zip(d.states[1:], d.actions):
            np.testing.assert_allclose(s.hand[:3, :3] @ s.hand[:3, :3].T, np.eye(3), atol=1e-5)
            assert np.linalg.norm(s.hand[:3, 3] - a[:3]) < 0.01


def test_the_hands_vote_is_its_position_plus_a_correction(pick_demos):
    """Hand-set weights: the anchor's correction zero and its weight overwhelming, the position is
    the hand's own (cloud units); with its weight nil, the points' vote alone; the rotation is the
    points' either way. Moving the hand moves the output only with the anchor on."""
    p = pairs_of(load_demos(pick_demos, ["front"]))[0]
    torch.manual_seed(0)
    m = make_policy({"model": "pointnet_id", "preset": "tiny", "points": 64, "anchor": True}).eval()
    inputs = m.inputs([p.now], [p.future], np.random.default_rng(0), False)
    last = m.anchor_vote[-1]
    with torch.no_grad():
        fb, _ = m.encoder(inputs["future"])
        ctx = torch.rand(1, fb.shape[1], m.context.out_features)
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0] * 9 + [1e4]))
        position, rotation = m._vote(inputs, fb, ctx)
        torch.testing.assert_close(position, inputs["hand"][:, :3])
        last.bias[9] = -1e4
        away = dict(inputs, hand=inputs["hand"] + 1.0)
        alone, rotation_alone = m._vote(away, fb, ctx)
        assert torch.equal(alone, m._vote(inputs, fb, ctx)[0]) and torch.equal(rotation, rotation_alone)
        assert not torch.allclose(alone, position)
    np.testing.assert_allclose(inputs["hand"][0, :3].numpy(),
                               (p.now.hand[:3, 3] - np.array([0.0, 0.0, 0.4])) / 0.6, rtol=1e-5)
    for anchor in (True, False):
        torch.manual_seed(0)
        m = make_policy({"model": "pointnet_id", "preset": "tiny", "points": 64, "anchor": anchor}).eval()
        moved = type(p.now)(p.now.views, robot=p.now.robot, hand=p.now.hand.copy())
        moved.hand[:3, 3] += 0.05
        with torch.no_grad():
            outs = [m(m.inputs([now], [p.future], np.random.default_rng(0), False), EMBED([p.instruction]))
                    for now in (p.now, moved)]
        assert torch.equal(outs[0], outs[1]) is (not anchor)


@pytest.mark.parametrize("model", ["pointnet_id", "image_id", "image_bc"])
def test_models_read_the_robots_gripper_state(pick_demos, model):
    """Demo states carry the robot's proprioception; with `proprio` the current gripper flag changes
    the action, without it the flag is not read."""
    demos = load_demos(pick_demos, ["front"])
    assert all(s.robot is not None and s.robot.shape == (10,) for d in demos for s in d.states)
    assert {float(s.robot[-1]) for d in demos for s in d.states} == {0.0, 1.0}
    p = pairs_of(demos)[0]
    flipped = type(p.now)(p.now.views, robot=p.now.robot.copy(), hand=p.now.hand)
    flipped.robot[-1] = 1.0 - flipped.robot[-1]
    for proprio in (True, False):
        torch.manual_seed(0)
        m = make_policy({"model": model, "preset": "tiny", "points": 64, "proprio": proprio}).eval()
        outs = []
        for now in (p.now, flipped):
            with torch.no_grad():
                outs.append(m(m.inputs([now], [p.future], np.random.default_rng(0), False), EMBED([p.instruction])))
        assert torch.equal(outs[0], outs[1]) is (not proprio)


def test_acting_averages_point_draws(pick_demos, tmp_path):
    """A loaded point model acts on the mean of `draws` draws: the same rng gives the same action,
    and more draws move the action towards the many-draw mean (less spread across rng seeds)."""
    from world_model.policy.run_folder import load_policy, save_run

    demos = load_demos(pick_demos, ["front"])
    m, codec, pairs, hist = _train(demos, "pointnet_id", steps=30)
    cfg = {"policy": {"model": "pointnet_id", "preset": "tiny", "noise": 0.0, "points": 128},
           "codec": codec.to_dict(), "cameras": ["front"], "height": 32, "width": 32}
    save_run(tmp_path / "run", 30, m, cfg, hist)
    pol = load_policy(tmp_path / "run", EMBED)
    p = pairs[1]
    act = [pol.act(p.now, p.future, p.instruction, np.random.default_rng(s)) for s in range(4)]
    assert np.array_equal(act[0], pol.act(p.now, p.future, p.instruction, np.random.default_rng(0)))
    pol.model.draws = 1
    single = [pol.act(p.now, p.future, p.instruction, np.random.default_rng(s)) for s in range(4)]
    assert np.std(np.stack(act)[:, :3], axis=0).sum() < np.std(np.stack(single)[:, :3], axis=0).sum()


def test_acting_for_a_task_decodes_with_its_yaw_range(pick_demos, tmp_path):
    """for_task(task) decodes with that task's yaw range: a range around the twin of the yaw the
    model outputs turns its action into that twin; the policy it came from is unchanged."""
    from world_model.policy.run_folder import load_policy, save_run

    demos = load_demos(pick_demos, ["front"])
    m, codec, pairs, hist = _train(demos, "pointnet_id", steps=10)
    cfg = {"policy": {"model": "pointnet_id", "preset": "tiny", "noise": 0.0, "points": 128},
           "codec": codec.to_dict(), "cameras": ["front"], "height": 32, "width": 32}
    save_run(tmp_path / "run", 10, m, cfg, hist)
    pol = load_policy(tmp_path / "run", EMBED)
    p = pairs[1]
    plain = pol.act(p.now, p.future, p.instruction, np.random.default_rng(0))
    R = Rotation.from_rotvec(plain[3:6]).as_matrix()
    assert R[2, 2] < -0.5                                                    # a top-down hand (pick and place)
    twin_yaw = np.arctan2(R[1, 0], R[0, 0]) + np.pi
    pol.codec.yaw_ranges = {"t": [twin_yaw - 0.1, twin_yaw + 0.1]}
    turned = pol.for_task("t").act(p.now, p.future, p.instruction, np.random.default_rng(0))
    assert pol.task is None and pol.for_task("t").task == "t"
    assert np.allclose(turned[:3], plain[:3]) and turned[6] == plain[6]
    off = (Rotation.from_rotvec(turned[3:6]).inv() * Rotation.from_rotvec(plain[3:6])).magnitude()
    assert np.degrees(off) == pytest.approx(180, abs=1e-3)


def test_demo_gripper_flags_match_the_environment(pick_demos):
    """What a policy reads of the gripper in training is what the environment reports in closed loop:
    replaying a demo's actions, the observation after each step has the flag of the next demo state."""
    import gymnasium as gym

    import dataengine.envs  # noqa: F401 (registers the environments)
    from world_model.policy.states import state_from_observation

    demo = load_demos(pick_demos, ["front"])[0]
    env = gym.make("dataengine/pick_and_place-v0", cameras=("front",), height=32, width=32,
                   control="keyframe", max_steps=50)
    obs, _ = env.reset(seed=demo.attempt_seed)
    seen = [float(state_from_observation(obs, ["front"]).robot[-1])]
    for a in demo.actions:
        obs, *_ = env.step(a)
        seen.append(float(state_from_observation(obs, ["front"]).robot[-1]))
    assert seen == [float(s.robot[-1]) for s in demo.states]
    assert 0.0 in seen and 1.0 in seen
