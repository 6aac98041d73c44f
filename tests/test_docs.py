"""Every link and file path the documentation gives resolves: Markdown links in README.md and docs/,
and repository paths named in backticks there and in module docstrings / comments."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")
# a repository path in backticks: starts at a top-level folder of this repo, ends in a file suffix
TOP = ("dataengine", "world_model", "docs", "recipes", "benchmarks", "tests", ".ci")
PATH = re.compile(r"`((?:%s)/[\w./-]+\.(?:py|md|yaml|json|txt))`" % "|".join(re.escape(t) for t in TOP))
SOURCES = sorted(p for t in ("dataengine", "world_model", "benchmarks") for p in (ROOT / t).rglob("*.py"))


def _targets(doc: Path):
    text = doc.read_text()
    for link in LINK.findall(text):
        if "://" in link or link.startswith(("#", "mailto:")):
            continue
        yield (doc.parent / link.split("#", 1)[0]).resolve(), link
    for path in PATH.findall(text):
        yield ROOT / path, path


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_doc_links_resolve(doc):
    missing = [link for target, link in _targets(doc) if not target.exists()]
    assert not missing, f"{doc.relative_to(ROOT)} points at missing files: {missing}"


def test_source_comments_name_existing_files():
    # Plain mentions in code, e.g. "see benchmarks/README.md" or "docs/format.md".
    mention = re.compile(r"(?<![\w./])((?:%s)/[\w./-]+\.(?:md|yaml|json|txt))\b" % "|".join(TOP[:5]))
    missing = sorted({f"{p.relative_to(ROOT)}: {m}" for p in SOURCES for m in mention.findall(p.read_text())
                      if not (ROOT / m).exists()})
    assert not missing, missing


def _layout_entries() -> set[str]:
    """Paths the README's layout table names: `dataengine/x.py`, then `y.py` / `z/` in the same
    cell relative to the first entry's folder."""
    text = (ROOT / "README.md").read_text()
    table = text[text.index("## Layout"):text.index("## Benchmarks")]
    names = set()
    for row in table.splitlines():
        if not row.startswith("| `"):
            continue
        cell = row.split("|")[1]
        base = None
        for item in re.findall(r"`([^`]+)`", cell):
            if base is None or "/" in item.rstrip("/"):
                base = item.rstrip("/").split("/")[0]
                names.add(item.rstrip("/"))
            else:
                names.add(f"{base}/{item.rstrip('/')}")
    return names


def test_readme_layout_matches_the_tree():
    named = _layout_entries()
    missing = sorted(n for n in named if not (ROOT / n).exists())
    assert not missing, f"the README layout names paths that do not exist: {missing}"
    tree = {f"{pkg}/{p.name}" for pkg in ("dataengine", "world_model") for p in (ROOT / pkg).iterdir()
            if p.name != "__init__.py" and not p.name.startswith((".", "__")) and
            (p.suffix == ".py" or p.is_dir())}
    unnamed = sorted(tree - named)
    assert not unnamed, f"the README layout does not name: {unnamed}"
