"""Success rates with 95 % Wilson intervals, and the table in the paper's Table 4 layout (methods as
rows, the tasks as columns, success in percent)."""

from __future__ import annotations

import math

# the paper's Table 4 columns, with this project's analogue of each RLBench task
PAPER_TASKS = {"close_box": "close box", "open_drawer": "open drawer", "open_jar": "open jar",
               "open_microwave": "open microwave", "put_knife": "put knife", "sweep_to_dustpan": "sweep to dustpan",
               "lid_off": "lid off", "take_off_scale": "weighing off", "water_plants": "water plants"}
# Table 4 of the paper (success %, 100 episodes per task, RLBench)
PAPER_TABLE4 = {
    "Image-BC": dict(zip(PAPER_TASKS, (53, 4, 0, 5, 0, 0, 12, 21, 0))),
    "UniPi*": dict(zip(PAPER_TASKS, (81, 67, 38, 72, 66, 49, 70, 68, 35))),
    "4DWM (Ours)": dict(zip(PAPER_TASKS, (88, 80, 44, 70, 70, 56, 73, 62, 41))),
}


def wilson(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (sensible at 0 and n, unlike the normal one)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def task_entry(successes: list[bool], seconds: float | None = None) -> dict:
    """`seconds`: the rows' rollouts' wall time in all (world-model sampling included), reported
    per episode."""
    n, k = len(successes), int(sum(successes))
    lo, hi = wilson(k, n)
    # per_episode in evaluation order (the seeds are the JSON's eval_seeds): which scenes failed, for
    # stepping through them and for comparing two runs episode by episode
    entry = {"success_rate": k / n if n else 0.0, "episodes": n, "successes": k, "ci95": [lo, hi],
             "per_episode": [bool(s) for s in successes]}
    if seconds is not None and n:
        entry["seconds_per_episode"] = round(seconds / n, 3)
    return entry


def format_table(rows: dict[str, dict], tasks: list[str]) -> str:
    """Markdown: one row per method, `rate % [low-high]` per task (the interval where the entry has
    one), and the mean over the tasks."""
    head = ["method"] + [PAPER_TASKS.get(t, t.replace("_", " ")) for t in tasks] + ["mean"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, entry in rows.items():
        cells, rates = [], []
        for t in tasks:
            e = entry["tasks"].get(t)
            if e is None:
                cells.append("")
                continue
            rates.append(e["success_rate"])
            ci = f" [{100 * e['ci95'][0]:.0f}-{100 * e['ci95'][1]:.0f}]" if "ci95" in e else ""
            cells.append(f"{100 * e['success_rate']:.0f}{ci}")
        mean = f"{100 * sum(rates) / len(rates):.0f}" if rates else ""
        lines.append("| " + " | ".join([name] + cells + [mean]) + " |")
    return "\n".join(lines)
