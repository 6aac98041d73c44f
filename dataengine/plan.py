"""Cutting a recipe into deterministic units of work.

A Unit is one episode of one source with its derived seed and split. Units of the same split are
grouped, in order, into Tasks of `shards.episodes_per_task`: a task is what an executor schedules,
what writes its own shards, and what leaves one completion record. Everything here is a pure
function of the recipe, so any executor on any machine plans the same tasks.
"""

from __future__ import annotations

from dataclasses import dataclass

from .recipe import Recipe
from .seeds import derive_seed, unit_interval


@dataclass(frozen=True)
class Unit:
    source: str          # the recipe's source name
    index: int           # episode index within the source
    seed: int            # derived from (recipe seed, source name, index)
    split: str


@dataclass(frozen=True)
class Task:
    task_id: str         # "<split>-<5 digits>": also the prefix of its shard names
    split: str
    units: tuple[Unit, ...]


def assign_split(recipe: Recipe, source: str, index: int) -> str:
    """Deterministic split from a hash (not from position): adding episodes keeps old assignments."""
    x = unit_interval(recipe.seed, "split", source, index)
    acc = 0.0
    names = list(recipe.splits)
    for name in names:
        acc += recipe.splits[name]
        if x < acc:
            return name
    return names[-1]


def plan_units(recipe: Recipe, episode_counts: dict[str, int]) -> list[Unit]:
    units = []
    for src in recipe.sources:
        for i in range(episode_counts[src.name]):
            units.append(Unit(src.name, i, derive_seed(recipe.seed, src.name, i),
                              assign_split(recipe, src.name, i)))
    return units


def plan_tasks(recipe: Recipe, episode_counts: dict[str, int]) -> list[Task]:
    per_task = recipe.shards.episodes_per_task
    tasks = []
    for split in recipe.splits:
        units = [u for u in plan_units(recipe, episode_counts) if u.split == split]
        for k in range(0, len(units), per_task):
            tasks.append(Task(f"{split}-{k // per_task:05d}", split, tuple(units[k:k + per_task])))
    return tasks
