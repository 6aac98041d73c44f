"""Hostile samples: every malformed meta.json field or member is a FormatError naming shard, sample
and field (loader), a problem (verify, exit 1), skippable and counted once (on_error="skip")."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import zlib

import pytest
from torch.utils.data import DataLoader

from dataengine import open_dataset
from dataengine.errors import FormatError

from . import craft

DEEP = "[" * 100_000 + "]" * 100_000


_cli = craft.run_cli


def _png_header_only(rows: int, cols: int, colour: int = 2, depth: int = 8) -> bytes:
    """A tiny PNG whose IHDR claims rows x cols (its data stream is a few bytes)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", cols, rows, depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + \
        chunk(b"IEND", b"")


def _npy_header_only(shape, dtype="<f4") -> bytes:
    header = repr({"descr": dtype, "fortran_order": False, "shape": tuple(shape)}).encode()
    header += b" " * (63 - (10 + len(header)) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header + b"\0" * 64


def _three_frames(key, members):
    """meta.json consistent with itself for 3 frames while the members hold 6."""
    meta = json.loads(members["meta.json"])
    for name in ("T_world_cam", "action", "state", "ee_pose"):
        meta[name] = meta[name][:3]
    meta.update(num_frames=3, keyframes=[0])
    return key, {**members, "meta.json": json.dumps(meta).encode()}


# (case id, change, text the error must contain)
META_CASES = [
    ("K-nan", craft.raw_meta(lambda t: t.replace('"K":[[', '"K":[[NaN,', 1)), "NaN"),
    ("K-string", craft.set_meta(K="eye"), "'K'"),
    ("K-2x2", craft.set_meta(K=[[1, 0], [0, 1]]), "'K' has shape [2, 2]"),
    ("K-ragged", craft.set_meta(K=[[1, 0, 0], [0, 1], [0, 0, 1]]), "'K'"),
    ("K-zero-focal", craft.set_meta(K=[[0, 0, 1], [0, 0, 1], [0, 0, 1]]), "focal"),
    ("pose-inf", craft.raw_meta(lambda t: t.replace('"T_world_cam":[[[', '"T_world_cam":[[[1e400,', 1)),
     "'T_world_cam'"),
    ("pose-shape", craft.set_meta(T_world_cam=[[[1, 0, 0, 0]] * 4]), "'T_world_cam' has shape"),
    ("pose-last-row", craft.set_meta(T_world_cam=[[[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [1, 1, 1, 1]]] * 6),
     "last row"),
    ("frames-string", craft.set_meta(num_frames="6"), "'num_frames'"),
    ("frames-zero", craft.set_meta(num_frames=0), "'num_frames'"),
    ("frames-huge", craft.set_meta(num_frames=10**12), "'num_frames'"),
    ("frames-bool", craft.set_meta(num_frames=True), "'num_frames'"),
    ("frames-disagree", lambda k, m: _three_frames(k, m), "PNG header says 144x32"),
    ("fps-negative", craft.set_meta(fps=-5), "'fps'"),
    ("fps-string", craft.set_meta(fps="fast"), "'fps'"),
    ("height-string", craft.set_meta(height="24"), "'height'"),
    ("height-wrong", craft.set_meta(height=48), "PNG header"),
    ("width-missing", craft.set_meta(width=None), "'width'"),
    ("episode-id-int", craft.set_meta(episode_id=5), "'episode_id'"),
    ("key-mismatch", craft.set_meta(key="someone_else"), "'key'"),
    ("instruction-list", craft.set_meta(instruction=["a"]), "'instruction'"),
    ("members-list", craft.set_meta(members=["rgb.png"]), "'members'"),
    ("member-missing", craft.set_meta(members={"rgb": "rgb.png", "depth": "nothere.png"}), "nothere.png"),
    ("depth-step-zero", lambda k, m: craft.set_meta(depth={**json.loads(m["meta.json"])["depth"], "step": 0})(k, m),
     "'depth.step'"),
    ("depth-kind", lambda k, m: craft.set_meta(depth={**json.loads(m["meta.json"])["depth"], "kind": "feet"})(k, m),
     "'depth.kind'"),
    ("keyframes-range", craft.set_meta(keyframes=[0, 99]), "'keyframes'"),
    ("action-rows", craft.set_meta(action=[[0.0] * 7] * 2), "'action'"),
    ("action-strings", craft.set_meta(action=[["x"] * 7] * 6), "'action'"),
    ("json-deep", craft.raw_meta(lambda t: t.replace('"extra":', f'"deep":{DEEP},"extra":', 1)), "levels deep"),
    ("json-invalid", craft.raw_meta(lambda t: t[:-10]), "not valid JSON"),
    ("json-not-object", craft.raw_meta(lambda t: "[1, 2]"), "expected an object"),
    ("version-newer", craft.set_meta(format_version="9.0"), "newer"),
    ("png-bomb", craft.set_member("rgb.png", _png_header_only(20000, 20000)), "PNG header says 20000x20000"),
    ("png-garbage", craft.set_member("depth.png", b"\x89PNG not really"), "not a PNG"),
    ("png-channels", craft.set_member("rgb.png", _png_header_only(6 * 24, 32, colour=0)), "channel"),
]


@pytest.fixture
def hostile(built_dataset, tmp_path):
    def make(change):
        root = craft.copy_dataset(built_dataset, tmp_path / "ds")
        shard, key = craft.rewrite_shard(root, change)
        return root, shard, key
    return make


@pytest.mark.parametrize("change,expected", [c[1:] for c in META_CASES], ids=[c[0] for c in META_CASES])
def test_bad_sample_is_named_error_skippable_and_verify_problem(hostile, change, expected):
    root, shard, key = hostile(change)
    with pytest.raises(FormatError) as info:
        list(open_dataset(root))
    msg = str(info.value)
    assert shard.name in msg and expected in msg, msg
    assert len(msg) < 600, "an error never echoes a hostile value in full"
    # skip: the one bad sample is counted once, the 11 others are delivered
    ds = open_dataset(root, on_error="skip")
    with pytest.warns(RuntimeWarning):
        items = list(ds)
    assert len(items) == 11 and len(ds.errors) == 1 and shard.name in ds.errors[0]
    proc = _cli("verify", str(root), "--quiet")
    assert proc.returncode == 1 and shard.name in proc.stdout and "Traceback" not in proc.stderr


def test_npy_header_claiming_huge_shape_is_refused_before_allocating(hostile, tmp_path):
    def to_npy(key, members):
        meta = json.loads(members["meta.json"])
        meta["members"]["depth"] = "depth.npy"
        members = {k: v for k, v in members.items() if k != "depth.png"}
        return key, {**members, "meta.json": json.dumps(meta).encode(),
                     "depth.npy": _npy_header_only((100_000, 10_000, 10_000))}
    root, shard, _ = hostile(to_npy)
    code = _bounded_read(root)
    assert code.returncode == 0, code.stderr
    assert "npy header says [100000, 10000, 10000]" in code.stdout and shard.name in code.stdout


def test_png_bomb_is_refused_under_a_memory_limit(hostile):
    root, shard, _ = hostile(craft.set_member("rgb.png", _png_header_only(20000, 20000)))
    code = _bounded_read(root)
    assert code.returncode == 0, code.stderr
    assert "20000x20000" in code.stdout and shard.name in code.stdout


def test_sample_claiming_more_than_the_budget_is_refused(hostile):
    root, shard, _ = hostile(craft.set_meta(num_frames=6, height=16384, width=16384))
    with pytest.raises(FormatError, match="per-sample budget"):
        list(open_dataset(root))
    # the budget is the caller's: 1 KiB refuses every sample (6x24x32 RGB is 13.8 kB), each counted
    ds = open_dataset(root, modalities=["rgb"], max_sample_bytes=1 << 10, on_error="skip")
    with pytest.warns(RuntimeWarning):
        assert list(ds) == []
    assert len(ds.errors) == 12 and all("budget" in e for e in ds.errors)


BOUNDED = """
import resource, sys
import cv2, numpy, torch  # mapped before the limit: the limit bounds what reading adds
import dataengine.loader
from dataengine import open_dataset
from dataengine.errors import FormatError
vm = int(next(l for l in open('/proc/self/status') if l.startswith('VmSize')).split()[1]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + (512 << 20), vm + (512 << 20)))  # 512 MiB headroom
try:
    numpy.ones(600 << 20, numpy.uint8)
    sys.exit("the memory limit does not hold")
except MemoryError:
    pass
try:
    list(open_dataset(sys.argv[1]))
except FormatError as exc:
    print(exc)
"""


def _bounded_read(root):
    """Read the dataset in a subprocess whose address space may grow by 512 MiB at most: an
    allocation of the claimed size would fail there with MemoryError (a traceback, exit 1)."""
    env = {**os.environ, "MALLOC_ARENA_MAX": "2"}   # glibc's per-thread arenas reserve 64 MiB each
    return subprocess.run([sys.executable, "-c", BOUNDED, str(root)], capture_output=True, text=True,
                          timeout=120, env=env)


def test_gnu_sparse_member_is_refused(built_dataset, tmp_path):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    shard = root / craft.manifest(root)["shards"][0]["path"]
    work = tmp_path / "sparse"
    work.mkdir()
    big = work / "proc-000000_front.depth.npy"
    with open(big, "wb") as f:
        f.truncate(8 << 30)                      # 8 GiB of holes: a few bytes in the archive
    subprocess.run(["tar", "--sparse", "--format=gnu", "-cf", str(shard), "-C", str(work), big.name],
                   check=True)
    assert shard.stat().st_size < 1 << 20
    craft.refresh_entry(root)
    code = _bounded_read(root)
    assert code.returncode == 0, code.stderr
    assert "GNU sparse" in code.stdout and shard.name in code.stdout


def test_too_many_members_in_one_sample(hostile):
    root, shard, _ = hostile(lambda k, m: (k, {**m, **{f"x{i}.bin": b"" for i in range(70)}}))
    with pytest.raises(FormatError, match="more than 64 members"):
        list(open_dataset(root))


def test_shard_truncated_at_a_sample_boundary_is_an_error_not_a_short_epoch(built_dataset, tmp_path):
    root = craft.copy_dataset(built_dataset, tmp_path / "ds")
    entry = craft.manifest(root)["shards"][0]
    shard = root / entry["path"]
    samples = craft.read_samples(shard)
    craft.write_tar(shard, samples[:-1])        # a valid tar, one sample short; manifest unchanged
    with pytest.raises(FormatError, match=f"{shard.name}: shard ends after 2 samples, the manifest lists 3"):
        list(open_dataset(root))
    ds = open_dataset(root, on_error="skip")
    with pytest.warns(RuntimeWarning):
        items = list(ds)
    assert len(items) == 11 and len(ds.errors) == 1
    proc = _cli("verify", str(root), "--quiet")
    assert proc.returncode == 1 and "2 samples, manifest lists 3" in proc.stdout


def test_lost_samples_counted_once_each_with_dataloader_workers(hostile):
    root, shard, _ = hostile(craft.set_meta(K="eye"))
    ds = open_dataset(root, on_error="skip", modalities=["rgb"])
    batches = list(DataLoader(ds, batch_size=None, num_workers=2))   # workers warn in their own process
    assert len(batches) == 11
    assert len(ds.errors) == 1 and shard.name in ds.errors[0]
    ds.set_epoch(1)
    assert len(list(DataLoader(ds, batch_size=None, num_workers=2))) == 11
    assert len(ds.errors) == 2          # one per lost sample per pass
    ds.clear_errors()
    assert ds.errors == []


@pytest.mark.parametrize("options,expected", [
    ({"num_frames": 0}, "num_frames"), ({"num_frames": "8"}, "num_frames"),
    ({"clip_len": -1}, "clip_len"), ({"frame_stride": 0}, "frame_stride"),
    ({"resize": (64,)}, "resize"), ({"resize": (0, 64)}, "resize"), ({"crop": (10**6, 8)}, "crop"),
    ({"clip_start": "middle"}, "clip_start"), ({"num_frames": 4, "clip_len": 2}, "exclusive"),
])
def test_bad_loader_options_are_refused_when_opening(built_dataset, options, expected):
    with pytest.raises(ValueError, match=expected):
        open_dataset(built_dataset, **options)


def test_frame_selection_errors_name_the_sample(built_dataset):
    with pytest.raises(FormatError, match=r"sample 'proc-\d+_\w+'.*clip_len"):
        list(open_dataset(built_dataset, clip_len=100))


def test_misspelt_option_is_a_type_error(built_dataset):
    with pytest.raises(TypeError, match="num_frame"):
        open_dataset(built_dataset, num_frame=8)


@pytest.mark.parametrize("options", [{"shuffle": "yes"}, {"modalities": "rgb"}, {"modalities": [1]},
                                     {"modalities": ["colour"]}, {"on_error": "ignore"}])
def test_wrongly_typed_options_are_named(built_dataset, options):
    with pytest.raises(ValueError, match=next(iter(options))):
        open_dataset(built_dataset, **options)


def test_package_level_open_dataset_keeps_its_signature():
    import inspect

    import dataengine

    params = inspect.signature(dataengine.open_dataset).parameters
    assert "num_frames" in params and "on_error" in params
