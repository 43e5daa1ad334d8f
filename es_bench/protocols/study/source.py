"""A protocol file's text: the YAML dialect, the field-path -> line map, and one-line errors.

The YAML dialect is PyYAML's safe loader (on libyaml where it is installed) with two fixes:
``5e-5`` is a float (YAML 1.1 wants ``5.0e-5``), and a key given twice in one mapping is an
error instead of silently overriding (merge keys, ``<<: *anchor``, still merge).

Parsing is bounded, so that any file answers in about a second whatever it holds: a file over
:data:`MAX_BYTES`, a document that expands (aliases counted at every use) to more than
:data:`MAX_NODES` values, values nested more than :data:`MAX_DEPTH` levels deep, an alias
inside its own anchor, and a list or mapping used as a key are each refused with one line,
from the parser's events, before any value is built.
:class:`LoadedProtocol` is a validated protocol together with its file, text and line map, so
that every later check (:mod:`.checks`) can point at the line of the field it rejects.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import yaml

from es_bench.errors import ConfigError
from es_bench.protocols.study.schema import Protocol

Loc = tuple[str | int, ...]

MAX_BYTES = 1_000_000
"""The largest protocol file read, in bytes (UTF-8): a protocol is a short text."""

MAX_NODES = 100_000
"""The most YAML values (scalars, lists, mappings) a document may expand to, each use of an
alias counting its whole anchor: bounds "billion laughs" documents, which are tiny as text."""

MAX_DEPTH = 100
"""The deepest nesting of lists and mappings (aliases expanded); protocols nest a few levels."""

_PART_LIMIT = 40  # characters of one field-path part shown in a message


class ProtocolError(ConfigError):
    """A protocol file is wrong: one line naming the file, the field path and the fix.

    Attributes:
        file: The protocol file as given.
        loc: The field path (e.g. ``("algorithms", "es", "hyperparams", "sigma")``).
        line: The 1-based line of that field in the file, if known.
        problem: What is wrong and how to fix it.
    """

    def __init__(self, file: str, loc: Loc, problem: str, line: int | None = None) -> None:
        self.file = file
        self.loc = tuple(loc)
        self.line = line
        self.problem = " ".join(problem.split())  # one line, always
        where = f"{file}:{line}" if line else file
        path = " ".join(format_loc(_shorten(part) for part in self.loc).split())
        super().__init__(f"{where}: {path}: {self.problem}" if path else f"{where}: {self.problem}")


def _shorten(part: str | int) -> str | int:
    """A field-path part cut to a readable length (a hostile key can be a megabyte long)."""
    if isinstance(part, int):
        return part
    text = str(part)
    return text if len(text) <= _PART_LIMIT else text[: _PART_LIMIT - 3] + "..."


def format_loc(loc: Iterable[str | int]) -> str:
    """Format a field path as ``a.b[0].c``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


# ---------------------------------------------------------------------------------- YAML

_SafeBase: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml when installed


class _Loader(_SafeBase):  # type: ignore[misc, valid-type]
    """Safe loader: YAML-1.2 floats (``5e-5``), duplicate keys rejected, merge keys (``<<``) kept."""


_FLOAT = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+][0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT, list("-+0123456789."))


class _Refused(yaml.YAMLError):
    """A document refused before it is built: what is wrong, and where."""

    def __init__(self, problem: str, mark: yaml.Mark | None) -> None:
        super().__init__(problem)
        self.problem = problem
        self.mark = mark


_MERGE_TAG = "tag:yaml.org,2002:merge"


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        if key_node.tag == _MERGE_TAG:  # `<<: *anchor`: merged by construct_mapping, keys may repeat
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in seen
        except TypeError:  # unhashable: a list or mapping as a key (refused earlier as well)
            kind = "list" if isinstance(key_node, yaml.SequenceNode) else "mapping"
            raise _Refused(_collection_key_problem(kind), key_node.start_mark) from None
        if duplicate:
            problem = f"key {_short_key(key)!r} is given twice in one mapping; keep one"
            raise _Refused(problem, key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _short_key(key: Any) -> str:
    text = str(key)
    return text if len(text) <= 60 else text[:57] + "..."


def _collection_key_problem(kind: str) -> str:
    return (
        f"a {kind} is used as a key; keys are plain names or numbers "
        "(write `key: value`, and a list or mapping as the value)"
    )


def _depth_problem() -> str:
    return (
        f"lists and mappings nest more than {MAX_DEPTH} levels deep here (aliases expanded); "
        "a protocol nests a few levels: flatten the structure"
    )


@dataclass
class _Open:
    """A list or mapping being read: its anchor, finished children and deepest nesting below it."""

    anchor: str | None
    mapping: bool
    start: int  # the expanded-value count before it opened
    children: int = 0
    depth: int = 1


class _Budget:
    """Follows a document's events and refuses it before it is built (MAX_NODES, MAX_DEPTH, keys)."""

    def __init__(self) -> None:
        self.count = 0  # values so far, aliases expanded
        self.stack: list[_Open] = []
        self.anchors: dict[str, tuple[int, int, bool] | None] = {}  # size, depth, is a collection

    def scalar(self, event: yaml.ScalarEvent) -> None:
        """Account for a scalar (the common event, kept short: a key check and depth change nothing)."""
        self.count += 1
        if self.count > MAX_NODES:
            self._add(0, event.start_mark)
        if event.anchor is not None:
            self.anchors[event.anchor] = (1, 0, False)
        if self.stack:
            self.stack[-1].children += 1

    def feed(self, event: yaml.Event) -> None:
        """Account for one event.

        Raises:
            _Refused: When the document goes over a limit.
        """
        if isinstance(event, yaml.ScalarEvent):
            self.scalar(event)
        elif isinstance(event, yaml.DocumentStartEvent):
            self.anchors = {}
        elif isinstance(event, yaml.AliasEvent):
            self._alias(event)
        elif isinstance(event, yaml.CollectionStartEvent):
            self._open(event)
        elif isinstance(event, yaml.CollectionEndEvent):
            self._close()

    def _add(self, size: int, mark: yaml.Mark | None) -> None:
        self.count += size
        if self.count > MAX_NODES:
            raise _Refused(
                f"the document expands to more than {MAX_NODES:,} values (each use of an alias "
                "counts its whole anchor), over the limit of a protocol; write the values out or "
                "alias smaller anchors",
                mark,
            )

    def _check_key(self, event: yaml.Event, collection: bool) -> None:
        parent = self.stack[-1] if self.stack else None
        if collection and parent is not None and parent.mapping and parent.children % 2 == 0:
            kind = "mapping" if isinstance(event, yaml.MappingStartEvent) else "list"
            if isinstance(event, yaml.AliasEvent):
                kind = f"list or mapping (alias *{event.anchor})"
            raise _Refused(_collection_key_problem(kind), event.start_mark)

    def _check_depth(self, depth: int, mark: yaml.Mark | None) -> None:
        if len(self.stack) + depth > MAX_DEPTH:
            raise _Refused(_depth_problem(), mark)

    def _joined(self, depth: int) -> None:
        """A finished value (scalar, alias or closed collection) of nesting ``depth`` joins its parent."""
        if self.stack:
            parent = self.stack[-1]
            parent.children += 1
            parent.depth = max(parent.depth, depth + 1)

    def _alias(self, event: yaml.AliasEvent) -> None:
        name = event.anchor
        if name in self.anchors and self.anchors[name] is None:
            raise _Refused(
                f"alias *{name} is inside its own anchor &{name}, which makes an endless value; "
                "alias a finished value or write the value out",
                event.start_mark,
            )
        size, depth, collection = self.anchors.get(name) or (1, 0, False)  # undefined: composing says so
        self._check_key(event, collection)
        self._check_depth(depth, event.start_mark)
        self._add(size, event.start_mark)
        self._joined(depth)

    def _open(self, event: yaml.CollectionStartEvent) -> None:
        self._check_key(event, collection=True)
        self._check_depth(1, event.start_mark)
        start = self.count
        self._add(1, event.start_mark)
        if event.anchor is not None:
            self.anchors[event.anchor] = None  # open: an alias of it now would be endless
        self.stack.append(_Open(event.anchor, isinstance(event, yaml.MappingStartEvent), start))

    def _close(self) -> None:
        done = self.stack.pop()
        if done.anchor is not None:
            self.anchors[done.anchor] = (self.count - done.start, done.depth, True)
        self._joined(done.depth)


def _check_bounds(text: str) -> None:
    """Read the document's events (no values built) and refuse it if it goes over a limit."""
    loader = _Loader(text)
    budget = _Budget()
    scalar = yaml.ScalarEvent
    try:
        while loader.check_event():
            event = loader.get_event()
            if type(event) is scalar:
                budget.scalar(event)
            else:
                budget.feed(event)
    finally:
        loader.dispose()


def _compose_and_construct(text: str) -> tuple[Any, yaml.Node | None]:
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        data = None if node is None else loader.construct_document(node)
    finally:
        loader.dispose()
    return data, node


def _line_map(node: yaml.Node | None) -> dict[Loc, int]:
    """Map each field path of a composed YAML document to its 1-based line."""
    lines: dict[Loc, int] = {}

    def walk(n: yaml.Node, loc: Loc) -> None:
        if isinstance(n, yaml.MappingNode):
            for k, v in n.value:
                sub = (*loc, str(k.value))
                lines[sub] = k.start_mark.line + 1
                walk(v, sub)
        elif isinstance(n, yaml.SequenceNode):
            for i, v in enumerate(n.value):
                sub = (*loc, i)
                lines[sub] = v.start_mark.line + 1
                walk(v, sub)

    if node is not None:
        lines[()] = node.start_mark.line + 1
        walk(node, ())
    return lines


@dataclass
class LoadedProtocol:
    """A validated protocol with where it came from.

    Attributes:
        protocol: The validated model.
        path: The file as given on the command line.
        text: The file's text.
        lines: Field path -> line, for error messages.
    """

    protocol: Protocol
    path: str
    text: str
    lines: dict[Loc, int] = field(default_factory=dict)

    def error(self, loc: Loc, problem: str) -> ProtocolError:
        """Build a ProtocolError for a field of this file (with the nearest known line)."""
        return ProtocolError(self.path, loc, problem, line=nearest_line(self.lines, loc))


def nearest_line(lines: dict[Loc, int], loc: Loc) -> int | None:
    """The line of ``loc``, or of its nearest ancestor that has one (None if none does)."""
    loc = tuple(loc)
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return None


def check_size(size: int, path: str) -> None:
    """Refuse a protocol text of more than MAX_BYTES bytes.

    Raises:
        ProtocolError: If ``size`` is over the limit.
    """
    if size > MAX_BYTES:
        raise ProtocolError(
            path,
            (),
            f"the file holds {size:,} bytes, over the {MAX_BYTES:,}-byte limit of a protocol file; "
            "a protocol is a short text: check that this is the protocol you meant",
        )


def parse_yaml(text: str, path: str) -> tuple[Any, dict[Loc, int]]:
    """Parse YAML text into data and a line map, within the limits of a protocol file.

    The text is first read as events only (nothing built) and refused if it is over
    :data:`MAX_BYTES`, expands to more than :data:`MAX_NODES` values, nests deeper than
    :data:`MAX_DEPTH`, has an alias inside its own anchor or a list or mapping as a key; then
    it is composed once, and the data and the line map are made from that one node tree.

    Raises:
        ProtocolError: On a text over a limit, malformed YAML or a duplicate key.
    """
    check_size(len(text.encode("utf-8", errors="surrogatepass")), path)
    try:
        _check_bounds(text)
        data, node = _compose_and_construct(text)
    except _Refused as exc:
        line = None if exc.mark is None else exc.mark.line + 1
        raise ProtocolError(path, (), exc.problem, line=line) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = None if mark is None else mark.line + 1
        problem = ", ".join(part for part in (exc.context, exc.problem) if part) or "syntax error"
        if "maximum nesting depth" in problem:  # libyaml's own limit (1000), met while scanning
            raise ProtocolError(path, (), _depth_problem(), line=line) from None
        problem = f"malformed YAML: {problem}; fix the syntax (indentation, colons, quotes)"
        raise ProtocolError(path, (), problem, line=line) from None
    except yaml.YAMLError as exc:
        raise ProtocolError(path, (), f"malformed YAML: {exc}; fix the syntax") from None
    return data, _line_map(node)
