"""The executor interface: run `pipeline.run_task(recipe, task, root)` for every task.

An executor yields each TaskResult as its task finishes (any order) and raises the first task
error it cannot retry. It must not change what a task writes: tasks are pure, so a build may be
started with one executor and resumed with another.
"""

from __future__ import annotations

from typing import Iterator, Protocol, Sequence

from ..errors import InputError
from ..plan import Task
from ..recipe import ExecutorConfig, Recipe


class Executor(Protocol):
    def run(self, recipe: Recipe, tasks: Sequence[Task], root: str) -> Iterator: ...


def make_executor(cfg: ExecutorConfig) -> Executor:
    if cfg.type == "local":
        from .local import LocalExecutor

        return LocalExecutor(cfg.workers)
    if cfg.type == "ray":
        try:
            from .ray import RayExecutor
        except ImportError as exc:
            raise InputError("the ray executor needs Ray: pip install 'tesseract-dataengine[ray]' "
                             f"({exc})") from exc
        return RayExecutor(cfg)
    raise InputError(f"unknown executor type {cfg.type!r}")
