"""Size and speed of each member encoding (the table behind the defaults in docs/format.md).

    python benchmarks/encoding.py [--res 128] [--frames 16] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from dataengine import codecs
from dataengine.sources import make_source


def _time(fn, repeats=5):
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def rows_for(ep):
    cam = ep.cameras[0]
    T = cam.num_frames
    valid = cam.depth > 0
    off, step = codecs.depth_quantisation(cam.depth, valid, "metric")
    cases = [
        ("rgb", "png level 1", lambda: codecs.encode_png(cam.rgb, 1), lambda b: codecs.decode_png(b, T, 3, np.uint8)),
        ("rgb", "png level 6", lambda: codecs.encode_png(cam.rgb, 6), lambda b: codecs.decode_png(b, T, 3, np.uint8)),
        ("rgb", "png level 9", lambda: codecs.encode_png(cam.rgb, 9), lambda b: codecs.decode_png(b, T, 3, np.uint8)),
        ("rgb", "h264 crf 18", lambda: codecs.encode_h264(cam.rgb, ep.fps, 18), lambda b: codecs.decode_h264(b, T)),
        ("rgb", "h264 crf 28", lambda: codecs.encode_h264(cam.rgb, ep.fps, 28), lambda b: codecs.decode_h264(b, T)),
        ("rgb", "npy", lambda: codecs.encode_npy(cam.rgb), codecs.decode_npy),
        ("depth", "png16 (0.1 mm)", lambda: codecs.encode_depth_png(cam.depth, valid, off, step),
         lambda b: codecs.decode_depth_png(b, T, off, step)),
        ("depth", "npy float32", lambda: codecs.encode_npy(cam.depth), codecs.decode_npy),
        ("normal", "png16", lambda: codecs.encode_normal_png(cam.normal), lambda b: codecs.decode_normal_png(b, T)),
        ("normal", "npy float32", lambda: codecs.encode_npy(cam.normal), codecs.decode_npy),
    ]
    rows = []
    for modality, name, enc, dec in cases:
        t_enc, data = _time(enc)
        t_dec, _ = _time(lambda: dec(data))
        rows.append({"modality": modality, "encoding": name, "kB_per_frame": round(len(data) / T / 1e3, 2),
                     "encode_ms_per_frame": round(1e3 * t_enc / T, 3),
                     "decode_ms_per_frame": round(1e3 * t_dec / T, 3)})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=128)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    ep = make_source("procedural", "p", {"frames": args.frames, "height": args.res, "width": args.res,
                                         "cameras": ["front"]}).episode(0, 0)
    rows = rows_for(ep)
    print(f"{'modality':8} {'encoding':16} {'kB/frame':>9} {'enc ms/fr':>10} {'dec ms/fr':>10}")
    for r in rows:
        print(f"{r['modality']:8} {r['encoding']:16} {r['kB_per_frame']:>9.2f} "
              f"{r['encode_ms_per_frame']:>10.3f} {r['decode_ms_per_frame']:>10.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"resolution": args.res, "frames": args.frames, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
