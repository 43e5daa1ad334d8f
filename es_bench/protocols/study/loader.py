"""Load a protocol YAML file into a validated :class:`~es_bench.protocols.study.schema.Protocol`.

Every problem becomes one :class:`ProtocolError` whose message is a single line naming the file
(and line), the field path and the fix, e.g.::

    protocols/x.yaml:7: algorithms.es.hyperparams.sigmaa: unknown hyperparameter of ESAlgo;
    did you mean 'sigma'?

The YAML dialect and the line map are in :mod:`.source`; the checks that need the outside world
(env registered, algorithms known) in :mod:`.checks`.
"""

from __future__ import annotations

import difflib
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from es_bench.protocols.study.checks import check_protocol, check_run_count
from es_bench.protocols.study.schema import AlgorithmEntry, Protocol
from es_bench.protocols.study.source import (
    MAX_BYTES,
    LoadedProtocol,
    Loc,
    ProtocolError,
    check_size,
    format_loc,
    nearest_line,
    parse_yaml,
)

__all__ = ["LoadedProtocol", "ProtocolError", "format_loc", "load_protocol", "parse_yaml"]


def load_protocol(path: str | Path, *, check: bool = True, build: bool = True) -> LoadedProtocol:
    """Read, parse and validate a protocol file.

    Args:
        path: The YAML file.
        check: Also run the checks that need the outside world (env registered, algorithms
            and hyperparameters known, pretrain sources valid, every entry's model built on
            its env; see :mod:`es_bench.protocols.study.checks`). The bounds are checked
            either way: the file's size, its YAML (:mod:`.source`) and the run count
            (:data:`~es_bench.protocols.study.schema.MAX_RUNS`).
        build: With ``check``, also build each entry's model on its env
            (:func:`~es_bench.protocols.study.checks.check_models`: a few seconds, most of them
            importing torch's compiler, which every run imports anyway).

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
    text = _read_text(p, shown)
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
    check_run_count(loaded)
    if check:
        check_protocol(loaded, build=build)
    return loaded


def _read_text(p: Path, shown: str) -> str:
    """The file's text, refused unread when it is over MAX_BYTES (and never more read than that)."""
    try:
        check_size(p.stat().st_size, shown)
        with p.open("rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ProtocolError(shown, (), f"cannot read the file ({exc}); check its permissions") from None
    check_size(len(raw), shown)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProtocolError(
            shown, (), f"the file is not UTF-8 text ({exc.reason} at byte {exc.start}); save it as UTF-8"
        ) from None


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
    return ProtocolError(path, loc, problem, line=nearest_line(lines, loc))


def _describe(err: dict[str, Any], loc: Loc) -> str:
    kind: str = err["type"]
    got = _short(err.get("input"))
    ctx = err.get("ctx") or {}
    if kind == "extra_forbidden":
        key = str(loc[-1])
        shown = _short(key)
        model = _model_at(Protocol, loc[:-1])
        allowed = _field_names(model) if model is not None else []
        if key in _HINTS:
            return f"unknown key {shown}; {_HINTS[key]}"
        close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
        if close:
            return f"unknown key {shown}; did you mean {close[0]!r}?"
        if model is AlgorithmEntry:
            return (
                f"unknown key {shown}; hyperparameters go under `hyperparams:` "
                f"(entry keys: {', '.join(allowed)})"
            )
        return f"unknown key {shown}; allowed keys here: {', '.join(allowed)}"
    if kind == "missing":
        return f"required key {str(loc[-1])!r} is missing; add it (see docs/protocols.md)"
    if kind == "value_error":
        msg = str(ctx.get("error", err["msg"]))
        return msg.removeprefix("Value error, ")
    if kind == "invalid_key":
        return f"key {got} is not a name; write keys as names (e.g. `seeds:`), quoted if need be"
    if kind == "finite_number":
        return f"expected a finite number, got {got}; .inf and .nan never end a run or compare: give a number"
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
