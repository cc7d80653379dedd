"""A safe YAML loader that remembers where each mapping, list and key came from.

Launch file errors must name the line they are about, so mappings load as `MarkedMap` and lists as
`MarkedList`, both carrying 1-based line numbers for themselves, their keys and their items.
Only the safe tags are constructed: a launch file is data, and nothing in it can build a Python object.
Duplicate keys, which plain YAML loaders resolve silently (last one wins), are errors.
Nesting is bounded (`MAX_DEPTH` levels of mappings and lists, also through aliases, which cannot refer
to themselves): deeper files are refused with their line instead of overflowing Python's stack. So is
what aliases expand to (`MAX_ALIAS_EXPANSION` nodes beyond the file's own): whatever reads the result
walks it as a tree, and 8 levels of 10 aliases would be 10**8 nodes from a file of 2 KB.

Scanning and parsing are libyaml's (PyYAML's C parser) where it is installed, which keeps a file of a few
MB under a second; composing (where the depth is checked) and constructing stay in Python. Any error
of the YAML layers, of any kind, becomes one LaunchError with the file and, where known, the line.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from physpose.launch.errors import LaunchError

__all__ = ["MAX_ALIAS_EXPANSION", "MAX_DEPTH", "MarkedList", "MarkedMap", "load_yaml_file", "load_yaml_text"]

MAX_DEPTH = 64  # levels of mappings and lists in one file
MAX_ALIAS_EXPANSION = 20_000  # nodes that aliases add to a document, read as a tree

_Parser: Any
try:
    from yaml.cyaml import CParser as _CParser  # type: ignore[attr-defined]

    _Parser = _CParser
except ImportError:  # PyYAML built without libyaml: the pure-Python scanner and parser
    from yaml.parser import Parser as _PyParser
    from yaml.reader import Reader
    from yaml.scanner import Scanner

    class _PurePythonParser(Reader, Scanner, _PyParser):
        def __init__(self, stream: str) -> None:
            Reader.__init__(self, stream)
            Scanner.__init__(self)
            _PyParser.__init__(self)

    _Parser = _PurePythonParser


class MarkedMap(dict[str, Any]):
    """A YAML mapping with the line of the mapping, of each key and of each value."""

    def __init__(self, line: int) -> None:
        super().__init__()
        self.line = line
        self.key_lines: dict[str, int] = {}
        self.value_lines: dict[str, int] = {}


class MarkedList(list[Any]):
    """A YAML sequence with the line of the sequence and of each item."""

    def __init__(self, line: int) -> None:
        super().__init__()
        self.line = line
        self.item_lines: list[int] = []


class _MarkingLoader(_Parser, Composer, SafeConstructor, Resolver):  # type: ignore[misc]
    """A safe loader (the parser, then PyYAML's own composer, safe constructor and resolver) whose
    mappings and sequences remember their lines."""

    get_single_node = Composer.get_single_node
    compose_document = Composer.compose_document

    def __init__(self, stream: str, filename: str) -> None:
        _Parser.__init__(self, stream)
        Composer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)
        self.filename = filename
        self.depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        """PyYAML composes recursively: the depth is bounded here, before Python's stack is."""
        if self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):  # libyaml: exact classes
            if self.depth >= MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1  # type: ignore[no-untyped-call, union-attr]
                raise LaunchError(_too_deep(), file=self.filename, line=line)
            self.depth += 1
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1
        return super().compose_node(parent, index)


def _too_deep() -> str:
    return f"mappings and lists nested more than {MAX_DEPTH} levels deep (the limit)"


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_depth(root: yaml.Node, filename: str) -> None:
    """Nesting through aliases, computed without recursion: an alias can repeat a deep part in another."""
    height: dict[int, int] = {}  # id(node) -> levels of collections from it down
    size: dict[int, int] = {}  # id(node) -> nodes from it down, read as a tree (aliases expanded)
    on_path: set[int] = set()  # the collections being walked: an alias to one of them is a cycle
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, walked = stack.pop()
        key = id(node)
        children = _children(node)
        if walked:
            on_path.discard(key)
            inner = max((height[id(child)] for child in children), default=0)
            height[key] = 1 + inner if isinstance(node, yaml.CollectionNode) else 0
            size[key] = 1 + sum(size[id(child)] for child in children)
            continue
        if key in height:
            continue
        on_path.add(key)
        stack.append((node, True))
        for child in children:
            if id(child) in on_path:
                raise LaunchError(
                    "an alias refers to a mapping or list it is part of",
                    file=filename,
                    line=child.start_mark.line + 1,
                )
            if id(child) not in height:
                stack.append((child, False))
    if size[id(root)] > len(size) + MAX_ALIAS_EXPANSION:
        node = root
        while True:  # down to the first collection whose aliases alone go past the limit
            big = [c for c in _children(node) if size[id(c)] > MAX_ALIAS_EXPANSION]
            if not big:
                break
            node = big[0]
        raise LaunchError(
            f"YAML aliases expand to more than {MAX_ALIAS_EXPANSION} nodes beyond the file's own (the limit)",
            file=filename,
            line=node.start_mark.line + 1,
        )
    if height[id(root)] <= MAX_DEPTH:
        return
    node = root
    for _ in range(MAX_DEPTH):  # down the deepest branch to the first level beyond the limit
        node = max(_children(node), key=lambda child: height[id(child)])
    raise LaunchError(_too_deep(), file=filename, line=node.start_mark.line + 1)


def _construct_mapping(loader: _MarkingLoader, node: yaml.MappingNode) -> MarkedMap:
    loader.flatten_mapping(node)  # resolves `<<` merge keys like SafeLoader does
    result = MarkedMap(node.start_mark.line + 1)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        key_line = key_node.start_mark.line + 1
        if not isinstance(key, str):
            raise LaunchError(
                f"mapping keys must be strings, got {key!r}",
                file=loader.filename,
                line=key_line,
                key=str(key),
            )
        if key in result:
            raise LaunchError(
                f"duplicate key (first given on line {result.key_lines[key]})",
                file=loader.filename,
                line=key_line,
                key=key,
            )
        result[key] = loader.construct_object(value_node, deep=True)
        result.key_lines[key] = key_line
        result.value_lines[key] = value_node.start_mark.line + 1
    return result


def _construct_sequence(loader: _MarkingLoader, node: yaml.SequenceNode) -> MarkedList:
    result = MarkedList(node.start_mark.line + 1)
    for item in node.value:
        result.append(loader.construct_object(item, deep=True))
        result.item_lines.append(item.start_mark.line + 1)
    return result


_MarkingLoader.add_constructor("tag:yaml.org,2002:map", _construct_mapping)  # type: ignore[arg-type, type-var]
_MarkingLoader.add_constructor("tag:yaml.org,2002:seq", _construct_sequence)  # type: ignore[arg-type, type-var]


def _line_of(text: str, position: int | None) -> int | None:
    return None if position is None else text.count("\n", 0, max(position, 0)) + 1


def load_yaml_text(text: str, filename: str) -> Any:
    """Parses one YAML document; every error of the YAML layers becomes a LaunchError at its line."""
    loader: _MarkingLoader | None = None
    try:
        loader = _MarkingLoader(text, filename)
        node = loader.get_single_node()
        if node is None:
            return None
        _check_depth(node, filename)
        return loader.construct_document(node)
    except LaunchError:
        raise
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line = mark.line + 1 if mark is not None else None
        problem = err.problem or err.context or "invalid YAML"
        if "maximum nesting depth" in problem:  # libyaml's own bound (1000 levels), before ours is reached
            raise LaunchError(_too_deep(), file=filename, line=line) from None
        raise LaunchError(f"invalid YAML: {problem}", file=filename, line=line) from None
    except yaml.reader.ReaderError as err:  # a character YAML does not allow (a NUL, a control character)
        code = ord(err.character) if isinstance(err.character, str) else int(err.character)
        message = f"invalid YAML: character U+{code:04X} is not allowed ({err.reason})"
        raise LaunchError(message, file=filename, line=_line_of(text, err.position)) from None
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError) as err:
        # what the safe constructors raise on a value they cannot build (a date like 2001-02-30, ...)
        raise LaunchError(f"invalid YAML: {err}", file=filename) from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml_file(path: Path, filename: str | None = None) -> Any:
    """Reads and parses a YAML file; `filename` is how errors name it (default: the path)."""
    name = filename if filename is not None else str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise LaunchError(f"cannot read file: {err.strerror or err}", file=name) from None
    except UnicodeDecodeError as err:
        raise LaunchError(f"file is not UTF-8 text: {err.reason}", file=name) from None
    return load_yaml_text(text, name)
