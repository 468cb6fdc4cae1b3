"""The hardened YAML reader of config files and study specs (:func:`read_yaml`): one
:class:`~tail_buffet_ros.exceptions.ConfigError` line naming the file for every failure, bounded
in bytes, nesting, aliases, expanded size and number length, strict in its encoding, and
refusing a key given twice (:class:`Loader`).
"""

from __future__ import annotations

import codecs
import re
from pathlib import Path
from typing import Any

import yaml

from ..exceptions import ConfigError
from .bounded_load import read_bounded, shown


class Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``40e9`` as a float (YAML 1.1 demands a dot and a sign) and
    refuses a key given twice in one mapping (PyYAML keeps the last, silently)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen: dict[Any, yaml.Node] = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # an unhashable key: PyYAML's own error follows
                    continue
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        f"while reading the mapping from line {node.start_mark.line + 1}",
                        node.start_mark,
                        f"the key {shown(key, 40)} is given twice (first on line "
                        f"{first.start_mark.line + 1}); allowed: each key once",
                        key_node.start_mark,
                    )
                seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)$|^[-+]?(?:\d+\.\d*|\.\d+)$"),
    list("-+0123456789."),
)


#: Limits of a config file: bytes, nesting depth, aliases, nodes with aliases expanded, and the
#: characters of one number. The packaged default has 1 alias-free document of ~10 KB, depth 5,
#: ~400 nodes; the limits leave room for anchors/aliases of repeated matrices, not for a bomb.
MAX_CONFIG_BYTES = 1 << 20


MAX_DEPTH = 32


MAX_ALIASES = 200


MAX_NODES = 200_000


MAX_NUMBER_CHARS = 100


class _LimitError(Exception):
    """A config file exceeds one of the loader limits (message, 1-based line)."""

    def __init__(self, message: str, line: int) -> None:
        super().__init__(message)
        self.line = line


class _BoundedLoader(Loader):
    """:class:`Loader` with bounded nesting, alias count, expanded size and number length.

    PyYAML's composer recurses once per nesting level (a RecursionError deep down), shares the
    node of every alias (so "billion laughs" composes in kilobytes but expands exponentially in
    everything that walks the result) and its int constructor fails on numbers beyond Python's
    int-to-str limit. Each is checked here before it can happen.
    """

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise _LimitError(
                    f"more than {MAX_ALIASES} aliases; allowed: at most {MAX_ALIASES}",
                    event.start_mark.line + 1,
                )
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _LimitError(
                f"nesting deeper than {MAX_DEPTH} levels; allowed: at most {MAX_DEPTH}",
                event.start_mark.line + 1,
            )
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_number(self, node: yaml.ScalarNode, constructor: Any) -> Any:
        if len(node.value) > MAX_NUMBER_CHARS:
            raise _LimitError(
                f"a number of {len(node.value)} characters; allowed: at most {MAX_NUMBER_CHARS}",
                node.start_mark.line + 1,
            )
        return constructor(self, node)


_BoundedLoader.add_constructor(
    "tag:yaml.org,2002:int",
    lambda loader, node: loader.construct_number(node, yaml.SafeLoader.construct_yaml_int),
)
_BoundedLoader.add_constructor(
    "tag:yaml.org,2002:float",
    lambda loader, node: loader.construct_number(node, yaml.SafeLoader.construct_yaml_float),
)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _expanded_size(root: yaml.Node) -> int:
    """Nodes of the document with every alias expanded, counted without expanding (memoised).

    Iterative (no recursion on deep documents); a recursive alias (``&a [*a]``, which PyYAML
    composes into a cyclic node) raises :class:`_LimitError`.
    """
    sizes: dict[int, int] = {}
    active: set[int] = set()  # the current root-to-node path
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, leaving = stack.pop()
        key = id(node)
        if leaving:
            active.discard(key)
            sizes[key] = 1 + sum(sizes[id(c)] for c in _children(node))
            if sizes[key] > MAX_NODES:
                return sizes[key]
            continue
        if key in sizes:
            continue
        active.add(key)
        stack.append((node, True))
        for child in _children(node):
            if id(child) in active:
                raise _LimitError(
                    "an alias inside its own anchor (a recursive value); allowed: "
                    "aliases of complete values",
                    child.start_mark.line + 1,
                )
            if id(child) not in sizes:
                stack.append((child, False))
    return sizes[id(root)]


def _decode(path: Path, data: bytes) -> str:
    """UTF-8 text (UTF-16 and UTF-32 with a byte-order mark, as YAML allows), strictly."""
    boms = [
        (codecs.BOM_UTF32_LE, "utf-32"),
        (codecs.BOM_UTF32_BE, "utf-32"),
        (codecs.BOM_UTF8, "utf-8-sig"),
        (codecs.BOM_UTF16_LE, "utf-16"),
        (codecs.BOM_UTF16_BE, "utf-16"),
    ]
    encoding = next((enc for bom, enc in boms if data.startswith(bom)), "utf-8")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise ConfigError(
            f"config: {path} is not {encoding.split('-sig')[0].upper()} text (invalid bytes "
            f"at offset {err.start}); allowed: a UTF-8 YAML file (UTF-16/32 with a BOM)"
        ) from None


def _yaml_problem(err: yaml.YAMLError) -> str:
    """One line: where and what of a YAML error (PyYAML's own text spans several lines)."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err)
    context = getattr(err, "context", None)
    text = " ".join(f"{context + ': ' if context else ''}{problem}".split())
    if len(text) > 160:
        text = text[:157] + "..."
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return where + text


def read_yaml(path: Path) -> Any:
    """The parsed YAML of ``path``, every failure a one-line ConfigError naming the file.

    Bounded in size (:data:`MAX_CONFIG_BYTES`, regular files only), nesting, aliases, expanded
    size and number length (see :class:`_BoundedLoader`).
    """
    data = read_bounded(path, MAX_CONFIG_BYTES, lambda m: ConfigError(f"config: {m}"), "file")
    text = _decode(path, data)
    loader = None
    try:
        loader = _BoundedLoader(text)  # the reader refuses control characters here already
        node = loader.get_single_node()
        if node is None:
            return None
        size = _expanded_size(node)
        if size > MAX_NODES:
            raise _LimitError(
                f"more than {MAX_NODES} values with its aliases expanded (an alias bomb?); "
                f"allowed: at most {MAX_NODES}",
                node.start_mark.line + 1,
            )
        return loader.construct_document(node)
    except _LimitError as err:
        raise ConfigError(f"config: {path}, line {err.line}: {err}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"config: {path} is not valid YAML ({_yaml_problem(err)})") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as err:
        # e.g. a timestamp such as 2001-02-30 that PyYAML resolves but datetime refuses
        text = " ".join(str(err).split())[:120]
        raise ConfigError(
            f"config: {path} has a value YAML cannot construct ({type(err).__name__}: {text})"
        ) from None
    finally:
        if loader is not None:
            loader.dispose()
