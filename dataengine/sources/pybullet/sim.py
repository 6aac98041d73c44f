"""One headless PyBullet client per process, reset between episodes.

Connecting costs tens of milliseconds and the executor may fork workers after the source was built,
so the client is opened lazily and remembered per process id (a forked child never reuses its
parent's connection, which would be shared and unsafe).
"""

from __future__ import annotations

import os

import pybullet as p
import pybullet_data

SIM_HZ = 240          # physics rate; the expert commands the robot at every physics step
GRAVITY = -9.81

_CLIENTS: dict[int, int] = {}


def client() -> int:
    """This process's DIRECT client id, connecting on first use."""
    pid = os.getpid()
    cid = _CLIENTS.get(pid)
    if cid is None or not p.isConnected(cid):
        cid = p.connect(p.DIRECT)
        _CLIENTS[pid] = cid
    return cid


def reset(cid: int) -> None:
    """An empty world with the settings every episode relies on (deterministic solver settings)."""
    p.resetSimulation(physicsClientId=cid)
    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    p.setGravity(0, 0, GRAVITY, physicsClientId=cid)
    p.setPhysicsEngineParameter(fixedTimeStep=1.0 / SIM_HZ, numSolverIterations=60,
                                deterministicOverlappingPairs=1, physicsClientId=cid)


def disconnect() -> None:
    cid = _CLIENTS.pop(os.getpid(), None)
    if cid is not None and p.isConnected(cid):
        p.disconnect(cid)
