"""Build throughput on 1 and 2 local workers and on a local Ray cluster, with scheduling overhead
and peak memory (RSS of the whole process tree, sampled every 50 ms).

    python benchmarks/scale.py [--recipe recipes/pybullet_suite.yaml] [--episodes 8] [--json out.json]

Scheduling overhead = wall time - (in-process serial time / workers): what an executor costs
beyond the work itself (process or cluster start-up, pickling, scheduling, result collection).
The baseline is the same recipe run serially in this process (workers 0), in the same run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

from dataengine.build import build
from dataengine.recipe import load_recipe

REPO = Path(__file__).resolve().parents[1]


class PeakRSS:
    """Peak resident memory of this process and all its descendants while the block runs."""

    def __enter__(self):
        self.peak, self._stop = 0, threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self):
        me = psutil.Process()
        while not self._stop.is_set():
            total = 0
            for p in [me] + me.children(recursive=True):
                try:
                    total += p.memory_info().rss
                except psutil.Error:
                    pass
            self.peak = max(self.peak, total)
            time.sleep(0.05)

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def run(recipe, executor: str, workers: int, out: Path) -> dict:
    cfg = recipe.executor.model_copy(update={"type": executor, "workers": workers})
    with PeakRSS() as mem:
        t0 = time.perf_counter()
        summary = build(recipe.model_copy(update={"executor": cfg}), out, progress=False)
        wall = time.perf_counter() - t0
    return {"executor": executor, "workers": workers, "seconds": round(wall, 2),
            "episodes": summary.episodes, "samples": summary.samples,
            "episodes_per_hour": round(3600 * summary.episodes / wall, 1),
            "peak_rss_mb": round(mem.peak / 1e6, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = REPO / "recipes" / "pybullet_suite.yaml"
    ap.add_argument("--recipe", type=Path, default=default if default.exists() else REPO / "recipes/quickstart.yaml")
    ap.add_argument("--episodes", type=int, default=8, help="episodes per source (keeps the run short)")
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    recipe = load_recipe(args.recipe)
    recipe = recipe.model_copy(update={"sources": [s.model_copy(update={"episodes": args.episodes})
                                                   for s in recipe.sources]})
    configs = [("local", 0), ("local", 1), ("local", 2)] + ([] if args.no_ray else [("ray", 1), ("ray", 2)])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (executor, workers) in enumerate(configs):
            rows.append(run(recipe, executor, workers, Path(tmp) / f"out{i}"))
    serial = rows[0]["seconds"]
    for r in rows:
        n = max(r["workers"], 1)
        r["overhead_s"] = round(r["seconds"] - serial / n, 2)
        r["speedup_vs_serial"] = round(serial / r["seconds"], 2)
    print(f"recipe {args.recipe.name}, {args.episodes} episodes per source; baseline: serial in-process")
    print(f"{'executor':8} {'workers':>7} {'seconds':>8} {'ep/hour':>9} {'speedup':>8} {'overhead s':>10} {'peak MB':>8}")
    for r in rows:
        print(f"{r['executor']:8} {r['workers']:>7} {r['seconds']:>8.2f} {r['episodes_per_hour']:>9.0f} "
              f"{r['speedup_vs_serial']:>8.2f} {r['overhead_s']:>10.2f} {r['peak_rss_mb']:>8.0f}")
    if args.json:
        args.json.write_text(json.dumps({"recipe": str(args.recipe), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
