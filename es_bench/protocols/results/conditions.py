"""The conditions a study's numbers were made under, and what its thresholds mean.

Every table (the end-of-run terminal summary, ``es-bench report``, the leaderboards) reads these
from here, so they mark the same things in the same words:

* **contended runs**: a run whose training CPU seconds per training wall-clock second
  (``cpu_wall_ratio``) is below :data:`CONTENDED_RATIO` did not get a core to itself (other
  runs or programs shared it), so its seconds overstate what the algorithm needs. Stores of
  schema 1 have no ``cpu_wall_ratio`` column; for them the same ratio is computed from the
  final row's ``cpu_seconds / seconds``, which is what schema 2 stores.
* **dirty trees**: a session whose provenance says the git working tree had uncommitted
  changes: the commit does not pin the code that ran.
* **the threshold definition**: ``random_offset`` (``random + f * (optimal - random)``) or
  ``paper`` (``f * optimal``); runs of schema 1 predate the choice and are ``random_offset``.
* **trivial thresholds**: a threshold at or below the return of the env's trivial policy
  (never flap, stand still, zero action), recorded with each threshold since schema 2.
* **mixed machines**: runs of one comparison (a table row, both sides of a claim) that ran on
  machines with different CPUs (``machine.cpu`` of the sessions' provenance). Env steps do not
  depend on the machine; seconds do, and so does what a seconds budget (``budget.seconds``)
  buys, so their seconds are not compared, nor anything a seconds cap stopped.
* **crossing resolution**: how finely a crossing was measured, ``(steps - prev_steps) / steps``
  with ``prev_steps`` the evaluation before it (schema 2).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from es_bench.protocols.results.formatting import format_fraction, format_number
from es_bench.protocols.results.loading import Group, Results, RunData, dig
from es_bench.protocols.store import CONTENDED_RATIO, SessionRecord

__all__ = [
    "CONTENDED_RATIO",
    "DEFINITIONS",
    "RunConditions",
    "contended_runs",
    "definition_formula",
    "dirty_sessions",
    "has_resolution",
    "machines",
    "max_resolution",
    "mixed_machines_text",
    "resolution_text",
    "run_conditions",
    "seconds_capped",
    "threshold_definition",
    "trivial_return",
    "trivial_text",
]


DEFINITIONS = ("random_offset", "paper")
"""The threshold definitions a protocol can name (``threshold.definition``)."""


@dataclass(frozen=True)
class RunConditions:
    """The machine conditions of one finished run.

    Attributes:
        label: The run's label.
        cpu_wall_ratio: Training CPU seconds per training wall-clock second (None if unknown).
        load_average: The largest 1-minute load average read during the run (None before
            schema 2).
    """

    label: str
    cpu_wall_ratio: float | None
    load_average: float | None

    @property
    def contended(self) -> bool:
        """Whether the run got less than :data:`CONTENDED_RATIO` of a core."""
        return self.cpu_wall_ratio is not None and self.cpu_wall_ratio < CONTENDED_RATIO


def run_conditions(run: RunData) -> RunConditions:
    """The conditions of one run: its stored CPU/wall ratio (computed for schema-1 stores)."""
    return RunConditions(run.run.label, run.final.core_share, run.final.load_average)


def contended_runs(groups: Iterable[Group]) -> list[RunConditions]:
    """The contended runs of some groups, in group order then seed order."""
    return [c for g in groups for c in map(run_conditions, g.runs) if c.contended]


def dirty_sessions(results: Results, sessions: Iterable[SessionRecord] | None = None) -> bool:
    """Whether any ``es-bench run`` on the directory (or of ``sessions``) ran from a dirty tree."""
    chosen = results.sessions if sessions is None else sessions
    return any(bool(dig(s.provenance, "git", "dirty")) for s in chosen)


def machines(sides: Iterable[tuple[Results, Iterable[Group]]]) -> list[str]:
    """The distinct CPUs of the sessions that ran some groups' finished runs, sorted.

    Args:
        sides: ``(results, groups)`` pairs: the groups of one comparison, from one store or more.

    Returns:
        The ``machine.cpu`` values of those sessions' provenance; sessions that recorded none
        are left out (an unknown machine is not counted as another one).
    """
    cpus = {s.cpu for results, groups in sides for s in results.group_sessions(*groups)}
    return sorted(cpus - {None})


def mixed_machines_text(cpus: Sequence[str]) -> str:
    """``"⚠ mixed machines [AMD EPYC; Intel Xeon]"`` for more than one CPU, else ``""``."""
    return f"⚠ mixed machines [{'; '.join(cpus)}]" if len(cpus) > 1 else ""


def seconds_capped(groups: Iterable[Group]) -> list[str]:
    """The labels of the groups with a run that its seconds budget stopped (``stop_reason``)."""
    return [g.label for g in groups if any(r.final.stop_reason == "seconds" for r in g.runs)]


def threshold_definition(protocol: Mapping[str, Any]) -> str:
    """The protocol's ``threshold.definition`` (``random_offset`` when it predates the key)."""
    threshold = protocol.get("threshold")
    definition = threshold.get("definition") if isinstance(threshold, Mapping) else None
    return str(definition) if definition in DEFINITIONS else "random_offset"


def definition_formula(definition: str, fraction: float | None = None) -> str:
    """The formula of a threshold definition, e.g. ``"25% × optimal"``.

    Args:
        definition: ``"paper"`` or ``"random_offset"``.
        fraction: The level, or None for the letter ``f``.
    """
    f = "f" if fraction is None else format_fraction(fraction)
    if definition == "paper":
        return f"{f} × optimal"
    return f"random + {f} × (optimal − random)"


def trivial_return(runs: Iterable[RunData], fraction: float) -> float | None:
    """The trivial-policy return recorded with the runs' threshold ``fraction`` (None if none)."""
    for r in runs:
        t = r.thresholds.get(fraction)
        if t is not None and t.trivial_return is not None and math.isfinite(t.trivial_return):
            return float(t.trivial_return)
    return None


def trivial_crossing(runs: Iterable[RunData], fraction: float) -> tuple[float, float] | None:
    """``(threshold, trivial return)`` when a threshold tests nothing, else None.

    That is when the runs' threshold ``fraction`` is at or below the trivial-policy return
    recorded with it: reaching it needs no learning.
    """
    runs = list(runs)
    trivial = trivial_return(runs, fraction)
    threshold = next((r.thresholds[fraction].threshold for r in runs if fraction in r.thresholds), None)
    if trivial is None or threshold is None or not threshold <= trivial:
        return None
    return threshold, trivial


def trivial_text(threshold: float, trivial: float | None) -> str:
    """``"⚠ ≤ trivial 1,000"`` when ``threshold`` is at or below ``trivial``, else ``""``."""
    if trivial is None or not threshold <= trivial:
        return ""
    return f"⚠ ≤ trivial {format_number(trivial)}"


def max_resolution(runs: Sequence[RunData], fraction: float) -> tuple[float, int] | None:
    """The coarsest crossing of ``fraction`` among runs that recorded where it was bracketed.

    Returns:
        ``(largest (steps - prev_steps) / steps, number of crossings it is over)``, or None
        when no crossing recorded its previous evaluation (schema 1, or every crossing at the
        first evaluation).
    """
    gaps = []
    for r in runs:
        t = r.thresholds.get(fraction)
        if t is not None and t.resolution is not None:
            gaps.append(t.resolution)
    if not gaps:
        return None
    return max(gaps), len(gaps)


def resolution_text(runs: Sequence[RunData], fraction: float) -> str:
    """``"≤ 18% [4 crossings]"``, or ``"n/a"`` when no crossing recorded it."""
    found = max_resolution(runs, fraction)
    if found is None:
        return "n/a"
    gap, n = found
    return f"≤ {format_fraction(round(gap, 3))} [{n} crossing{'s' if n != 1 else ''}]"


def has_resolution(results: Iterable[Results], fraction: float) -> bool:
    """Whether any run of the results recorded the evaluation before its crossing of ``fraction``."""
    return any(max_resolution(g.runs, fraction) is not None for r in results for g in r.groups)
