"""recipes/real_videos.yaml validates as shipped and builds end to end over real files."""

from pathlib import Path

import yaml

from dataengine import open_dataset
from dataengine.cli import main
from dataengine.recipe import load_recipe
from tests.conftest import write_recipe
from tests.dataengine.sources.mcap_media import write_robot_log
from tests.dataengine.sources.real_media import plane_depth_mm, sliding_frames, write_video_pyav

RECIPE = Path(__file__).resolve().parents[3] / "recipes" / "real_videos.yaml"


def test_real_videos_recipe_builds(tmp_path):
    load_recipe(RECIPE)                                  # validates as shipped
    data = yaml.safe_load(RECIPE.read_text())
    (tmp_path / "videos").mkdir()
    write_video_pyav(tmp_path / "videos" / "a.mp4", sliding_frames(12, height=48, width=64))
    (tmp_path / "videos" / "a.txt").write_text("wipe the table")
    (tmp_path / "logs").mkdir()
    times = [100 + 0.1 * i for i in range(5)] + [110 + 0.1 * i for i in range(5)]
    write_robot_log(tmp_path / "logs" / "run.mcap", sliding_frames(10), plane_depth_mm(10), times)
    videos, logs = data["sources"]
    videos["params"].update(paths=[str(tmp_path / "videos")], num_frames=6, resize_short=32, crop=[32, 32])
    logs["params"].update(paths=[str(tmp_path / "logs")], num_frames=4)
    data["executor"] = {"workers": 0}
    path = write_recipe(tmp_path / "real.yaml", data)
    assert main(["build", str(path), "--out", str(tmp_path / "ds"), "--quiet"]) == 0
    items = {it["key"]: it for it in open_dataset(tmp_path / "ds")}
    assert sorted(items) == ["logs-000000_main", "logs-000001_main", "videos-000000_main"]
    assert items["videos-000000_main"]["rgb"].shape == (6, 3, 32, 32)
    assert items["videos-000000_main"]["instruction"] == "wipe the table"
    assert items["logs-000001_main"]["normal"].shape == (4, 3, 32, 48)
