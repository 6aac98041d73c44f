"""Local executor: tasks in worker processes (forkserver, so workers start clean of the parent's
simulator, video-decoder and thread state), or in the calling process when workers is 0.

Nothing outlives the build process. A worker is a child of the forkserver, not of the build, so
neither os.getppid() nor PR_SET_PDEATHSIG tells it the build died (SIGKILL, OOM killer): each
worker watches the build's pid itself and exits when it is gone. The forkserver and the resource
tracker then exit on their own (they stop once every process holding their pipes is gone). On
SIGTERM the build stops its workers first and exits with status 143 (`BuildTerminated`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import select
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from typing import Iterator, Sequence

from ..errors import BuildError
from ..pipeline import TaskResult, run_task
from ..plan import Task
from ..recipe import Recipe


class BuildTerminated(BuildError):
    """The build process got SIGTERM; its workers were stopped. Rerunning resumes."""

    exit_code = 128 + signal.SIGTERM


def _set_environment(env: dict) -> None:
    os.environ.clear()
    os.environ.update(env)


def _init_worker(env: dict, build_pid: int) -> None:
    _set_environment(env)
    _exit_with(build_pid)


def _exit_with(pid: int) -> None:
    """Exit this process as soon as process `pid` has ended (a daemon thread waits for it)."""
    try:
        fd = os.pidfd_open(pid)  # Linux >= 5.3: readable once the process has exited
    except ProcessLookupError:
        os._exit(1)              # the build died before this worker started
    except (AttributeError, OSError):
        fd = None                # no pidfd here: poll instead
    threading.Thread(target=_wait_then_exit, args=(pid, fd), daemon=True,
                     name="dataengine-build-watch").start()


def _wait_then_exit(pid: int, fd: int | None) -> None:
    if fd is not None:
        select.select([fd], [], [])
    else:
        while _exists(pid):
            time.sleep(0.5)
    # The task's partial output is temporary files only; the rerun deletes them (build.py).
    os._exit(1)


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    # `_processes` (pid -> Process) is private but has been there since 3.2; no public way exists.
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            proc.kill()
        except (OSError, ValueError):
            pass  # already gone or closed


@contextmanager
def _stop_workers_on_sigterm(pool: ProcessPoolExecutor):
    """While the pool runs, SIGTERM kills the workers, then raises BuildTerminated. Without this,
    SIGTERM ends the build at once and running workers compute tasks nobody collects; raising
    alone is not enough either: leaving the pool waits for running tasks (minutes)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set from the main thread
        return

    def on_sigterm(signum, frame):
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends us at once
        _kill_workers(pool)
        raise BuildTerminated("build stopped by SIGTERM (workers stopped); rerun the same "
                              "command to resume")

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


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
                                 initializer=_init_worker,
                                 initargs=(dict(os.environ), os.getpid())) as pool, \
                _stop_workers_on_sigterm(pool):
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
