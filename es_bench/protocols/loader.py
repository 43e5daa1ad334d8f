"""Load a protocol YAML file into a validated :class:`~es_bench.protocols.schema.Protocol`.

Every problem becomes one :class:`ProtocolError` whose message is a single line naming the file
(and line), the field path and the fix, e.g.::

    protocols/x.yaml:7: algorithms.es.hyperparams.sigmaa: unknown hyperparameter of ESAlgo;
    did you mean 'sigma'?

The YAML dialect is PyYAML's safe loader with two fixes: ``5e-5`` is a float (YAML 1.1 wants
``5.0e-5``), and a key given twice in one mapping is an error instead of silently overriding.
"""

from __future__ import annotations

import difflib
import re
import types
import typing
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from es_bench.errors import ConfigError
from es_bench.protocols.schema import AlgorithmEntry, Protocol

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
        return ProtocolError(self.path, loc, problem, line=_nearest_line(self.lines, loc))


def _nearest_line(lines: dict[Loc, int], loc: Loc) -> int | None:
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


def load_protocol(path: str | Path, *, check: bool = True) -> LoadedProtocol:
    """Read, parse and validate a protocol file.

    Args:
        path: The YAML file.
        check: Also run the checks that need the outside world (env registered, algorithms
            and hyperparameters known, pretrain sources valid; see
            :mod:`es_bench.protocols.checks`).

    Returns:
        The validated protocol.

    Raises:
        ProtocolError: With a one-line message naming the file, the field and the fix.
    """
    shown = str(path)
    p = Path(path)
    if not p.is_file():
        hint = "check the path"
        if p.suffix not in {".yaml", ".yml"}:
            hint += " (protocol files end in .yaml)"
        near = sorted(str(x) for x in p.parent.glob("*.y*ml")) if p.parent.is_dir() else []
        close = difflib.get_close_matches(str(p), near, n=1)
        if close:
            hint += f"; did you mean {close[0]}?"
        what = "is a directory, not a file" if p.is_dir() else "no such file"
        raise ProtocolError(shown, (), f"{what}; {hint}")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(shown, (), f"cannot read the file ({exc}); check its permissions") from None
    data, lines = parse_yaml(text, shown)
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ProtocolError(
            shown,
            (),
            f"a protocol is a mapping (name:, env:, algorithms:, ...), got {got}; see docs/protocols.md",
            line=1,
        )
    try:
        protocol = Protocol.model_validate(data)
    except ValidationError as exc:
        raise _first_error(exc, shown, lines, data) from None
    loaded = LoadedProtocol(protocol, shown, text, lines)
    if check:
        from es_bench.protocols.checks import check_protocol

        check_protocol(loaded)
    return loaded


# ---------------------------------------------------------------------------------- errors

_HINTS = {
    "grid": "a grid belongs to one entry: move it to algorithms.<name>.grid",
    "hyperparameters": "the key is `hyperparams`",
    "seed": "the key is `seeds` (a list, or a count)",
    "evaluation": "the key is `eval`",
    "thresholds": "the key is `threshold` (with `fractions: [...]`)",
}

_TYPE_NAMES = {
    "int": "an integer",
    "float": "a number",
    "bool": "true or false",
    "string": "a string",
    "dict": "a mapping (key: value)",
    "list": "a list",
    "model": "a mapping (key: value)",
}


def _first_error(exc: ValidationError, path: str, lines: dict[Loc, int], data: Any) -> ProtocolError:
    # An unknown key usually explains a "missing" one (a typo): report it first, then wrong
    # values of keys that are there, then missing keys.
    rank = {"extra_forbidden": 0, "missing": 2}
    errors = sorted(exc.errors(include_url=False), key=lambda e: rank.get(e["type"], 1))
    first = errors[0]
    loc = tuple(first["loc"])
    problem = _describe(first, loc)
    more = len(errors) - 1
    if more:
        problem += f" (and {more} more problem{'s' if more > 1 else ''})"
    return ProtocolError(path, loc, problem, line=_nearest_line(lines, loc))


def _describe(err: dict[str, Any], loc: Loc) -> str:
    kind: str = err["type"]
    got = _short(err.get("input"))
    ctx = err.get("ctx") or {}
    if kind == "extra_forbidden":
        key = str(loc[-1])
        model = _model_at(Protocol, loc[:-1])
        allowed = _field_names(model) if model is not None else []
        if key in _HINTS:
            return f"unknown key {key!r}; {_HINTS[key]}"
        close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
        if close:
            return f"unknown key {key!r}; did you mean {close[0]!r}?"
        if model is AlgorithmEntry:
            return (
                f"unknown key {key!r}; hyperparameters go under `hyperparams:` "
                f"(entry keys: {', '.join(allowed)})"
            )
        return f"unknown key {key!r}; allowed keys here: {', '.join(allowed)}"
    if kind == "missing":
        return f"required key {str(loc[-1])!r} is missing; add it (see docs/protocols.md)"
    if kind == "value_error":
        msg = str(ctx.get("error", err["msg"]))
        return msg.removeprefix("Value error, ")
    for prefix, name in _TYPE_NAMES.items():
        if kind.startswith(prefix + "_") or kind == f"{prefix}_type":
            return f"expected {name}, got {got}"
    if kind in {"greater_than", "greater_than_equal", "less_than", "less_than_equal"}:
        op = {
            "greater_than": ">",
            "greater_than_equal": ">=",
            "less_than": "<",
            "less_than_equal": "<=",
        }[kind]
        bound = next(iter(ctx.values()), "?")
        return f"must be {op} {bound}, got {got}"
    if kind == "too_short":
        return f"must not be empty, got {got}"
    if kind == "literal_error":
        return f"expected one of {ctx.get('expected', '?')}, got {got}"
    return f"{err['msg']}, got {got}"


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _field_names(model: type[BaseModel]) -> list[str]:
    names = []
    for name, f in model.model_fields.items():
        names.append(f.alias or name)
    return names


def _strip_optional(tp: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _model_at(root: type[BaseModel], loc: Sequence[str | int]) -> type[BaseModel] | None:
    """The model class found at ``loc`` inside ``root`` (None if ``loc`` is not a model)."""
    current: Any = root
    for part in loc:
        current = _strip_optional(current)
        if isinstance(current, type) and issubclass(current, BaseModel):
            fields = {f.alias or n: f for n, f in current.model_fields.items()}
            fields.update(current.model_fields)
            if str(part) not in fields:
                return None
            current = fields[str(part)].annotation
            continue
        origin = typing.get_origin(current)
        args = typing.get_args(current)
        if origin is dict and len(args) == 2:
            current = args[1]
        elif origin is list and args:
            current = args[0]
        else:
            return None
    current = _strip_optional(current)
    if isinstance(current, type) and issubclass(current, BaseModel):
        return current
    return None
