"""YAML for recipes and command-line values: PyYAML's safe loader plus the checks a config needs.

`yaml.safe_load` is safe against code execution, not against size: anchors and aliases share one
node, so ten lines of `&a [*b, *b, ...]` stand for 10^9 values, and anything that walks the result
(validation, an error message's repr, the recipe hash) expands them. Recipes are small, so rather
than forbid aliases (handy for sharing `params` between sources) we allow them within a budget on
the *expanded* size, computed on the composed node graph before a single Python object is built:

- at most `MAX_RECIPE_NODES` values after expanding aliases, nested at most `MAX_RECIPE_DEPTH`
  deep; a recursive alias (`&a [*a]`) is rejected;
- a key repeated in one mapping is rejected naming the key and both lines (PyYAML keeps the last
  one silently, so `episodes: 10` ... `episodes: 100000` would otherwise win unseen);
- `.nan`, `.inf` (and overflowing literals like `1e999`) are rejected naming the key path;
- integer literals too long to parse and nesting beyond the interpreter's stack are named errors.

Every problem raises the caller's error class with `WHERE: line N: KEY.PATH: what was wrong`.
"""

from __future__ import annotations

import math

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from .errors import InputError
from .limits import MAX_RECIPE_DEPTH, MAX_RECIPE_NODES, clip, short_repr

MERGE_TAG = "tag:yaml.org,2002:merge"
FLOAT_TAG = "tag:yaml.org,2002:float"


class _Problem(Exception):
    def __init__(self, node: Node, loc: tuple, message: str):
        super().__init__(f"line {node.start_mark.line + 1}: {format_loc(loc)}: {message}")


def format_loc(loc) -> str:
    """('sources', 0, 'params') -> 'sources[0].params'; long keys are cut (they are input too)."""
    out = ""
    for part in loc:
        part = part if isinstance(part, int) else clip(str(part), 60)
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "<top level>"


def load(text: str | bytes, where: str, error: type[InputError] = InputError):
    """Parse one YAML document with the checks above; raises `error` naming `where`."""
    try:
        return _load(text)
    except _Problem as exc:
        raise error(f"{where}: {exc}") from None
    except yaml.YAMLError as exc:
        raise error(f"{where}: not valid YAML: {clip(str(exc))}") from None
    except RecursionError:
        raise error(f"{where}: not valid YAML: nested too deeply "
                    f"(at most {MAX_RECIPE_DEPTH} levels)") from None
    except ValueError as exc:   # e.g. an integer literal longer than int() accepts
        raise error(f"{where}: not valid YAML: {clip(str(exc))}") from None


def _load(text: str | bytes):
    loader = yaml.SafeLoader(text)   # decodes bytes here already: inside load()'s try
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _Walk(loader).size(node, ())
        return loader.construct_document(node)
    finally:
        loader.dispose()


class _Walk:
    """Expanded size and height of each node, memoised per node so that an alias costs one lookup
    (the walk is linear in the file, whatever the expansion)."""

    def __init__(self, loader: yaml.SafeLoader):
        self.loader = loader
        self.done: dict[int, tuple[int, int]] = {}   # id(node) -> (expanded values, height)
        self.active: set[int] = set()                # nodes being walked: an alias back is a cycle

    def size(self, node: Node, loc: tuple) -> tuple[int, int]:
        key = id(node)
        if len(loc) > MAX_RECIPE_DEPTH:     # before recursing further, not after
            raise _Problem(node, loc, f"nested more than {MAX_RECIPE_DEPTH} levels deep")
        if key in self.active:
            raise _Problem(node, loc, "a recursive alias (an anchor used inside itself)")
        if key not in self.done:
            self.active.add(key)
            self.done[key] = self._measure(node, loc)
            self.active.discard(key)
        size, height = self.done[key]
        if len(loc) + height > MAX_RECIPE_DEPTH:
            raise _Problem(node, loc, f"nested more than {MAX_RECIPE_DEPTH} levels deep")
        return size, height

    def _measure(self, node: Node, loc: tuple) -> tuple[int, int]:
        if isinstance(node, ScalarNode):
            self._check_scalar(node, loc)
            return 1, 0
        children = (list(enumerate(node.value)) if isinstance(node, SequenceNode)
                    else self._mapping_children(node, loc))
        size, height = 1, 0
        for part, child in children:
            s, h = self.size(child, loc + (part,))
            size, height = size + s, max(height, h + 1)
            if size > MAX_RECIPE_NODES:
                raise _Problem(node, loc, f"expands to more than {MAX_RECIPE_NODES} values "
                                          f"(YAML aliases are expanded; is this an alias bomb?)")
        return size, height

    def _mapping_children(self, node: MappingNode, loc: tuple) -> list[tuple]:
        seen: dict = {}
        children = []
        for key_node, value_node in node.value:
            label = self._key(key_node, loc)
            if key_node.tag != MERGE_TAG and _hashable(label):
                if label in seen:
                    raise _Problem(key_node, loc + (label,), f"duplicate key {short_repr(label)} "
                                   f"(first given at line {seen[label]}); give each key once")
                seen[label] = key_node.start_mark.line + 1
            children += [(label, key_node), (label, value_node)]
        return children

    def _key(self, key_node: Node, loc: tuple):
        # Scalar keys are constructed so that `1` and `0x1`, or `a` and `"a"`, compare as PyYAML
        # will store them; other keys are labelled by kind (PyYAML rejects them as unhashable).
        if isinstance(key_node, ScalarNode) and key_node.tag != MERGE_TAG:
            self._check_scalar(key_node, loc)
            return self.loader.construct_object(key_node)
        return "<<" if key_node.tag == MERGE_TAG else f"<{type(key_node).__name__}>"

    def _check_scalar(self, node: ScalarNode, loc: tuple) -> None:
        if node.tag == FLOAT_TAG and not math.isfinite(self.loader.construct_object(node)):
            raise _Problem(node, loc, f"{short_repr(node.value)} is not a finite number "
                                      f"(nan and inf are not accepted in recipes)")


def _hashable(value) -> bool:
    try:
        hash(value)
    except TypeError:
        return False
    return True
