"""Expert building blocks shared by the tasks: top-down pick, place, press, pull along a path."""

from __future__ import annotations

import numpy as np

from ..robot import top_down

APPROACH = 0.12     # hover height above a grasp or place point, metres


def up(pos, dz) -> np.ndarray:
    return np.asarray(pos, float) + np.array([0.0, 0.0, dz])


def grasp_yaw(yaw: float, period: float = np.pi / 2) -> float:
    """The equivalent grasp yaw (symmetry `period`) closest to 0, which keeps joint 7 in range."""
    return float((yaw + period / 2) % period - period / 2)


def pick(run, grasp, yaw=0.0, lift=0.15, pause=10) -> None:
    o = top_down(yaw)
    run.move(up(grasp, APPROACH), o)
    run.move(grasp, o, speed=0.2)
    run.gripper(True)
    run.hold(pause)
    run.move(up(grasp, lift), o, speed=0.25)


def place(run, pos, yaw=0.0, retreat=APPROACH, pause=10) -> None:
    o = top_down(yaw)
    run.move(up(pos, APPROACH), o)
    run.move(pos, o, speed=0.15)
    run.hold(pause)
    run.gripper(False)
    run.move(up(pos, retreat), o, speed=0.25)
