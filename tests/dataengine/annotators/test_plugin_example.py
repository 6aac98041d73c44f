"""The complete plug-in of docs/estimators.md, taken from the page itself, installed the way a
third-party package is (a dist-info with an entry point), and used by a recipe build."""

import re
from pathlib import Path

import numpy as np
import torch

from dataengine import open_dataset, plugins
from dataengine.build import build
from dataengine.recipe import parse_recipe
from tests.conftest import tiny_recipe
from tests.dataengine.sources.real_media import sliding_frames, write_frame_folder

DOC = Path(__file__).resolve().parents[3] / "docs" / "estimators.md"


def install_example(site: Path) -> None:
    code = re.search(r"<!-- example: my_estimators.py.*?```python\n(.*?)```", DOC.read_text(), re.S)
    (site / "my_estimators.py").write_text(code.group(1))
    dist = site / "my_estimators-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-estimators\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[dataengine.depth_estimators]\ntorchscript_depth = my_estimators:TorchScriptDepth\n")


class TinyDisparity(torch.nn.Module):
    def forward(self, x):
        return x.mean(dim=1, keepdim=True) * 2 + 1


def test_documented_plugin_runs_in_a_build(tmp_path, monkeypatch):
    site = tmp_path / "site"
    site.mkdir()
    install_example(site)
    monkeypatch.syspath_prepend(str(site))
    assert plugins.available("depth_estimator")["torchscript_depth"] == "my_estimators:TorchScriptDepth"
    torch.jit.script(TinyDisparity()).save(str(tmp_path / "my_depth.pt"))
    write_frame_folder(tmp_path / "frames" / "ep0", sliding_frames(3))
    recipe = tiny_recipe(
        sources=[{"name": "f", "type": "frame_folder", "params": {"paths": [str(tmp_path / "frames")]}}],
        annotators=[{"type": "depth", "params": {
            "estimator": "torchscript_depth", "cache_dir": str(tmp_path / "cache"),
            "params": {"weights": str(tmp_path / "my_depth.pt")}}}],
        splits={"train": 1.0})
    build(parse_recipe(recipe), tmp_path / "ds", progress=False)
    item = next(iter(open_dataset(tmp_path / "ds")))
    assert item["depth_kind"] == "disparity" and item["depth"].shape == (3, 1, 32, 48)
    grey = sliding_frames(3).mean(-1)
    corr = np.corrcoef(item["depth"][:, 0].numpy().ravel(), grey.ravel())[0, 1]
    assert corr > 0.99                      # the model's disparity, aligned and normalised
    assert list((tmp_path / "cache").rglob("*.npz"))
