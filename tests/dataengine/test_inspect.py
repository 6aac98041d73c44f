"""`dataengine inspect --save`: recordings read back with rerun's own RrdReader (no viewer)."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from dataengine import cli
from dataengine.format import Encoding, decode_sample, encode_clip
from dataengine.inspect import log_episode, log_sample
from dataengine.inspect.depth import DEFAULT_ALIGNMENT
from dataengine.sources import make_source

IMAGE_LAYERS = {"rgb": "EncodedImage:blob", "depth": "EncodedDepthImage:blob",
                "normal": "EncodedImage:blob", "segmentation": "SegmentationImage:buffer"}


def summarise(path) -> dict[str, dict]:
    out: dict[str, dict] = defaultdict(lambda: {"columns": set(), "rows": 0, "static": set()})
    for chunk in RrdReader(str(path)).stream().to_chunks():
        entry = out[str(chunk.entity_path).lstrip("/")]
        names = {n for n in chunk.to_record_batch().schema.names if ":" in n}
        if chunk.is_static:
            entry["static"] |= names
        else:
            entry["columns"] |= names
            entry["rows"] += chunk.num_rows
    return dict(out)


def chunk_column(path, entity: str, column: str) -> list:
    """Every value of one column of one entity, in chunk order (pyarrow -> Python)."""
    values = []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if str(chunk.entity_path).lstrip("/") == entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                values += batch.column(column).to_pylist()
    return values


def _episode(frames=5, **params):
    src = make_source("procedural", "proc", {"frames": frames, "height": 20, "width": 24, **params})
    return src.episode(0, 123)


def _record(path, fn):
    rec = rr.RecordingStream("dataengine_test")
    rec.save(str(path))
    fn(rec)
    rec.flush()
    rec.disconnect()
    return summarise(path)


def test_inspect_saves_every_modality_per_frame(built_dataset, tmp_path):
    out = tmp_path / "ins.rrd"
    assert cli.main(["inspect", str(built_dataset), "--samples", "2", "--save", str(out)]) == 0
    s = summarise(out)
    eps = {e.split("/")[0] for e in s if not e.startswith("__")}
    assert len(eps) == 1  # the first two samples are the two cameras of one episode
    ep = eps.pop()
    for cam in ("front", "left"):
        base = f"{ep}/world/cameras/{cam}"
        assert s[base]["rows"] == 6 and "Transform3D:translation" in s[base]["columns"]
        assert "Pinhole:image_from_camera" in s[f"{base}/image"]["static"]
        for layer, col in IMAGE_LAYERS.items():
            assert s[f"{base}/image/{layer}"]["rows"] == 6 and col in s[f"{base}/image/{layer}"]["columns"]
        assert "AnnotationContext:context" in s[f"{base}/image/segmentation"]["static"]
        assert s[f"{ep}/world/points/{cam}"]["rows"] == 6
        assert "TextDocument:text" in s[f"{ep}/text/meta/{cam}"]["static"]
    for plot in ("action", "state", "end_effector_position"):
        assert s[f"{ep}/plots/{plot}"]["rows"] == 6  # robot series logged once per episode
    assert "TextDocument:text" in s[f"{ep}/text/instruction"]["static"]
    assert "ViewCoordinates:xyz" in s[f"{ep}/world"]["static"]
    assert set(chunk_column(out, f"{ep}/world/cameras/front/image/rgb", "EncodedImage:media_type")[0]) \
        == {"image/png"}


def test_inspect_keys_select_samples_and_time_in_seconds(built_dataset, tmp_path):
    out = tmp_path / "keys.rrd"
    assert cli.main(["inspect", str(built_dataset), "--keys", "proc-000003_left",
                     "--save", str(out)]) == 0
    s = summarise(out)
    assert {e.split("/")[0] for e in s if not e.startswith("__")} == {"proc-000003"}
    assert "proc-000003/world/cameras/front" not in s
    times = chunk_column(out, "proc-000003/world/cameras/left/image/rgb", "time")
    assert [t.total_seconds() for t in times] == pytest.approx([i / 10.0 for i in range(6)])


def test_inspect_unknown_key_is_bad_input(built_dataset, tmp_path, capsys):
    assert cli.main(["inspect", str(built_dataset), "--keys", "nope_front",
                     "--save", str(tmp_path / "x.rrd")]) == 2
    assert "nope_front" in capsys.readouterr().err


def test_point_cloud_is_world_backprojection(tmp_path):
    ep = _episode(frames=2)
    s = _record(tmp_path / "ep.rrd", lambda rec: log_episode(rec, ep, max_points=10**6))
    cam = ep.cameras[0]
    pts = chunk_column(tmp_path / "ep.rrd", f"{ep.episode_id}/world/points/{cam.name}",
                       "Points3D:positions")[0]
    pts = np.asarray(pts, np.float64)
    assert len(pts) == int((cam.depth[0] > 0).sum())
    # Procedural scene: every valid pixel lies on the table (z = 0) or on a sphere above it.
    assert pts[:, 2].min() == pytest.approx(0.0, abs=1e-4)
    assert s[f"{ep.episode_id}/world/cameras/{cam.name}/image/depth"]["rows"] == 2


def test_recipe_preview_logs_first_episode(tmp_path, recipe_file):
    out = tmp_path / "preview.rrd"
    assert cli.main(["inspect", "--recipe", str(recipe_file), "--save", str(out)]) == 0
    s = summarise(out)
    assert {e.split("/")[0] for e in s if not e.startswith("__")} == {"proc-000000"}
    assert s["proc-000000/world/cameras/left/image/normal"]["rows"] == 6
    assert not (tmp_path / "data").exists()


def test_relative_depth_and_flow_from_a_stored_sample(tmp_path):
    ep = _episode(frames=3)
    cam = ep.cameras[0]
    d = cam.depth
    cam.depth = np.where(d > 0, (d - d[d > 0].min()) / np.ptp(d[d > 0]), 0).astype(np.float32)
    cam.depth_kind = "relative"
    cam.flow = np.zeros(cam.rgb.shape[:3] + (2,), np.float32)
    cam.flow[..., 0] = 1.5
    members = encode_clip(ep, cam, "train", Encoding(), {})
    item = decode_sample({k: v for k, v in members.items() if k != "__key__"}, "test")
    out = tmp_path / "rel.rrd"
    s = _record(out, lambda rec: log_sample(rec, item))
    base = f"{ep.episode_id}/world/cameras/{cam.name}/image"
    assert s[f"{base}/flow"]["rows"] == 3
    note = chunk_column(out, f"{ep.episode_id}/text/point_cloud/{cam.name}", "TextDocument:text")
    assert "default" in str(note) and "NOT metric" in str(note)
    pts = np.asarray(chunk_column(out, f"{ep.episode_id}/world/points/{cam.name}",
                                  "Points3D:positions")[0])
    z_cam = (pts - cam.T_world_cam[0, :3, 3]) @ cam.T_world_cam[0, :3, :3]  # world -> camera
    scale, shift = DEFAULT_ALIGNMENT["relative"]
    assert z_cam[:, 2].min() >= shift - 1e-4 and z_cam[:, 2].max() <= scale + shift + 1e-4


def test_stored_scale_shift_is_used_and_said(tmp_path):
    ep = _episode(frames=2)
    cam = ep.cameras[0]
    cam.depth_kind = "relative"
    cam.depth = np.where(cam.depth > 0, cam.depth / cam.depth.max(), 0).astype(np.float32)
    cam.provenance["depth"] = {"name": "test", "scale": 2.0, "shift": 0.25}
    ep.cameras = [cam]
    out = tmp_path / "stored.rrd"
    _record(out, lambda rec: log_episode(rec, ep))
    note = str(chunk_column(out, f"{ep.episode_id}/text/point_cloud/{cam.name}", "TextDocument:text"))
    assert "stored scale 2 shift 0.25" in note
