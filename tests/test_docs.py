"""Every link and file path the documentation gives resolves: Markdown links in README.md and docs/,
and repository paths named in backticks there and in module docstrings / comments. And the three kinds
of page keep to their jobs (docs/<topic>.md reference only, docs/results/<benchmark>.md one current
table with its command, commit, machine and date, docs/design/<decision>.md), the README under its
stated length and linking every results page, no link leaving the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = sorted((ROOT / "docs").glob("*.md"))
RESULTS = sorted((ROOT / "docs" / "results").glob("*.md"))
DESIGN = sorted((ROOT / "docs" / "design").glob("*.md"))
DOCS = [ROOT / "README.md", *REFERENCE, *RESULTS, *DESIGN]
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


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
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
    start = text.index("## Layout")
    end = text.find("\n## ", start + 1)
    table = text[start:end if end != -1 else len(text)]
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


# --- the three kinds of page -------------------------------------------------------------------

README_MAX_LINES = 150  # the README's stated length limit: what it is, commands, status, links
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
RUN_LOG_HEADING = re.compile(r"^#+ .*\b(measured|the run before|current run)\b", re.IGNORECASE | re.MULTILINE)
WORK_FOLDER = re.compile(r"/tmp/[\w.-]*\d[\w.-]*/")     # a past run's work folder, e.g. /tmp/s16/bench/
FIELDS = ("Command", "Commit", "Machine", "Date")
FIELD_LINE = re.compile(r"^- (%s): (.+)$" % "|".join(FIELDS), re.MULTILINE)


def _run_log_marks(text: str) -> list[str]:
    return [*DATE.findall(text), *RUN_LOG_HEADING.findall(text), *WORK_FOLDER.findall(text)]


@pytest.mark.parametrize("doc", REFERENCE, ids=lambda p: p.name)
def test_reference_pages_carry_no_run_logs(doc):
    marks = _run_log_marks(doc.read_text())
    assert not marks, (f"{doc.relative_to(ROOT)} is a reference page but carries run-log marks {marks}: "
                       "tables go to docs/results/, reasons to docs/design/")


def test_run_log_marks_are_seen():
    # The check above must be able to fail: each kind of mark is found in a line made to carry it.
    for line in ("Measured 2026-12-16 on the machine", "### The run before: 10 seeds",
                 "## Measured here", "`--work /tmp/s16/bench`"):
        assert _run_log_marks(line), line


def _fields(page: Path) -> dict[str, str]:
    return {name: value.strip() for name, value in FIELD_LINE.findall(page.read_text())}


def test_there_are_results_pages():
    assert len(RESULTS) >= 10, [p.name for p in RESULTS]


@pytest.mark.parametrize("page", RESULTS, ids=lambda p: p.name)
def test_results_page_names_command_commit_machine_date(page):
    name, fields = page.relative_to(ROOT) if page.is_relative_to(ROOT) else page, _fields(page)
    missing = [f for f in FIELDS if f not in fields]
    assert not missing, f"{name} lacks the lines " + ", ".join(f"'- {f}: ...'" for f in missing)
    assert re.search(r"`[^`]*(python|world-model|dataengine)[^`]*`", fields["Command"]), \
        f"{name}: Command names no command in backticks: {fields['Command']}"
    commit = re.match(r"`?([0-9a-f]{7,40})\b", fields["Commit"])
    assert commit, f"{name}: Commit is not a commit hash: {fields['Commit']}"
    assert re.fullmatch(r"20\d\d-[01]\d-[0-3]\d", fields["Date"]), f"{name}: Date is not YYYY-MM-DD: {fields['Date']}"
    assert "|---" in page.read_text(), f"{name} has no table"
    if (ROOT / ".git").exists():
        found = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{commit[1]}^{{commit}}"],
                               capture_output=True)
        assert found.returncode == 0, f"{name}: commit {commit[1]} is not in this repository"


def test_readme_stays_short_and_links_every_results_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= README_MAX_LINES, \
        f"README.md has {len(text.splitlines())} lines, more than its limit of {README_MAX_LINES}"
    linked = {(ROOT / link.split("#", 1)[0]).resolve() for link in LINK.findall(text)}
    unlinked = [p.name for p in RESULTS if p.resolve() not in linked]
    assert not unlinked, f"README.md links no line to these results pages: {unlinked}"


def test_readme_keeps_the_two_commands():
    # .ci/run executes the line after "# 2." in the README's first bash block.
    text = (ROOT / "README.md").read_text()
    block = text[text.index("```bash"):]
    lines = block.splitlines()
    two = lines.index(next(line for line in lines if line.startswith("# 2.")))
    assert lines[two - 3].startswith("# 1.") and "pytest" in lines[two + 1] and "pip install" in lines[two + 1]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_link_leaves_the_repository(doc):
    outside = []
    for link in LINK.findall(doc.read_text()):
        if "://" in link or link.startswith(("#", "mailto:")):
            continue
        target = (doc.parent / link.split("#", 1)[0]).resolve()
        if ROOT.resolve() not in (target, *target.parents):
            outside.append(link)
    assert not outside, f"{doc.relative_to(ROOT)} links outside the repository: {outside}"
    # Nor names a folder beside the clone (the shared notes of one machine) in plain text.
    assert "../shared" not in doc.read_text(), f"{doc.relative_to(ROOT)} names ../shared, outside the repository"


def test_every_design_page_is_linked():
    linked = {target for doc in DOCS for target, _ in _targets(doc)}
    orphans = [p.name for p in DESIGN if p.resolve() not in linked]
    assert not orphans, f"no page links these docs/design pages: {orphans}"
