"""The same (index, seed) gives byte-identical episodes in separate processes (fresh interpreters
with different hash seeds, run side by side) and in this one."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("pybullet")

from dataengine.sources.pybullet import PyBulletSource  # noqa: E402

PARAMS = dict(tasks=["stack_blocks", "open_drawer"], cameras=["front", "wrist"], height=32, width=32,
              max_frames=10)
INDEX, SEED = 1, 123

SCRIPT = textwrap.dedent("""
    import sys
    import numpy as np
    from dataengine.sources.pybullet import PyBulletSource
    src = PyBulletSource(PyBulletSource.Params(**{params!r}), "det")
    ep = src.episode({index}, {seed})
    arrays = {{"state": ep.state, "action": ep.action, "ee_pose": ep.ee_pose,
               "keyframes": np.asarray(ep.keyframes)}}
    for cam in ep.cameras:
        for m in ("rgb", "depth", "normal", "segmentation", "valid", "T_world_cam"):
            arrays[f"{{cam.name}}/{{m}}"] = getattr(cam, m)
    np.savez(sys.argv[1], instruction=np.asarray(ep.instruction), **arrays)
""")


def _arrays(ep) -> dict:
    out = {"state": ep.state, "action": ep.action, "ee_pose": ep.ee_pose,
           "keyframes": np.asarray(ep.keyframes), "instruction": np.asarray(ep.instruction)}
    for cam in ep.cameras:
        for m in ("rgb", "depth", "normal", "segmentation", "valid", "T_world_cam"):
            out[f"{cam.name}/{m}"] = getattr(cam, m)
    return out


def test_same_episode_byte_identical_across_processes(tmp_path):
    code = SCRIPT.format(params=PARAMS, index=INDEX, seed=SEED)
    procs, paths = [], []
    for k, hash_seed in enumerate(("1", "2")):
        path = tmp_path / f"ep{k}.npz"
        env = {**os.environ, "PYTHONHASHSEED": hash_seed}
        procs.append(subprocess.Popen([sys.executable, "-c", code, str(path)], env=env,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE))
        paths.append(path)
    for proc in procs:
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err.decode()[-2000:]
    a, b = (dict(np.load(p)) for p in paths)
    here = _arrays(PyBulletSource(PyBulletSource.Params(**PARAMS), "det").episode(INDEX, SEED))
    assert set(a) == set(b) == set(here)
    for key in a:
        for other in (b, here):
            assert a[key].dtype == other[key].dtype and a[key].shape == other[key].shape, key
            assert a[key].tobytes() == other[key].tobytes(), key
    assert a["front/valid"].mean() > 0.5 and a["state"].shape[0] >= 2
