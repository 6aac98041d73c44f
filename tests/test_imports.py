"""The import graph: no cycle between files or between folders (lazy imports inside functions
count too: a cycle postponed to call time is still a cycle), and `dataengine` never imports
`world_model`. Imports by name count as well: the `world-model` CLI's verb table names the
modules it loads with `importlib` (NAME_TABLES). And `world_model` imports dataengine only
through its public surface (dataengine.api, docs/api.md). Read from the source with `ast`, so
nothing is executed."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dataengine", "world_model")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def _resolve(node: ast.ImportFrom, here: str, is_pkg: bool) -> str:
    if not node.level:
        return node.module or ""
    base = here.split(".")
    base = base if is_pkg else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


# Modules that import by name (importlib), each with the module-level table holding the names:
# those names are imports too. dataengine.plugins imports what pyproject's entry points and
# DATAENGINE_PLUGINS name at run time (plug-ins, third-party by design): not read here.
NAME_TABLES = {"world_model.cli": "VERBS", "dataengine.api": "SURFACE"}
NAMES_FROM_ENTRY_POINTS = {"dataengine.plugins"}


def _calls_import_module(tree: ast.AST) -> bool:
    return any(isinstance(n, ast.Call) and isinstance(n.func, (ast.Attribute, ast.Name))
               and getattr(n.func, "attr", getattr(n.func, "id", None)) == "import_module"
               for n in ast.walk(tree))


def _table_modules(tree: ast.Module, table: str, mods: dict[str, Path]) -> list[str]:
    """Project modules named by string constants in the module-level assignment `table = ...`."""
    values = [node.value for node in tree.body if isinstance(node, (ast.Assign, ast.AnnAssign))
              and table in {t.id for t in getattr(node, "targets", [getattr(node, "target", None)])
                            if isinstance(t, ast.Name)}]
    assert values, f"no table {table} at the top level"
    return [n.value for v in values for n in ast.walk(v)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value in mods]


def _imported(node: ast.AST, name: str, is_pkg: bool, mods: dict[str, Path]) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if isinstance(node, ast.ImportFrom):
        base = _resolve(node, name, is_pkg)
        return [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
    return []


def import_graph() -> dict[str, set[str]]:
    """module -> project modules it imports (a `from pkg import name` naming a submodule counts
    as importing that submodule; importing `a.b.c` also imports the packages `a.b` and `a`; a
    module importing by name imports the project modules its NAME_TABLES table names)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(), str(path))
        targets = [t for node in ast.walk(tree) for t in _imported(node, name, is_pkg, mods)]
        if name in NAME_TABLES:
            targets += _table_modules(tree, NAME_TABLES[name], mods)
        for t in targets:
            while t and t not in mods:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):   # a package's own parents: not a cycle
                graph[name].add(t)
    return graph


def _folder(module: str) -> str:
    """The folder a module lives in (its package), e.g. dataengine.sources.pybullet.robot ->
    dataengine.sources.pybullet; a package's __init__ belongs to the package itself."""
    path = _modules()[module]
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_cycle_between_files():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_cycle_between_folders():
    # Folder A -> folder B when a module in A imports one in B. A folder's own sub-folders are
    # its rooms (a package may import its parts and they its shared files), so parent-child
    # edges are left out; any other loop between folders is a cycle.
    graph: dict[str, set[str]] = {}
    for a, targets in import_graph().items():
        fa = _folder(a)
        for b in targets:
            fb = _folder(b)
            if fa != fb and not fa.startswith(fb + ".") and not fb.startswith(fa + "."):
                graph.setdefault(fa, set()).add(fb)
    cycle = find_cycle(graph)
    assert cycle is None, "folder cycle: " + " -> ".join(cycle)


def test_dataengine_never_imports_world_model():
    bad = sorted(f"{a} -> {b}" for a, bs in import_graph().items() if a.startswith("dataengine")
                 for b in bs if b.startswith("world_model"))
    assert not bad, bad


def test_graph_sees_the_verbs_the_cli_imports_by_name():
    # world_model/cli.py loads its verbs with importlib: without these edges a verb calling
    # back into the CLI would be a cycle the test cannot see.
    from world_model.cli import VERBS

    edges = import_graph()["world_model.cli"]
    assert {module for module, _ in VERBS.values()} <= edges, edges


def test_every_import_by_name_is_declared():
    # A new importlib caller must say where its names come from, or its edges go unseen.
    callers = {name for name, path in _modules().items() if _calls_import_module(ast.parse(path.read_text()))}
    assert callers == set(NAME_TABLES) | NAMES_FROM_ENTRY_POINTS, callers


def test_benchmarks_import_the_installed_packages():
    # A script's own folder is first on sys.path: a benchmark named like a package would shadow it
    # for every benchmark (why they once edited sys.path); none edits sys.path or PYTHONPATH.
    scripts = sorted((ROOT / "benchmarks").glob("*.py"))
    assert not {p.stem for p in scripts} & set(PACKAGES)
    edits = [p.name for p in scripts for n in ast.walk(ast.parse(p.read_text()))
             if isinstance(n, ast.Attribute) and n.attr == "path" and getattr(n.value, "id", None) == "sys"
             or isinstance(n, ast.Constant) and n.value == "PYTHONPATH"]
    assert not edits, edits


def test_cycle_finder_finds_a_hand_made_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


# --- world_model builds on dataengine's public surface only -----------------------------------
# dataengine.api (docs/api.md) and the package's own `__all__` (`open_dataset`): anything else in
# dataengine may move without world_model noticing it.

def _public_names() -> dict[str, set[str]]:
    import dataengine
    import dataengine.api

    return {"dataengine": set(dataengine.__all__) | {"api"}, "dataengine.api": set(dataengine.api.__all__)}


def outside_the_surface(source: str, where: str, public: dict[str, set[str]]) -> list[str]:
    """`where:line: what` for each import of a dataengine module or name outside `public`
    (module -> names). `import dataengine.x` counts as well as `from dataengine.x import y`; a
    bare `import dataengine` too (what it reaches through attributes cannot be read here)."""
    found = []
    for node in ast.walk(ast.parse(source, where)):
        if isinstance(node, ast.Import):
            found += [f"{where}:{node.lineno}: import {a.name}" for a in node.names
                      if a.name.split(".")[0] == "dataengine" and a.name != "dataengine.api"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "dataengine":
            allowed = public.get(node.module, set())
            found += [f"{where}:{node.lineno}: from {node.module} import {a.name}" for a in node.names
                      if a.name not in allowed]
    return found


def test_world_model_imports_only_the_public_dataengine_surface():
    public = _public_names()
    bad = [line for path in sorted((ROOT / "world_model").rglob("*.py"))
           for line in outside_the_surface(path.read_text(), str(path.relative_to(ROOT)), public)]
    assert not bad, "world_model imports dataengine outside dataengine.api (docs/api.md):\n" + "\n".join(bad)


def test_surface_check_sees_every_form_of_import():
    public = {"dataengine": {"open_dataset", "api"}, "dataengine.api": {"InputError", "geometry"}}
    inside = ("from dataengine.api import InputError, geometry as G\nimport dataengine.api\n"
              "from dataengine import open_dataset, api\n\ndef f():\n    from dataengine.api import InputError\n")
    assert outside_the_surface(inside, "ok.py", public) == []
    outside = {"import dataengine.loader": "import dataengine.loader",
               "import dataengine": "import dataengine",
               "import numpy, dataengine.shards as S": "import dataengine.shards",
               "from dataengine.shards import atomic_write_bytes": "from dataengine.shards import atomic_write_bytes",
               "from dataengine import geometry": "from dataengine import geometry",
               "from dataengine.api import read_header": "from dataengine.api import read_header",
               "def f():\n    from dataengine.errors import InputError": "from dataengine.errors import InputError"}
    for source, what in outside.items():
        line = source.count("\n") + 1
        assert outside_the_surface(source, "bad.py", public) == [f"bad.py:{line}: {what}"], source
