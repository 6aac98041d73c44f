"""dataengine.api, the public surface (docs/api.md): every name resolves to its home module's own
object, names load only what they need, and the reference page lists each one."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import dataengine.api as api

ROOT = Path(__file__).resolve().parents[2]


def test_every_public_name_is_its_home_modules_object():
    names = [name for modules in api.SURFACE.values() for names in modules.values() for name in names]
    assert sorted(names) == api.__all__, "a name is on the surface twice"
    for modules in api.SURFACE.values():
        for module, names in modules.items():
            home = importlib.import_module(module)
            for name in names:
                expected = home if name == module.rpartition(".")[2] else getattr(home, name)
                assert getattr(api, name) is expected, f"{name} from {module}"


def test_a_name_loads_only_its_own_module():
    # world_model's CLI imports InputError first thing: it must not cost torch, pybullet or gymnasium
    code = ("import sys\nfrom dataengine.api import InputError, atomic_write_bytes\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'pybullet', 'gymnasium', 'cv2'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


def test_an_unknown_name_is_an_attribute_error_naming_the_reference():
    with pytest.raises(AttributeError, match=r"read_header.*docs/api\.md"):
        api.read_header
    with pytest.raises(ImportError):
        exec("from dataengine.api import ShardWriter", {})


def test_the_reference_page_lists_every_public_name():
    text = (ROOT / "docs" / "api.md").read_text()
    listed = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", text))
    missing = sorted(set(api.__all__) - listed)
    assert not missing, f"docs/api.md does not name: {missing}"
    headings = {h.lower() for h in re.findall(r"^## (.+)$", text, re.MULTILINE)}
    assert set(api.SURFACE) <= headings, sorted(set(api.SURFACE) - headings)
