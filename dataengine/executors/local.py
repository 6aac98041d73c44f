"""Local executor: tasks in worker processes (forkserver, so workers start clean of the parent's
simulator, video-decoder and thread state), or in the calling process when workers is 0."""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Iterator, Sequence

from ..pipeline import TaskResult, run_task
from ..plan import Task
from ..recipe import Recipe


def _set_environment(env: dict) -> None:
    os.environ.clear()
    os.environ.update(env)


class LocalExecutor:
    def __init__(self, workers: int = 2):
        self.workers = workers

    def run(self, recipe: Recipe, tasks: Sequence[Task], root: str) -> Iterator[TaskResult]:
        if self.workers == 0 or len(tasks) <= 1:
            for task in tasks:
                yield run_task(recipe, task, root)
            return
        ctx = mp.get_context("forkserver")
        # The forkserver keeps the environment it started with; workers get the caller's current one
        # (credentials, DATAENGINE_PLUGINS, ... set after the first pool was made).
        with ProcessPoolExecutor(max_workers=min(self.workers, len(tasks)), mp_context=ctx,
                                 initializer=_set_environment, initargs=(dict(os.environ),)) as pool:
            pending = {pool.submit(run_task, recipe, t, root) for t in tasks}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        yield fut.result()
            except BaseException:
                for fut in pending:
                    fut.cancel()
                raise
