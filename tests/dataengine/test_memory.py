"""dataengine.memory: malloc tuning applied once per process, switchable off by environment."""

import os
import platform
import subprocess
import sys

import pytest

CODE = "from dataengine.memory import retain_freed_memory as r; print(r(), r())"


def _run(env_value):
    env = dict(os.environ)
    env.pop("DATAENGINE_MALLOC_TUNING", None)
    if env_value is not None:
        env["DATAENGINE_MALLOC_TUNING"] = env_value
    out = subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout.split()


@pytest.mark.skipif(platform.system() != "Linux" or not platform.libc_ver()[0] == "glibc",
                    reason="mallopt is glibc's")
def test_tuning_applies_once_on_glibc():
    assert _run(None) == ["True", "True"]


def test_tuning_can_be_switched_off():
    assert _run("0") == ["False", "False"]
