"""Distractor objects (Colosseum's "distractor" factor): small boxes and cylinders at the table's
edges, away from the task's objects and the robot's paths, so they change the images, not the task."""

from __future__ import annotations

import numpy as np

from . import randomization as rz

X_RANGE = (-0.2, 0.3)
Y_BANDS = ((-0.42, -0.3), (0.3, 0.42))


def add_distractors(task, rng: np.random.Generator, rand: rz.Randomization) -> list[int]:
    uids = []
    for i in range(rz.num_distractors(rng, rand)):
        size = float(rng.uniform(0.015, 0.03))
        band = Y_BANDS[int(rng.integers(2))]
        xy = task.place(size * 1.5, X_RANGE, band)
        rgba = (*rng.uniform(0.1, 0.95, 3), 1.0)
        if rng.random() < 0.5:
            uid = task.scene.box(f"distractor_{i}", (size, size, size), (*xy, size), rgba, mass=0.05)
        else:
            uid = task.scene.cylinder(f"distractor_{i}", size, 2 * size, (*xy, size), rgba, mass=0.05)
        uids.append(uid)
    return uids
