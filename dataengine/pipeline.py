"""The build pipeline: a plain list of small steps, each with one job.

    ReadEpisodes -> Annotate* -> CheckEpisodes -> EncodeSamples -> WriteShards

Each step is `run(items, ctx) -> iterator` over the previous step's output; `ctx` (TaskContext)
carries the task, the output root and the stats/failures every step reports into. EpisodeStep, the
role base class of the per-episode steps, owns the error policy: under "skip" a failing episode is
recorded as a failure (with its error) and dropped before any of its samples reach a shard; under
"stop" the error propagates and the task fails without writing a completion record.
Steps never know which executor runs them; `run_task` is all an executor calls.
"""

from __future__ import annotations

import json
import traceback
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Iterator

from . import __version__
from .annotators import make_annotator
from .encoding import Encoding
from .episode import Episode
from .errors import BuildError, DataEngineError, InputError
from .format import encode_clip
from .memory import retain_freed_memory
from .plan import Task, Unit
from .recipe import Recipe
from .shards import ShardWriter
from .sources import make_source
from .stats import merge_depth

SHARD_DIR = "shards"
PROGRESS_DIR = "_progress"


@dataclass
class TaskContext:
    task: Task
    store: Any                                    # dataengine.store.LocalStore | FsspecStore
    on_error: str                                 # "stop" | "skip"
    failures: list[dict] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    depth: dict[str, dict] = field(default_factory=dict)   # depth kind -> mergeable stats

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] = self.counters.get(name, 0) + n


class EpisodeStep:
    """Role base class for steps that transform episodes one at a time under the error policy."""

    name = "step"

    def process(self, item: Any, ctx: TaskContext) -> Any:
        raise NotImplementedError

    def run(self, items: Iterable, ctx: TaskContext) -> Iterator:
        for item in items:
            try:
                out = self.process(item, ctx)
            except Exception as exc:  # noqa: BLE001 - the policy decides; nothing is swallowed silently
                self._fail(item, exc, ctx)
                continue
            if out is not None:
                yield out

    def _fail(self, item, exc: Exception, ctx: TaskContext) -> None:
        unit = item if isinstance(item, Unit) else None
        ident = f"{unit.source}-{unit.index:06d}" if unit else getattr(item, "episode_id", "?")
        message = f"{self.name}: episode {ident}: {type(exc).__name__}: {exc}"
        if ctx.on_error == "stop":
            cls = InputError if isinstance(exc, InputError) else BuildError
            raise cls(f"task {ctx.task.task_id}, {message}") from exc
        ctx.failures.append({"episode": ident, "step": self.name, "error": message,
                             "traceback": traceback.format_exc(limit=3)})
        ctx.count("failed_episodes")


class ReadEpisodes(EpisodeStep):
    name = "read"

    def __init__(self, recipe: Recipe):
        self.sources = {s.name: (s.type, s.params) for s in recipe.sources}
        self._open: dict[str, Any] = {}

    def process(self, unit: Unit, ctx: TaskContext) -> Episode:
        if unit.source not in self._open:
            type_name, params = self.sources[unit.source]
            self._open[unit.source] = make_source(type_name, unit.source, params)
        ep = self._open[unit.source].episode(unit.index, unit.seed)
        ctx.count("failed_attempts", ep.failed_attempts)
        return ep


_ANNOTATORS: dict[str, Any] = {}  # per process: a model loads once per worker, not once per task


def _annotator(type_name: str, params: dict):
    key = json.dumps([type_name, params], sort_keys=True)
    if key not in _ANNOTATORS:
        _ANNOTATORS[key] = make_annotator(type_name, params)
    return _ANNOTATORS[key]


class Annotate(EpisodeStep):
    def __init__(self, type_name: str, params: dict, sources: list[str] | None):
        self.name = f"annotate:{type_name}"
        self.type_name, self.params, self.sources = type_name, params, sources

    def process(self, ep: Episode, ctx: TaskContext) -> Episode:
        if self.sources is not None and ep.source not in self.sources:
            return ep
        return _annotator(self.type_name, self.params).annotate(ep)


class CheckEpisodes(EpisodeStep):
    name = "check"

    def process(self, ep: Episode, ctx: TaskContext) -> Episode:
        ep.check()
        return ep


class EncodeSamples(EpisodeStep):
    """Episode -> its list of samples (one per camera), all encoded before any is passed on.

    Encoding runs on helper threads, one episode behind the source: PNG/H.264 encoding mostly
    releases the GIL, so it overlaps the simulator or decoder producing the next episode instead
    of adding to it. Output order and bytes are unchanged; at most two episodes are in memory.
    """

    name = "encode"

    def __init__(self, encoding: Encoding, provenance: dict[str, dict]):
        self.encoding = encoding
        self.provenance = provenance          # source name -> the provenance its samples carry

    def run(self, items: Iterable, ctx: TaskContext) -> Iterator:
        # Two threads, one job per camera: while the source produces the next episode, the
        # previous one's cameras are encoded; the task's last episode, which has nothing to
        # overlap, is encoded on two cores instead of one.
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="encode") as pool:
            pending = None
            for ep in items:
                futures = [pool.submit(self.encode_camera, ep, cam, ctx.task.split)
                           for cam in ep.cameras]
                if pending is not None:
                    yield from self._collect(*pending, ctx)
                pending = (ep, futures)
            if pending is not None:
                yield from self._collect(*pending, ctx)

    def _collect(self, ep: Episode, futures, ctx: TaskContext) -> Iterator[list[dict]]:
        try:
            done = [f.result() for f in futures]
        except Exception as exc:  # noqa: BLE001 - handed to the error policy like any step error
            self._fail(ep, exc, ctx)
            return
        for _, depth, _ in done:   # stats are merged here, on the task's thread: no shared writes
            if depth is not None:
                ctx.depth[depth[0]] = merge_depth(ctx.depth.get(depth[0]), depth[1])
        for _, _, modalities in done:
            for m in modalities:
                ctx.count(f"modality:{m}")
        ctx.count("episodes")
        ctx.count("frames", ep.num_frames * len(ep.cameras))
        yield [sample for sample, _, _ in done]

    def encode_camera(self, ep: Episode, cam, split: str):
        """(sample, (depth kind, stats) or None, [modalities]) of one camera; pure, thread-safe."""
        stats: dict = {}
        sample = encode_clip(ep, cam, split, self.encoding, self.provenance[ep.source], stats)
        depth = (cam.depth_kind, stats) if cam.depth is not None else None
        modalities = list(json.loads(sample["meta.json"])["members"])   # what was stored
        return sample, depth, modalities


class WriteShards:
    name = "write"

    def __init__(self, max_samples: int, max_bytes: int):
        self.max_samples, self.max_bytes = max_samples, max_bytes

    def run(self, batches: Iterable[list[dict]], ctx: TaskContext) -> Iterator:
        store = ctx.store
        publish = store.publish_file if store.remote else None
        writer = ShardWriter(store.staging_dir(SHARD_DIR), SHARD_DIR, ctx.task.task_id,
                             self.max_samples, self.max_bytes, publish)
        try:
            for samples in batches:
                for sample in samples:
                    closed = writer.write(sample)
                    if closed:
                        yield closed
            closed = writer.close_current()
            if closed:
                yield closed
        except BaseException:
            writer.abort()
            raise


def params_hash(params: dict) -> str:
    import hashlib

    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]


def build_steps(recipe: Recipe) -> list:
    common = {"recipe": recipe.name, "recipe_hash": recipe.content_hash(), "seed": recipe.seed,
              "dataengine_version": __version__}
    # Source parameters can hold absolute input paths, which samples must not carry: samples name
    # the source and the hash of its parameters; the parameters themselves are in recipe.yaml and
    # the manifest.
    provenance = {s.name: {**common, "source": {"type": s.type, "name": s.name,
                                                "params_sha256": params_hash(s.params)}}
                  for s in recipe.sources}
    annotate = [Annotate(a.type, a.params, a.sources) for a in recipe.annotators]
    return [ReadEpisodes(recipe), *annotate, CheckEpisodes(),
            EncodeSamples(recipe.encoding, provenance),
            WriteShards(recipe.shards.max_samples, recipe.shards.max_bytes)]


@dataclass
class TaskResult:
    task_id: str
    shards: list[dict]
    failures: list[dict]
    counters: dict[str, int]
    depth: dict[str, dict]
    complete: bool = True   # False: the executor gave up on the task; it has no record, a rerun redoes it


def record_rel(task_id: str) -> str:
    return f"{PROGRESS_DIR}/{task_id}.json"


def run_task(recipe: Recipe, task: Task, root: str) -> TaskResult:
    """Run the pipeline over one task and leave its completion record. Pure in (recipe, task)."""
    from .store import make_store

    retain_freed_memory()   # the episodes of this task reuse the pages of the previous one
    ctx = TaskContext(task, make_store(root), recipe.on_error)
    items: Iterable = iter(task.units)
    for step in build_steps(recipe):
        items = step.run(items, ctx)
    shards = [asdict(rec) for rec in items]
    result = TaskResult(task.task_id, shards, ctx.failures, ctx.counters, ctx.depth)
    # The record is written last: it is what makes the task's shards count as finished.
    ctx.store.write_atomic(record_rel(task.task_id), json.dumps(asdict(result), sort_keys=True).encode())
    return result


def load_record(store, task_id: str) -> TaskResult | None:
    try:
        data = json.loads(store.read_bytes(record_rel(task_id)) or b"")
        return TaskResult(**data)
    except (OSError, ValueError, TypeError):
        return None


__all__ = ["run_task", "build_steps", "TaskResult", "load_record", "DataEngineError"]
