"""`--report DIR` for Table 3: table3.md (the table, how LPIPS and the estimators-only path ran) and,
for the best and the worst clip by the model's mean PSNR over its views, a side-by-side video:
one row per view, [source camera | estimators only | model | oracle | the view's real frame]."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_report3(folder: Path, result: dict, videos: list) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "table3.md").write_text(
        f"# Table 3: novel views from the {result['source_camera']} camera, {result['data']} ({result['split']}), "
        f"run {result['run']}\n\n{result['table']}\n\nLPIPS {result['lpips']}. Estimators only: "
        f"{result['estimators_only']}. Columns per frame: source | estimators only | model | oracle | real.\n")
    psnr: dict[str, list] = {}
    for r in result["rows"]:
        if r["method"] == "model" and r["seed"] == 0:
            psnr.setdefault(r["key"], []).append(r["psnr"])
    if not psnr:
        return
    order = sorted(psnr, key=lambda k: np.mean(psnr[k]))
    by_key = {v["key"]: v for v in videos}
    for label, key in (("worst", order[0]), ("best", order[-1])):
        write_video(folder / f"table3_{label}_{_safe(key)}.mp4", by_key[key])


def grid(clip: dict, t: int) -> np.ndarray:
    """Frame t of the report video: a row per view (see the module docstring)."""
    rows = []
    for cam, real in clip["truth"].items():
        panels = [clip["source"][t]] + [clip["renders"][m][cam][t] for m in ("estimators_only", "model", "oracle")
                                        if m in clip["renders"]] + [real[t]]
        rows.append(np.concatenate(panels, axis=1))
    return np.concatenate(rows, axis=0)


def write_video(path: Path, clip: dict, fps: float = 4.0) -> None:
    import cv2

    T = clip["source"].shape[0]
    first = grid(clip, 0)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")      # a killed run leaves no half video
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (first.shape[1], first.shape[0]))
    for t in range(T):
        writer.write(cv2.cvtColor(grid(clip, t), cv2.COLOR_RGB2BGR))
    writer.release()
    tmp.replace(path)


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in key)[:60]
