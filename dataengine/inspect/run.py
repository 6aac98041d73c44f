"""`dataengine inspect`: choose samples of a dataset (or a recipe's first episode) and log them."""

from __future__ import annotations

from typing import Sequence

from ..errors import InputError
from ..stored import DEFAULT_SAMPLES, iter_samples
from .points import MAX_POINTS
from .rrlog import log_episode, log_sample
from .sinks import open_recording


def log_dataset(rec, source, samples: int | None = DEFAULT_SAMPLES,
                keys: Sequence[str] | None = None, max_points: int = MAX_POINTS) -> list[str]:
    """Log the chosen samples; returns their keys. Robot series are logged once per episode."""
    logged, episodes = [], set()
    for item in iter_samples(source, samples, keys):
        ep = item["meta"]["episode_id"]
        log_sample(rec, item, robot=ep not in episodes, max_points=max_points)
        episodes.add(ep)
        logged.append(item["meta"]["key"] if "key" in item["meta"] else ep)
    return logged


def first_episode(recipe_path: str, with_annotators: bool = True):
    """The first episode a build of this recipe would produce (first source, index 0, its seed),
    with the recipe's annotators applied as the pipeline applies them."""
    from ..annotators import make_annotator
    from ..plan import plan_units
    from ..recipe import load_recipe
    from ..sources import make_source

    recipe = load_recipe(recipe_path)
    src = recipe.sources[0]
    unit = plan_units(recipe, {s.name: int(s is src) for s in recipe.sources})[0]
    ep = make_source(src.type, src.name, src.params).episode(unit.index, unit.seed)
    for a in recipe.annotators if with_annotators else []:
        if a.sources is None or ep.source in a.sources:
            ep = make_annotator(a.type, a.params).annotate(ep)
    ep.check()
    return ep


def inspect(source: str | None = None, recipe: str | None = None, samples: int | None = None,
            keys: Sequence[str] | None = None, save=None, spawn=False, serve=False,
            port: int = 9876, max_points: int = MAX_POINTS) -> list[str]:
    """The command: returns lines to print. Exactly one of `source` and `recipe`."""
    if (source is None) == (recipe is None):
        raise InputError("inspect: give a dataset (DIR or URL) or --recipe RECIPE, not both")
    if samples is not None and keys:
        raise InputError("inspect: --samples and --keys exclude each other")
    out = open_recording("dataengine_inspect", save, spawn, serve, port)
    try:
        if recipe is not None:
            ep = first_episode(recipe)
            log_episode(out.rec, ep, max_points)
            lines = [f"logged episode {ep.episode_id} ({len(ep.cameras)} cameras, {ep.num_frames} "
                     f"frames) of {recipe}"]
        else:
            keys_logged = log_dataset(out.rec, source, DEFAULT_SAMPLES if samples is None and not keys
                                      else samples, keys, max_points)
            lines = [f"logged {len(keys_logged)} samples: {', '.join(keys_logged)}"]
    except BaseException:
        out.abort()   # a bad shard half-way: no recording of the samples before it under OUT.rrd
        raise
    lines += out.notes
    for line in lines:
        print(line, flush=True)
    out.close(wait=serve)
    return lines
