"""Errors raised by es_bench for bad input.

Every user-facing error says what was wrong, what was received and how to fix it, in one line,
so that the command line can print it without a traceback.
"""

from __future__ import annotations

from typing import Any


class EsBenchError(Exception):
    """Base class of all es_bench user errors (bad input, bad configuration)."""


class ConfigError(EsBenchError, ValueError):
    """A keyword argument, hyperparameter or protocol field has an invalid value."""


class MissingDependencyError(EsBenchError, ImportError):
    """An optional dependency (ALE, MuJoCo, Ray, ...) is needed but not installed."""


class TransferError(EsBenchError, ValueError):
    """ES weights cannot be copied into a DQN/PPO model (architecture or space mismatch)."""


class NonFiniteReturnError(EsBenchError, FloatingPointError):
    """A candidate's return was NaN or infinite; ES refuses to update on it."""


def bad_value(name: str, received: Any, fix: str) -> ConfigError:
    """Build a one-line ConfigError: what was wrong, what was received, how to fix it.

    Args:
        name: The name of the argument or field that is wrong.
        received: The value that was received.
        fix: What the user should do instead (e.g. "use an integer >= 1").

    Returns:
        A ConfigError whose message reads ``"invalid <name>: got <received!r>; <fix>"``.
    """
    return ConfigError(f"invalid {name}: got {received!r}; {fix}")


def missing_dependency(package: str, extra: str, needed_for: str) -> MissingDependencyError:
    """Build a MissingDependencyError with an install hint.

    Args:
        package: The import name that is missing (e.g. ``"ale_py"``).
        extra: The es_bench extra that provides it (e.g. ``"atari"``).
        needed_for: What the user asked for that needs it.

    Returns:
        An error whose message names the package and the pip command that installs it.
    """
    return MissingDependencyError(
        f"{needed_for} needs the optional package {package!r}, which is not installed; "
        f"install it with: pip install 'es-bench[{extra}]'"
    )
