"""The install a user runs: the interpreter is one `requires-python` allows, every installed
dependency is inside pyproject's ranges and constraints.txt pins a version inside them too."""

from __future__ import annotations

import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _requirements() -> list[Requirement]:
    reqs = [Requirement(r) for r in PROJECT["dependencies"]]
    for extra, items in PROJECT["optional-dependencies"].items():
        reqs += [Requirement(r) for r in items if not r.startswith(PROJECT["name"])]
    return reqs


def _constraints() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not an exact pin (name==version)"
            pins[_norm(name)] = Version(version)
    return pins


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_interpreter_is_supported():
    spec = SpecifierSet(PROJECT["requires-python"])
    assert Version(".".join(map(str, sys.version_info[:3]))) in spec


def test_lowest_supported_python_is_the_tested_one():
    # The README says which Python is tested; CI's venv must be the lowest requires-python allows.
    lowest = re.fullmatch(r">=(\d+)\.(\d+)", PROJECT["requires-python"])
    assert lowest, "requires-python must be a plain lower bound '>=X.Y'"
    assert sys.version_info[:2] == (int(lowest[1]), int(lowest[2]))


def test_constraints_pin_every_requirement_inside_its_range():
    pins = _constraints()
    for req in _requirements():
        name = _norm(req.name)
        assert name in pins, f"constraints.txt does not pin {req.name}"
        assert req.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {req.name}=={pins[name]}, outside pyproject's {req.specifier}"


@pytest.mark.parametrize("req", _requirements(), ids=lambda r: r.name)
def test_installed_versions_are_inside_pyproject_ranges(req):
    try:
        installed = Version(metadata.version(req.name))
    except metadata.PackageNotFoundError:
        pytest.fail(f"{req.name} is not installed: install with the README's command")
    assert req.specifier.contains(installed, prereleases=True), \
        f"{req.name} {installed} is outside pyproject's {req.specifier}"


def test_both_packages_import():
    import dataengine
    import world_model

    assert dataengine.__name__ and world_model.__name__
