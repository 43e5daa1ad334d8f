"""A protocol file's text: the YAML dialect, the field-path -> line map, and one-line errors.

The YAML dialect is PyYAML's safe loader with two fixes: ``5e-5`` is a float (YAML 1.1 wants
``5.0e-5``), and a key given twice in one mapping is an error instead of silently overriding.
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
        path = format_loc(self.loc)
        super().__init__(f"{where}: {path}: {self.problem}" if path else f"{where}: {self.problem}")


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


class _Loader(yaml.SafeLoader):
    """Safe loader: YAML-1.2 floats (``5e-5``) and duplicate keys rejected."""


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


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, key: str, mark: yaml.Mark) -> None:
        super().__init__(key)
        self.key = key
        self.mark = mark


def _construct_mapping(loader: _Loader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise _DuplicateKey(str(key), key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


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


def parse_yaml(text: str, path: str) -> tuple[Any, dict[Loc, int]]:
    """Parse YAML text into data and a line map.

    Raises:
        ProtocolError: On malformed YAML or a duplicate key.
    """
    try:
        node = yaml.compose(text, Loader=_Loader)
        data = yaml.load(text, Loader=_Loader)  # _Loader is a SafeLoader
    except _DuplicateKey as exc:
        raise ProtocolError(
            path,
            (),
            f"key {exc.key!r} is given twice in one mapping; keep one",
            line=exc.mark.line + 1,
        ) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "syntax error"
        raise ProtocolError(
            path,
            (),
            f"malformed YAML: {problem}; fix the syntax (indentation, colons, quotes)",
            line=None if mark is None else mark.line + 1,
        ) from None
    except yaml.YAMLError as exc:
        raise ProtocolError(path, (), f"malformed YAML: {exc}; fix the syntax") from None
    return data, _line_map(node)
