"""Hostile videos: garbage, empty, oversized frames and decompression bombs are named errors, and
decoding memory is bounded before it is spent."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from dataengine.errors import InputError
from dataengine.sources import video_decode

av = pytest.importorskip("av")


def _write_video(path, frames: int, height: int, width: int) -> None:
    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=5)
        s.width, s.height, s.pix_fmt = width, height, "yuv420p"
        black = np.zeros((height, width, 3), np.uint8)
        for _ in range(frames):
            c.mux(s.encode(av.VideoFrame.from_ndarray(black, format="rgb24")))
        c.mux(s.encode(None))


def test_frames_wider_than_the_limit_are_refused_from_the_header(tmp_path):
    path = tmp_path / "wide.mp4"
    _write_video(path, 2, 16, 4112)
    with pytest.raises(InputError, match=r"wide.mp4: frames are 4112x16, more than 4096 pixels a side"):
        video_decode.decode_video(path)


def test_decoded_bytes_are_bounded(tmp_path, monkeypatch):
    path = tmp_path / "long.mp4"
    _write_video(path, 40, 64, 64)                    # 12 kB of RGB per frame
    assert path.stat().st_size < 20_000
    monkeypatch.setattr(video_decode, "MAX_DECODED_BYTES", 12288 * 10)   # room for 10 frames
    with pytest.raises(InputError, match=r"long.mp4: more than 10 frames of 64x64"):
        video_decode.decode_video(path)


@pytest.mark.parametrize("content,expected", [
    (b"", "empty file"), (b"hello", "cannot open as a video"), (bytes(range(256)) * 20, "cannot open"),
])
def test_garbage_videos_stop_annotate_with_a_named_error(tmp_path, content, expected):
    videos = tmp_path / "videos"
    videos.mkdir()
    (videos / "clip.mp4").write_bytes(content)
    proc = subprocess.run([sys.executable, "-m", "dataengine.cli", "annotate", str(videos), "--out",
                           str(tmp_path / "out"), "--quiet"], capture_output=True, text=True)
    assert proc.returncode == 2 and "clip.mp4" in proc.stderr and expected in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "manifest.json").exists()
