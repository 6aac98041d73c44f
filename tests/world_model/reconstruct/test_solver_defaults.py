"""reconstruct_clip's default solver settings (energy tolerance 1e-3, inner CG 1e-3) against the
paper's (SOLVER_PAPER): fewer iterations, the same accuracy."""

import numpy as np
import pytest

from world_model.common import metrics as M
from world_model.reconstruct.synthetic import corrupt, procedural_clip
from world_model.reconstruct.temporal import SOLVER_PAPER, reconstruct_clip


def test_the_default_needs_fewer_iterations_for_the_same_error():
    c = procedural_clip(frames=6, height=40, width=48)
    d, n = corrupt(c.depth, c.normal, seed=1)
    runs = {name: reconstruct_clip(c.rgb, d, n, c.K, c.T_world_cam, flow=c.flow, valid=c.valid,
                                   make_points=False, **kw)
            for name, kw in (("default", {}), ("paper", SOLVER_PAPER))}
    err = {k: np.mean([M.abs_rel(r.depth[t], c.depth[t], c.valid[t]) for t in range(6)]) for k, r in runs.items()}
    assert sum(runs["default"].iterations) < sum(runs["paper"].iterations)
    assert sum(runs["default"].cg_iterations) < sum(runs["paper"].cg_iterations)
    assert err["default"] == pytest.approx(err["paper"], rel=0.01) and err["default"] < 0.05


def test_init_is_checked():
    c = procedural_clip(frames=2, height=16, width=16)
    with pytest.raises(ValueError, match="init"):
        reconstruct_clip(c.rgb, c.depth, c.normal, c.K, c.T_world_cam, init="warm")
