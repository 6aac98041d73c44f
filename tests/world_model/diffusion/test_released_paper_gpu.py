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


def test_cpu_bf16_steps_stay_finite_with_one_thread(tmp_path):
    # oneDNN's bf16 Conv3d weight gradient is NaN in most one-thread CPU runs without the workaround
    # (world_model/diffusion/cpu_bf16.py; 4 of 5 measured): three runs in a process started with
    # OMP_NUM_THREADS=1 (set later, in-process, the kernel does not misbehave) all finite
    import os
    import subprocess
    import sys

    code = (f"import importlib.util, json\n"
            f"spec = importlib.util.spec_from_file_location('pg', {str(ROOT / 'benchmarks' / 'paper_gpu.py')!r})\n"
            "pg = importlib.util.module_from_spec(spec); spec.loader.exec_module(pg)\n"
            "for k in range(3):\n"
            f"    assert pg.main(['--tiny', '--device', 'cpu', '--train-steps', '1', '--steps', '2', '--json', "
            f"{str(tmp_path / 'run.json')!r}]) == 0\n"
            f"    assert json.load(open({str(tmp_path / 'run.json')!r}))['sampling']['finite'], k\n")
    done = subprocess.run([sys.executable, "-c", code], env={**os.environ, "OMP_NUM_THREADS": "1"},
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
