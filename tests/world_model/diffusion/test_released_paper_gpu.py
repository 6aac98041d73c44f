"""benchmarks/paper_gpu.py, the prepared GPU measurement, runs end to end with --tiny on the CPU."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def test_paper_gpu_benchmark_runs_tiny(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("paper_gpu_benchmark", ROOT / "benchmarks" / "paper_gpu.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "paper_gpu.json"
    assert bench.main(["--tiny", "--device", "cpu", "--train-steps", "1", "--steps", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["latents"] == [3, 8, 10] and result["parameters"] > 0
    assert result["train_step"]["seconds_median"] > 0 and result["train_step"]["params"] == "bf16"
    assert result["sampling"]["seconds_per_clip"] > 0 and result["sampling"]["finite"]
    assert "| train_step |" in capsys.readouterr().out
