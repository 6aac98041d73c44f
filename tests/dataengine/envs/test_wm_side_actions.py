"""Actions far outside the action space (issue 32, cause 5): clipped to the declared Box, as
gymnasium.wrappers.ClipAction does, with `info["action_clipped"]`; NaN, inf, a wrong shape or
non-numbers are an ActionError. The far-away step runs under an address-space limit: a target
1e6 m away once planned a trajectory sized by its distance (7.7 GiB)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from dataengine.envs.pybullet_env import WORKSPACE_HIGH, WORKSPACE_LOW, ActionError, checked_action  # noqa: E402

SPACE = gym.spaces.Box(WORKSPACE_LOW, WORKSPACE_HIGH, dtype=np.float32)
FAR = 1e6


@pytest.mark.parametrize("far,bound", [(FAR, WORKSPACE_HIGH), (-FAR, WORKSPACE_LOW),
                                       (65504.0, WORKSPACE_HIGH), (3.4e38, WORKSPACE_HIGH)],
                         ids=["plus-1e6", "minus-1e6", "float16-max", "float32-max"])
def test_far_actions_are_clipped_to_the_edge_of_the_space(far, bound):
    a, clipped = checked_action(np.full(7, far), SPACE)
    assert clipped and np.array_equal(a, bound.astype(np.float64))


def test_actions_inside_or_on_the_edge_are_unchanged():
    for a in (WORKSPACE_LOW, WORKSPACE_HIGH, np.array([0.45, 0.05, 0.4, np.pi, 0, 0, 1.0])):
        out, clipped = checked_action(a, SPACE)
        assert not clipped and np.array_equal(out, np.asarray(a, np.float64))


@pytest.mark.parametrize("action,expected", [
    (np.full(7, np.nan), "non-finite values at indices [0, 1, 2, 3, 4, 5, 6]"),
    ([0, 0, 0.5, 0, 0, 0, np.inf], "non-finite values at indices [6]"),
    ([0, 0, 0.5, -np.inf, 0, 0, 0], "non-finite values at indices [3]"),
    (np.zeros(6), "shape [6]"),
    (np.zeros((7, 1)), "shape [7, 1]"),
    (["x"] * 7, "got list"),
    (None, "shape []"),
])
def test_actions_without_a_nearest_valid_one_are_refused(action, expected):
    with pytest.raises(ActionError, match="7 finite numbers") as info:
        checked_action(action, SPACE)
    assert expected in str(info.value)


BOUNDED_STEPS = """
import resource, sys
import numpy as np, gymnasium as gym
import dataengine.envs
from dataengine.envs.pybullet_env import ActionError, WORKSPACE_HIGH
env = gym.make("dataengine/pick_and_place-v0", height=16, width=16, points=64)
env.reset(seed=0)
vm = int(next(l for l in open('/proc/self/status') if l.startswith('VmSize')).split()[1]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + (512 << 20), vm + (512 << 20)))  # 512 MiB headroom
try:
    np.ones(600 << 20, np.uint8)
    sys.exit("the memory limit does not hold")
except MemoryError:
    pass
try:
    env.step(np.full(7, np.nan, np.float32))
    sys.exit("NaN accepted")
except ActionError as exc:
    print("refused:", exc)
far = env.step(np.array([1e6, 1e6, 1e6, 1e6, 1e6, 1e6, 5.0]))
env.reset(seed=0)
edge = env.step(WORKSPACE_HIGH)
print("clipped:", far[4]["action_clipped"], edge[4]["action_clipped"])
print("same:", np.array_equal(far[0]["state"], edge[0]["state"]),
      np.array_equal(far[0]["cameras"]["front"]["depth"], edge[0]["cameras"]["front"]["depth"]))
"""


def test_a_target_1e6_m_away_steps_to_the_edge_under_a_memory_limit():
    env = {**os.environ, "MALLOC_ARENA_MAX": "2"}
    proc = subprocess.run([sys.executable, "-c", BOUNDED_STEPS], capture_output=True, text=True,
                          timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "refused: action must be 7 finite numbers" in proc.stdout
    assert "clipped: True False" in proc.stdout and "same: True True" in proc.stdout, proc.stdout
