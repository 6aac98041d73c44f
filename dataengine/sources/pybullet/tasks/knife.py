"""Put a knife on a chopping board (the analogue of RLBench's put_knife_on_chopping_board).

The knife lies on the table at a random place and heading; the board is a random place and heading
too, and narrower than the knife is long, so the knife has to be turned to lie along the board
(docs/pybullet.md gives the sizes): the expert grasps the handle from above (fingers across it),
turns the hand by the heading difference (the knife may end up either way round) and lays the knife
down on the board.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from . import skills
from .base import Task


def wrap(angle: float, period: float = np.pi) -> float:
    """The equivalent angle (modulo `period`) closest to 0."""
    return float((angle + period / 2) % period - period / 2)


class PutKnife(Task):
    name = "put_knife"
    description = "Pick up the knife by its handle and lay it along the chopping board."
    instructions = ("put the knife on the chopping board", "place the knife onto the cutting board",
                    "lay the knife on the board", "move the knife onto the chopping board")
    # where the knife's middle and the board's centre may be (footprints never overlap: place())
    KNIFE_X, KNIFE_Y = (-0.1, 0.2), (0.06, 0.22)
    BOARD_X, BOARD_Y = (-0.05, 0.15), (-0.26, -0.12)

    def build(self):
        s = self.scale
        self.handle_half = np.array([0.045, 0.011, 0.012]) * [s, 1, 1]   # the fingers close across y
        self.blade_half = np.array([0.065, 0.018, 0.002]) * [s, 1, 1]
        # body frame: the handle's centre on the table; the blade sticks out along +x
        parts = [(tuple(self.handle_half), (0, 0, self.handle_half[2])),
                 (tuple(self.blade_half), (self.handle_half[0] + self.blade_half[0], 0, self.blade_half[2]))]
        # the board first (the larger footprint), then the knife where both fit
        self.board_half = np.array([0.16 * s, 0.07, 0.01])
        self.board_yaw = self.rng.uniform(-0.6, 0.6)
        self.board_xy = self.place(float(np.linalg.norm(self.board_half[:2])), self.BOARD_X, self.BOARD_Y)
        self.board = self.scene.box("chopping_board", tuple(self.board_half), (*self.board_xy, self.board_half[2]),
                                    self.colour((0.7, 0.5, 0.3, 1)),
                                    orn=p.getQuaternionFromEuler([0, 0, self.board_yaw]))
        self.knife_yaw = self.rng.uniform(-np.pi, np.pi)
        middle = self.place(self.length() / 2 + 0.005, self.KNIFE_X, self.KNIFE_Y)
        xy = middle - self.blade_half[0] * np.array([np.cos(self.knife_yaw), np.sin(self.knife_yaw)])
        self.knife = self.scene.compound("knife", parts, (*xy, 0.0005), self.colour((0.75, 0.75, 0.8, 1)),
                                         mass=0.1, orn=p.getQuaternionFromEuler([0, 0, self.knife_yaw]))
        p.changeVisualShape(self.knife, -1, shapeIndex=0, rgbaColor=self.colour((0.15, 0.1, 0.08, 1)),
                            physicsClientId=self.cid)   # the handle dark, the blade steel
        self.robot.graspable = [(self.knife, -1, False)]

    def expert(self, run):
        handle = self.pos(self.knife) + np.array([0, 0, self.handle_half[2] + 0.002])
        yaw = self.yaw(self.knife)
        grasp_yaw = wrap(yaw)                # top_down(yaw) closes the fingers along the knife's y
        skills.pick(run, handle, grasp_yaw, lift=0.12)
        # lay the knife along the board, either way round: the hand's yaw closest to 0 that does it
        # (keeps joint 7 in range); the knife turns with the hand
        place_yaw = wrap(grasp_yaw + wrap(self.board_yaw - yaw))
        heading = yaw + (place_yaw - grasp_yaw)
        handle_xy = self.board_xy - self.blade_half[0] * np.array([np.cos(heading), np.sin(heading)])
        top = 2 * self.board_half[2]
        skills.place(run, np.array([*handle_xy, top + self.handle_half[2] + 0.006]), place_yaw)

    def length(self) -> float:
        return float(2 * self.handle_half[0] + 2 * self.blade_half[0])

    def ends(self) -> np.ndarray:
        """World xy of the handle's back end and the blade's tip."""
        pos, orn = p.getBasePositionAndOrientation(self.knife, physicsClientId=self.cid)
        back = p.multiplyTransforms(pos, orn, (-self.handle_half[0], 0, 0), (0, 0, 0, 1))[0]
        tip = p.multiplyTransforms(pos, orn, (self.handle_half[0] + 2 * self.blade_half[0], 0, 0), (0, 0, 0, 1))[0]
        return np.array([back[:2], tip[:2]])

    def on_board(self, xy: np.ndarray) -> bool:
        c, s = np.cos(self.board_yaw), np.sin(self.board_yaw)
        d = np.asarray(xy) - self.board_xy
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        return bool(np.all(np.abs(local) < self.board_half[:2]))

    def success(self):
        lying = self.pos(self.knife)[2] < 2 * self.board_half[2] + 0.01   # on the board, not above it
        return bool(all(self.on_board(e) for e in self.ends()) and lying and self.pos(self.knife)[2] > 0.01
                    and not self.robot.holding(self.knife))

    def extra(self):
        return {"board_yaw": round(float(self.board_yaw), 6)}
