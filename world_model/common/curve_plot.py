"""Curves of a model against copying the first frame, drawn with OpenCV (no plotting library
needed): the panels of the world-model benchmarks' plots (benchmarks/rgbdn_world_model.py's scaling
plot, benchmarks/world_model_steps.py's steps plot)."""

from __future__ import annotations

import numpy as np


def curve_panel(img, xs, series, title, ticks, pad, xlabel: str = "training episodes") -> None:
    """One panel into `img` (a view of a larger picture): each series of `series` (model, copy) as a
    line over `xs` (log10 of the ticks), labelled, scaled to the values shown."""
    import cv2

    H, W = img.shape[:2]
    vals = np.concatenate([v[np.isfinite(v)] for v in series.values()] + [np.zeros(0)])
    lo, hi = (float(vals.min()), float(vals.max())) if len(vals) else (0.0, 1.0)
    lo, hi = (lo - 0.5, hi + 0.5) if hi - lo < 1e-9 else (lo - 0.08 * (hi - lo), hi + 0.08 * (hi - lo))
    x0, x1 = (float(xs.min()), float(xs.max())) if len(xs) else (0.0, 1.0)
    x1 = x1 if x1 > x0 else x0 + 1
    to_px = lambda x, y: (int(pad + (x - x0) / (x1 - x0) * (W - 2 * pad)),  # noqa: E731
                          int(H - pad - (y - lo) / (hi - lo) * (H - 2 * pad)))
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.rectangle(img, (pad, pad), (W - pad, H - pad), (0, 0, 0), 1)
    cv2.putText(img, title, (pad - 30, pad - 20), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for y in (lo, hi):
        cv2.putText(img, f"{y:.4g}", (2, to_px(x0, y)[1] + 4), font, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    for x, t in zip(xs, ticks):
        cv2.putText(img, str(t), (to_px(x, lo)[0] - 10, H - pad + 18), font, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, xlabel, (W // 2 - 55, H - 12), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (who, colour) in enumerate((("copy_first_frame", (150, 150, 150)), ("model", (200, 80, 0)))):
        cv2.putText(img, who.replace("_", " "), (W - pad - 120, pad + 15 + 14 * k), font, 0.35, colour, 1,
                    cv2.LINE_AA)
        pts = [to_px(x, y) for x, y in zip(xs, series[who]) if np.isfinite(y)]
        for a, b in zip(pts, pts[1:]):
            cv2.line(img, a, b, colour, 2, cv2.LINE_AA)
        for q in pts:
            cv2.circle(img, q, 4, colour, -1, cv2.LINE_AA)
