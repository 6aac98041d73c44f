"""Gymnasium environments of the PyBullet tasks: `import dataengine.envs` registers one id per
task, `dataengine/<task>-v0` (e.g. `dataengine/open_drawer-v0`); pybullet_env.py documents the
observations, the action and `info["success"]`. Needs the `gymnasium` package (extra `envs`)."""

from __future__ import annotations

import gymnasium as gym

from ..sources.pybullet.tasks import TASKS

ENV_IDS = {task: f"dataengine/{task}-v0" for task in TASKS}

for _task, _id in ENV_IDS.items():
    if _id not in gym.registry:
        gym.register(id=_id, entry_point="dataengine.envs.pybullet_env:PyBulletTaskEnv", kwargs={"task": _task})

__all__ = ["ENV_IDS"]
