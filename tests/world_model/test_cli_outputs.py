"""`world-model reconstruct` into a folder an earlier run wrote: the earlier run's clips and
summary.json are removed when a run starts; summary.json is rewritten as each clip's files are
complete and says "complete": true at the end, so the folder never claims clips that this run did
not write, and a killed run leaves a true partial summary."""

import json
import signal
import subprocess
import sys
import time

import pytest

from world_model.cli import main


def _build(out, episodes, frames, height, width, cameras):
    from dataengine.build import build
    from dataengine.recipe import parse_recipe
    from tests.conftest import tiny_recipe

    src = {"name": "proc", "type": "procedural", "episodes": episodes,
           "params": {"frames": frames, "height": height, "width": width, "cameras": cameras}}
    build(parse_recipe(tiny_recipe(sources=[src])), out, progress=False)
    return out


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _build(tmp_path_factory.mktemp("wmo") / "tiny", 4, 6, 24, 32, ["front", "left"])


def _clip_folders(out):
    return sorted(p.name for p in out.iterdir() if p.is_dir() and (p / "depth.npy").exists())


def test_second_run_with_fewer_samples_leaves_only_its_clips(dataset, tmp_path, capsys):
    out = tmp_path / "rec"
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "3"]) == 0
    (out / "notes.txt").write_text("mine")                 # the user's own files stay
    (out / "mine").mkdir()
    (out / "mine" / "depth.npy").write_bytes(b"not a clip's")
    (out / "mine" / "readme.md").write_text("a folder with other files is not a clip folder")
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "1", "--no-ply"]) == 0
    summary = json.loads((out / "summary.json").read_text())["clips"]
    assert len(summary) == 1
    assert _clip_folders(out) == sorted([*summary, "mine"])
    (key,) = summary
    assert sorted(p.name for p in (out / key).iterdir()) == ["depth.npy"]   # the first run's PLYs are gone
    assert (out / "notes.txt").read_text() == "mine" and (out / "mine" / "readme.md").exists()


@pytest.fixture(scope="module")
def slow_dataset(tmp_path_factory):
    """Clips that take a while each, so that a run can be killed between two of them."""
    return _build(tmp_path_factory.mktemp("wmslow") / "ds", 6, 16, 72, 96, ["front"])


def _summary(out):
    try:
        return json.loads((out / "summary.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):   # not written yet (never half-written: renamed)
        return None


def test_killed_run_leaves_a_true_partial_summary(dataset, slow_dataset, tmp_path):
    out = tmp_path / "rec"
    assert main(["reconstruct", str(slow_dataset), "--out", str(out), "--samples", "1", "--no-ply",
                 "--frames", "0:2"]) == 0
    assert _summary(out)["complete"] is True
    proc = subprocess.Popen([sys.executable, "-m", "world_model.cli", "reconstruct", str(dataset),
                             "--out", str(out), "--no-ply"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while proc.poll() is None and time.time() < deadline:
        got = _summary(out)
        # The earlier run's complete summary goes first; then one clip is done, more to come.
        if got is not None and not got["complete"] and len(got["clips"]) >= 1:
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.002)
    assert proc.wait() == -signal.SIGKILL, "the run finished before it could be killed"
    got = _summary(out)
    assert got["complete"] is False and 1 <= len(got["clips"]) < 8
    for key, clip in got["clips"].items():                  # every listed clip is complete on disk
        import numpy as np
        assert np.load(out / key / "depth.npy").shape[0] == clip["frames"] == len(clip["seconds_per_frame"])
    assert not list(out.glob(".summary.json.*"))
    assert len(set(_clip_folders(out)) - set(got["clips"])) <= 1   # at most the clip being written


def test_a_rejected_run_creates_no_output(tmp_path, capsys):
    """Bad --near/--far, or a first clip that cannot be solved (8x8 frames: too small for DIS flow),
    are refused before --out exists."""
    import numpy as np

    from dataengine.episode import CameraClip, Episode
    from dataengine.episode_writer import write_episodes

    T, H, W = 3, 8, 8
    normal = np.zeros((T, H, W, 3), np.float32)
    normal[..., 2] = -1
    cam = CameraClip("c", np.zeros((T, H, W, 3), np.uint8), np.array([[8.0, 0, 4], [0, 8.0, 4], [0, 0, 1]]),
                     np.tile(np.eye(4), (T, 1, 1)), depth=np.full((T, H, W), 0.5, np.float32), depth_kind="relative",
                     normal=normal)
    data = write_episodes([Episode("e-000000", "e", 0, 10.0, "", "", [cam])], tmp_path / "ds", "t")
    for opts, said in ((["--near", "2", "--far", "1"], "--near"), (["--far", "-1"], "--far"), ([], "DIS")):
        assert main(["reconstruct", str(data), "--out", str(tmp_path / "out"), *opts]) == 2
        assert not (tmp_path / "out").exists()
        assert said in capsys.readouterr().err


def test_frames_and_size_are_chosen(slow_dataset, tmp_path):
    assert main(["reconstruct", str(slow_dataset), "--out", str(tmp_path / "r"), "--samples", "1",
                 "--num-frames", "3", "--resize", "36", "40", "--no-ply"]) == 0
    clip = next(iter(json.loads((tmp_path / "r" / "summary.json").read_text())["clips"].values()))
    assert (clip["frames"], clip["height"], clip["width"]) == (3, 36, 40)
    assert clip["frame_indices"] == [0, 8, 15]      # the loader's rule: rint(linspace(0, T - 1, N))
    assert main(["reconstruct", str(slow_dataset), "--out", str(tmp_path / "x"), "--num-frames", "0"]) == 2


def test_frames_select_per_clip_and_summary_has_per_frame_figures(dataset, tmp_path, capsys):
    out = tmp_path / "f"
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "1", "--no-ply",
                 "--frames", "1:6:2"]) == 0
    assert "frame/s" in capsys.readouterr().err or "s/frame" in capsys.readouterr().err
    got = _summary(out)
    (clip,) = got["clips"].values()
    assert got["complete"] is True and clip["frame_indices"] == [1, 3, 5] and clip["frames"] == 3
    assert len(clip["seconds_per_frame"]) == len(clip["iterations_per_frame"]) == 3
    assert all(i >= 1 for i in clip["iterations_per_frame"])
    assert clip["flow"] == "dis"              # this dataset stores no flow (frame_select's test: stored)
    assert main(["reconstruct", str(dataset), "--out", str(out), "--samples", "1", "--no-ply",
                 "--frames", "2,3"]) == 0
    (clip,) = _summary(out)["clips"].values()
    assert clip["frame_indices"] == [2, 3] and "flow_note" not in clip


@pytest.mark.parametrize("opts", [["--frames", "0:9:0"], ["--frames", "3,1"], ["--frames", "a"],
                                  ["--frames", "0,99"], ["--frames", "0:2", "--num-frames", "2"],
                                  ["--num-frames", "99"]])
def test_bad_frame_selection_is_refused_before_any_output(dataset, tmp_path, capsys, opts):
    assert main(["reconstruct", str(dataset), "--out", str(tmp_path / "x"), *opts]) == 2
    assert not (tmp_path / "x").exists()
    err = capsys.readouterr().err
    assert "--frames" in err or "--num-frames" in err
