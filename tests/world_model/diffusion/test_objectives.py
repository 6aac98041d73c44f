"""Each objective owns its behaviour (schedule.py): callers call a Schedule's methods and never
compare an objective's name."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch

from world_model.diffusion.schedule import OBJECTIVES, Schedule

PACKAGE = Path(__file__).resolve().parents[3] / "world_model"


def test_what_the_model_denoises_and_back():
    z, first = torch.randn(1, 3, 6, 4, 4), torch.randn(1, 1, 6, 4, 4)
    for name in OBJECTIVES:
        s = Schedule(name)
        assert torch.allclose(s.latents(s.clean(z, first), first), z, atol=1e-6)
    assert torch.equal(Schedule("residual").clean(z, first), z - first)
    assert torch.equal(Schedule("release").clean(z, first), z) and torch.equal(Schedule("paper").clean(z, first), z)


class _Text:
    def unconditional(self, n):
        return torch.ones(n, 2, 3)


def test_only_the_release_objective_guides_with_the_empty_prompt():
    assert Schedule("release").unconditional_text(_Text(), 2).shape == (2, 2, 3)
    assert Schedule("residual").unconditional_text(_Text(), 2) is None
    assert Schedule("paper").unconditional_text(_Text(), 2) is None


@pytest.mark.parametrize("name, zeroed", [("residual", True), ("release", False), ("paper", False)])
def test_a_new_model_starts_at_zero_output_only_where_it_denoises_the_change(name, zeroed):
    calls = []
    Schedule(name).prepare_model(type("M", (), {"zero_output": lambda self: calls.append(1)})())
    assert calls == ([1] if zeroed else [])


def test_the_training_target_follows_the_prediction_type():
    x0, noise, t = torch.randn(2, 3, 6, 4, 4), torch.randn(2, 3, 6, 4, 4), torch.tensor([10, 500])
    for name, expect in (("paper", lambda s: noise), ("residual", lambda s: x0),
                         ("release", lambda s: s.get_velocity(x0, noise, t))):
        sched = Schedule(name).training_scheduler()
        assert torch.equal(Schedule(name).target(sched, x0, noise, t), expect(sched))


def test_no_caller_compares_an_objective_name():
    pattern = re.compile(r"objective\s*[!=]=|==\s*\"(residual|release|paper)\"|\.residual\b|preset\s*==")
    hits = [f"{p.relative_to(PACKAGE)}:{n}" for p in PACKAGE.rglob("*.py") if p.name != "schedule.py"
            for n, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []
