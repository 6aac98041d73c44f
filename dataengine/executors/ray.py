"""Ray executor: the same tasks as the local executor, scheduled as Ray tasks.

With no address, a local Ray cluster is started bound to 127.0.0.1 only (Ray binds its gRPC
servers to the node IP it detects; RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 makes that the loopback
address) and shut down afterwards. With `address` ("auto", "ray://host:port", "host:port") the
build joins that cluster; every node needs this package installed and the output folder mounted
at the same path (or a shared file system).

Failures: a task whose worker process dies (killed, out of memory, node lost) is retried by Ray
up to `max_retries` times; application errors are deterministic (same unit, same seed) and are
not retried. A task that still fails is reported as failed: under on_error="stop" the build stops
naming it, under "skip" it is counted and listed in the manifest, and a rerun redoes it.
"""

from __future__ import annotations

import os
from typing import Iterator, Sequence

from ..errors import BuildError, DataEngineError
from ..pipeline import TaskResult, run_task
from ..plan import Task
from ..recipe import ExecutorConfig, Recipe


def _ray_module(local: bool):
    if local:
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if local:
        # The variable is read when ray is first imported; if the caller imported ray earlier,
        # apply the same setting to the constant it became (else gRPC binds all interfaces).
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False
    return ray


class TaskRunner:
    """A Ray actor body: runs tasks in one long-lived process."""

    def run(self, recipe: Recipe, task: Task, root: str) -> TaskResult:
        return run_task(recipe, task, root)


class RayExecutor:
    def __init__(self, cfg: ExecutorConfig):
        self.cfg = cfg

    def _connect(self):
        local = self.cfg.address is None
        ray = _ray_module(local)
        if ray.is_initialized():
            return ray, False
        if local:
            ray.init(num_cpus=self.cfg.workers or os.cpu_count(), include_dashboard=False,
                     log_to_driver=False, _node_ip_address="127.0.0.1")
        else:
            ray.init(address=self.cfg.address, log_to_driver=False)
        return ray, True

    def run(self, recipe: Recipe, tasks: Sequence[Task], root: str) -> Iterator[TaskResult]:
        if not tasks:
            return
        ray, started = self._connect()
        try:
            submit = self._actor_submitter(ray) if self.cfg.actors else self._task_submitter(ray)
            pending = {submit(recipe, t, root): t for t in tasks}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    yield self._result(ray, ref, pending.pop(ref), recipe)
        finally:
            if started:
                ray.shutdown()

    def _task_submitter(self, ray):
        remote = ray.remote(num_cpus=1, num_gpus=self.cfg.num_gpus, max_retries=self.cfg.max_retries,
                            retry_exceptions=False)(run_task)
        return remote.remote

    def _actor_submitter(self, ray):
        """Round-robin over long-lived actors. Each actor process keeps the annotators (and their
        models) it loaded, so a GPU model is loaded once per actor, not once per task. A crashed
        actor is restarted and its in-flight tasks retried, up to max_retries times."""
        cls = ray.remote(num_cpus=1, num_gpus=self.cfg.num_gpus, max_restarts=self.cfg.max_retries,
                         max_task_retries=self.cfg.max_retries)(TaskRunner)
        actors = [cls.remote() for _ in range(self.cfg.actors)]
        counter = iter(range(1 << 62))
        return lambda recipe, task, root: actors[next(counter) % len(actors)].run.remote(recipe, task, root)

    def _result(self, ray, ref, task: Task, recipe: Recipe) -> TaskResult:
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause
            if isinstance(cause, DataEngineError):
                raise cause from None    # keeps its exit status (2 for bad input)
            raise BuildError(f"task {task.task_id}: {type(cause).__name__}: {cause}") from exc
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.OutOfMemoryError, ray.exceptions.TaskCancelledError,
                ray.exceptions.RayActorError) as exc:
            message = (f"task {task.task_id}: worker failed {self.cfg.max_retries + 1} times "
                       f"({type(exc).__name__})")
            if recipe.on_error == "stop":
                raise BuildError(message) from exc
            return TaskResult(task.task_id, [], [{"episode": u.source + f"-{u.index:06d}",
                                                 "step": "executor", "error": message}
                                                for u in task.units],
                              {"failed_episodes": len(task.units)}, {}, complete=False)
