"""Hostile image files (frame folders, ROS CompressedImage payloads): headers claiming huge images
are refused before OpenCV allocates them; the error names the file."""

from __future__ import annotations

import os
import struct
import subprocess
import sys

import cv2
import numpy as np
import pytest

from dataengine.errors import InputError
from dataengine.image_header import check_image_bytes, image_size

from .test_decoding import _npy_header_only, _png_header_only


def _jpeg_claiming(width: int, height: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.zeros((16, 16, 3), np.uint8))
    data = bytearray(buf.tobytes())
    i = data.index(b"\xff\xc0")                        # baseline SOF0: length, precision, H, W
    data[i + 5:i + 9] = struct.pack(">HH", height, width)
    return bytes(data)


@pytest.mark.parametrize("ext,encode", [(".png", None), (".jpg", None), (".bmp", None), (".webp", None)])
def test_header_sizes_match_opencv(ext, encode):
    img = np.zeros((37, 53, 3), np.uint8)
    ok, buf = cv2.imencode(ext, img)
    assert image_size(buf.tobytes()) == (53, 37)


def test_bombs_are_refused_from_the_header():
    for data in (_png_header_only(20000, 20000), _jpeg_claiming(30000, 20000)):
        with pytest.raises(InputError, match="more than 4096 a side"):
            check_image_bytes(data, "frame.png")


BOUNDED = """
import resource, subprocess, sys
vm_limit = 3 << 30
resource.setrlimit(resource.RLIMIT_AS, (vm_limit, vm_limit))
from dataengine.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("name,data", [
    ("000001.png", _png_header_only(20000, 20000)),
    ("000001.jpg", _jpeg_claiming(20000, 20000)),
])
def test_frame_folder_bomb_stops_annotate_with_the_file_named(tmp_path, name, data):
    clip = tmp_path / "clip"
    clip.mkdir()
    cv2.imwrite(str(clip / ("000000" + name[-4:])), np.zeros((16, 16, 3), np.uint8))
    (clip / name).write_bytes(data)
    proc = subprocess.run([sys.executable, "-c", BOUNDED, "annotate", str(clip), "--out",
                           str(tmp_path / "out"), "--quiet", "--depth", "none", "--normals", "none"],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "MALLOC_ARENA_MAX": "2"})
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert name in proc.stderr and "20000" in proc.stderr and "Traceback" not in proc.stderr


def test_depth_npy_claiming_a_huge_array_is_refused(tmp_path):
    from dataengine.sources.frame_folder import _read_depth_file

    f = tmp_path / "000000.npy"
    f.write_bytes(_npy_header_only((200_000, 200_000)))
    with pytest.raises(InputError, match=r"depth array is \[200000, 200000\]"):
        _read_depth_file(f, str(f))
