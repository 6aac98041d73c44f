"""`dataengine build`: plan tasks, skip finished ones, run the rest on an executor, write the manifest.

Resume protocol (crash safety): a task counts as finished only when its completion record exists
and every shard it lists is on disk with the listed size. Anything else a task left behind
(temporary files, shards without a record) is deleted before the task is redone, so a build killed
at any moment and rerun ends with exactly the samples of a clean build.
"""

from __future__ import annotations

import fcntl
import shutil
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from .annotators.preflight import check_annotators
from .errors import InputError
from .executors import make_executor
from .manifest import MANIFEST, build_manifest, write_manifest
from .pipeline import PROGRESS_DIR, SHARD_DIR, TaskResult, load_record
from .plan import Task, plan_tasks
from .recipe import Recipe
from .safe_paths import output_error
from .shards import temp_name
from .store import make_store
from .sources import make_source

RECIPE_FILE = "recipe.yaml"


@dataclass
class BuildSummary:
    root: str
    samples: int
    shards: int
    bytes: int
    episodes: int
    failed_episodes: int
    failed_attempts: int
    tasks_run: int
    tasks_skipped: int
    seconds: float

    def text(self) -> str:
        return (f"built {self.root}: {self.samples} samples in {self.shards} shards, "
                f"{self.bytes / 1e6:.1f} MB, {self.episodes} episodes, {self.failed_episodes} failed "
                f"episodes, {self.failed_attempts} rejected attempts; {self.tasks_run} tasks run, "
                f"{self.tasks_skipped} already done; {self.seconds:.1f} s")


def episode_counts(recipe: Recipe) -> dict[str, int]:
    counts = {}
    for i, src in enumerate(recipe.sources):
        source = make_source(src.type, src.name, src.params)
        available = getattr(source, "num_episodes", lambda: None)()
        if src.episodes is None and available is None:
            raise InputError(f"recipe {recipe.name}: sources[{i}].episodes: required for source "
                             f"type {src.type!r}")
        if src.episodes is not None and available is not None and src.episodes > available:
            raise InputError(f"recipe {recipe.name}: sources[{i}].episodes: {src.episodes} asked, "
                             f"but the source has only {available}")
        counts[src.name] = src.episodes if src.episodes is not None else available
    return counts


def prepare_output(recipe: Recipe, store, overwrite: bool) -> bool:
    """Create the output or check that it holds an unfinished build of the same recipe; True when
    this call started the build (the folder held none)."""
    if overwrite:
        store.remove_all()
    stored = store.read_bytes(RECIPE_FILE)
    if stored is not None:
        from . import safe_yaml
        from .recipe import parse_recipe

        where = store.join(RECIPE_FILE)   # the folder's recipe is input like any other
        old = parse_recipe(safe_yaml.load(stored, where), where)
        if old.content_hash() != recipe.content_hash():
            raise InputError(f"{store.url}: holds a build of a different recipe (hash "
                             f"{old.content_hash()}, this one {recipe.content_hash()}); use another "
                             f"--out or --overwrite")
    elif store.exists():
        raise InputError(f"{store.url}: exists and is not a dataengine build folder; choose another --out")
    store.write_atomic(RECIPE_FILE, recipe.to_yaml().encode())
    return stored is None


def _forget_unstarted_build(store, had_folder: bool) -> None:
    """A build this run started that stopped before any task finished leaves nothing: its
    recipe.yaml would refuse the next command with other options ("holds a build of a different
    recipe") while holding no sample worth resuming. Once a task has finished, all is kept."""
    if any(n.endswith(".json") and not n.startswith(".") for n in store.listdir(PROGRESS_DIR)):
        return
    if store.remote or not had_folder:
        store.remove_all()
        return
    for child in list(store.root.iterdir()):   # the user's own (empty) folder stays
        shutil.rmtree(child) if child.is_dir() else child.unlink(missing_ok=True)


def finished_results(store, tasks: list[Task]) -> dict[str, TaskResult]:
    """Records of finished tasks; everything unfinished tasks left behind is removed."""
    done = {}
    for task in tasks:
        rec = load_record(store, task.task_id)
        if rec is not None and all(store.size(s["path"]) == s["bytes"] for s in rec.shards):
            done[task.task_id] = rec
    for name in store.listdir(SHARD_DIR):
        task_id = name.lstrip(".").rsplit("-", 1)[0]
        if name.startswith(".") or task_id not in done:
            store.delete(f"{SHARD_DIR}/{name}")
    for name in store.listdir(PROGRESS_DIR):
        if name.startswith("."):
            store.delete(f"{PROGRESS_DIR}/{name}")
    return done


@contextmanager
def build_lock(store):
    """One build per local output folder at a time (an advisory lock the OS drops if we are
    killed). Remote stores cannot be locked this way: run one build per remote output."""
    if store.remote:
        yield
        return
    root = store.root
    root.parent.mkdir(parents=True, exist_ok=True)
    with open(root.parent / f".{root.name}.lock", "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{root}: another build is running on this folder") from None
        yield


def build(recipe: Recipe, out: str | Path | None = None, overwrite: bool = False,
          progress: bool = True) -> BuildSummary:
    """Build (or resume building) `recipe` into `out` (a folder or an fsspec URL such as
    s3://bucket/prefix; default ./data/<recipe name>)."""
    store = make_store(out if out is not None else Path("data") / recipe.name)
    counts = episode_counts(recipe)  # before anything is written: a bad source fails here
    check_annotators(recipe)         # and a bad weights folder
    tasks = plan_tasks(recipe, counts)
    try:
        with build_lock(store):
            had_folder = store.remote or store.root.is_dir()
            fresh = prepare_output(recipe, store, overwrite)
            try:
                return _run(recipe, store, tasks, progress)
            except BaseException:
                if fresh:
                    _forget_unstarted_build(store, had_folder)
                raise
    except OSError as exc:   # read-only or full output, ...: finished tasks stay valid for a rerun
        _drop_own_temps(store)
        raise output_error(exc, f"{store.url}: build stopped",
                           "; fix that and rerun the same command to resume") from None


def _drop_own_temps(store) -> None:
    """Remove this process's temporary recipe.yaml / manifest.json after a failed write: a
    leftover temp would make the next run see a non-empty folder without recipe.yaml and refuse
    it. (Temporaries under shards/ and _progress/ are cleaned by the next run itself.)"""
    if store.remote:
        return
    for name in (RECIPE_FILE, MANIFEST):
        try:
            temp_name(store.root / name).unlink(missing_ok=True)
        except OSError:
            pass   # still not writable: the original error is what the user needs to see


def _run(recipe: Recipe, store, tasks: list[Task], progress: bool) -> BuildSummary:
    t0 = time.time()
    store.delete(MANIFEST)  # a manifest means "complete"; this build is not, yet
    results = finished_results(store, tasks)
    pending = [t for t in tasks if t.task_id not in results]
    skipped = len(results)
    units_of = {t.task_id: len(t.units) for t in tasks}
    bar = tqdm(total=sum(units_of.values()), initial=sum(units_of[t] for t in results), unit="ep",
               desc=f"build {recipe.name}", disable=not progress, file=sys.stderr, dynamic_ncols=True)
    with bar:
        for result in make_executor(recipe.executor).run(recipe, pending, store.url):
            results[result.task_id] = result
            bar.update(units_of[result.task_id])
            bar.set_postfix(failed=sum(len(r.failures) for r in results.values()))
            _check_failure_budget(recipe, results)
    manifest = build_manifest(recipe, results.values(), time.time() - t0)
    write_manifest(store, manifest)
    tot = manifest["totals"]
    return BuildSummary(store.url, tot["samples"], tot["shards"], tot["bytes"], tot["episodes"],
                        tot["failed_episodes"], tot["failed_attempts"], len(pending), skipped,
                        time.time() - t0)


def _check_failure_budget(recipe: Recipe, results: dict) -> None:
    from .errors import BuildError

    failed = sum(len(r.failures) for r in results.values())
    if recipe.max_failures is not None and failed > recipe.max_failures:
        raise BuildError(f"{failed} episodes failed, more than max_failures={recipe.max_failures}; "
                         f"first: {next(f for r in results.values() for f in r.failures)['error']}")
