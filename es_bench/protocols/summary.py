"""Results of one run directory, grouped and summarised for reports and leaderboards.

(Owned by the reports work, issue 7; the end-of-run text table is ``run_summary.py``.)

:func:`load_results` reads a run directory's store (through :class:`~es_bench.protocols.store.
Store`'s read API only) and groups its runs by *algorithm entry x grid point*: the seeds of
one configuration. :func:`summarize` turns a group into the numbers a table shows (IQM of the
final return with a CI, time-to-threshold medians with censored runs counted, success rates),
:func:`compare_pretrained` compares a pretrained group with the matching from-scratch group,
and :func:`robustness` summarises an entry's hyperparameter grid.

Only finished runs enter the statistics; unfinished and failed runs are listed so a report
never silently drops them. Bootstrap seeds are derived from the group's label (CRC32), so a
group's interval does not depend on what else is in the store or on the order of the tables.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from es_bench.protocols import stats
from es_bench.protocols.metrics import grid_robustness
from es_bench.protocols.store import (
    CurvePoint,
    FinalMetrics,
    RunRecord,
    SessionRecord,
    Store,
    ThresholdRecord,
)

__all__ = [
    "N_RESAMPLES",
    "Group",
    "GroupSummary",
    "PairSummary",
    "Results",
    "Robustness",
    "RunData",
    "ThresholdSummary",
    "budget_text",
    "compare_pretrained",
    "format_fraction",
    "load_results",
    "pretrained_pairs",
    "provenance_fields",
    "robustness",
    "stable_seed",
    "summarize",
]

N_RESAMPLES = 2000
"""Bootstrap resamples for every interval in reports and leaderboards."""


def stable_seed(*parts: str) -> int:
    """A bootstrap seed derived from text (CRC32), stable across runs and machines.

    Args:
        *parts: Strings identifying the statistic (e.g. the group label and the metric name).

    Returns:
        A non-negative 32-bit integer.
    """
    return zlib.crc32("\x1f".join(parts).encode("utf-8"))


def format_fraction(fraction: float) -> str:
    """Render a threshold fraction as a percentage, e.g. ``0.25 -> "25%"``.

    Args:
        fraction: The threshold as a fraction of optimal.

    Returns:
        The percentage text (no trailing zeros).
    """
    return f"{fraction * 100:.6g}%"


@dataclass(frozen=True)
class RunData:
    """One finished run with everything the store recorded for it.

    Attributes:
        run: The run's record.
        curve: Its evaluations, in order.
        final: Its final metrics.
        thresholds: Its time-to-threshold records, by fraction.
    """

    run: RunRecord
    curve: Sequence[CurvePoint]
    final: FinalMetrics
    thresholds: Mapping[float, ThresholdRecord]


@dataclass(frozen=True)
class Group:
    """The seeds of one configuration: an algorithm entry at one grid point.

    Attributes:
        label: ``entry`` or ``entry[k=v, ...]`` for a grid point.
        entry: The protocol's algorithm entry name.
        algo: The algorithm class name.
        grid_index: The grid point's index within the entry.
        grid_point: The grid values (``{}`` without a grid).
        pretrain_from: The ES entry the runs are pretrained from, or None.
        runs: The finished runs, by seed.
        unfinished: Runs of this configuration that are not finished (pending, running, failed).
    """

    label: str
    entry: str
    algo: str
    grid_index: int
    grid_point: Mapping[str, Any]
    pretrain_from: str | None
    runs: Sequence[RunData]
    unfinished: Sequence[RunRecord] = field(default_factory=tuple)

    @property
    def config_label(self) -> str:
        """The grid values as ``k=v, ...`` (``"default"`` without a grid)."""
        return _grid_label(self.grid_point) if self.grid_point else "default"

    @property
    def seeds(self) -> list[int]:
        """Seeds of the finished runs, ascending."""
        return sorted(r.run.seed for r in self.runs)


@dataclass(frozen=True)
class ThresholdSummary:
    """Time-to-threshold of one group for one threshold (censored runs counted).

    Attributes:
        fraction: The threshold as a fraction of optimal.
        threshold: The threshold return.
        seconds: Median training seconds to reach it.
        steps: Median env steps to reach it.
        cpu_seconds: Median CPU seconds to reach it.
        success: Success rate with a Wilson 95% interval.
    """

    fraction: float
    threshold: float
    seconds: stats.CensoredMedian
    steps: stats.CensoredMedian
    cpu_seconds: stats.CensoredMedian
    success: stats.Estimate


@dataclass(frozen=True)
class GroupSummary:
    """The numbers a table shows for one group.

    Attributes:
        group: The group.
        final_return: IQM of the final evaluation return over seeds, with a 95% CI.
        auc_seconds: IQM of the mean return over training time, with a 95% CI.
        thresholds: Time-to-threshold per fraction.
        pretrain_seconds: Median charged ES pretraining seconds (0 if not pretrained).
        pretrain_steps: Median charged ES pretraining env steps (0 if not pretrained).
        total_seconds: Median total training seconds.
        total_steps: Median total env steps.
    """

    group: Group
    final_return: stats.Estimate
    auc_seconds: stats.Estimate
    thresholds: Mapping[float, ThresholdSummary]
    pretrain_seconds: float
    pretrain_steps: float
    total_seconds: float
    total_steps: float


@dataclass(frozen=True)
class PairSummary:
    """A pretrained configuration against the same algorithm from scratch.

    Attributes:
        pretrained: The pretrained group's label.
        scratch: The from-scratch group's label.
        final_return: P(pretrained final return > scratch's), ties one half, with a 95% CI.
        faster: Per fraction, P(pretrained reaches it sooner in training seconds), censored
            runs counted as never, with a 95% CI.
        faster_steps: The same in env steps.
    """

    pretrained: str
    scratch: str
    final_return: stats.Estimate
    faster: Mapping[float, stats.Estimate]
    faster_steps: Mapping[float, stats.Estimate]


@dataclass(frozen=True)
class Robustness:
    """How an entry's hyperparameter grid fares at one threshold.

    Attributes:
        entry: The entry.
        fraction: The threshold fraction.
        n_configs: Number of grid points with finished runs.
        n_reached: Grid points whose censored median time is finite.
        n_runs_reached: Runs (over all grid points) that reached the threshold.
        n_runs: Runs over all grid points.
        min_median: Fastest finite median time among grid points (seconds; inf if none).
        max_median: Slowest finite median time among grid points (seconds; inf if none).
        spread: Slowest / fastest finite median (1 = equally fast; NaN if none reaches).
        final_return_spread: (lowest, highest) final-return IQM among grid points.
    """

    entry: str
    fraction: float
    n_configs: int
    n_reached: int
    n_runs_reached: int
    n_runs: int
    min_median: float
    max_median: float
    spread: float
    final_return_spread: tuple[float, float]


@dataclass(frozen=True)
class Results:
    """Everything a report needs from one run directory.

    Attributes:
        name: The run directory's name.
        protocol_name: The protocol's ``name``.
        protocol: The resolved protocol (plain dict).
        env_id: The env id the protocol runs.
        sessions: Every ``es-bench run`` invocation, oldest first.
        groups: One group per entry x grid point, in protocol order.
        fractions: Every threshold fraction present, ascending.
        threshold_values: Threshold return per fraction.
    """

    name: str
    protocol_name: str
    protocol: Mapping[str, Any]
    env_id: str
    sessions: Sequence[SessionRecord]
    groups: Sequence[Group]
    fractions: Sequence[float]
    threshold_values: Mapping[float, float]

    @property
    def command(self) -> str:
        """The command of the first ``es-bench run`` on this directory (how to reproduce)."""
        if self.sessions and self.sessions[0].command:
            return self.sessions[0].command
        return f"es-bench run <protocol {self.protocol_name}>"

    @property
    def provenance(self) -> list[dict[str, str]]:
        """Distinct (es_bench version, commit, hardware) of every session, sorted."""
        seen = {tuple(sorted(provenance_fields(s.provenance).items())) for s in self.sessions}
        return [dict(items) for items in sorted(seen)]


def _short(value: Any) -> str:
    """Compact text for a hyperparameter value."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _grid_label(grid_point: Mapping[str, Any]) -> str:
    """Grid values as ``k=v, ...`` sorted by key."""
    return ", ".join(f"{k}={_short(v)}" for k, v in sorted(grid_point.items()))


def _dig(mapping: Any, *keys: str) -> Any:
    """``mapping[k1][k2]...`` or None when any level is missing or not a mapping."""
    for key in keys:
        if not isinstance(mapping, Mapping) or key not in mapping:
            return None
        mapping = mapping[key]
    return mapping


def _env_id(protocol: Mapping[str, Any], runs: Sequence[RunRecord]) -> str:
    """The env id from the resolved protocol, or from a run's resolved config."""
    for source in [protocol, *(r.config for r in runs)]:
        env = source.get("env") if isinstance(source, Mapping) else None
        if isinstance(env, str):
            return env
        for candidate in (_dig(env, "id"), _dig(source, "env_id")):
            if isinstance(candidate, str):
                return candidate
    return "unknown-env"


def _budget_parts(budget: Any) -> list[str]:
    """``["1,000,000 steps", "600 s"]`` from a budget mapping (missing parts skipped)."""
    parts = []
    if isinstance(budget, Mapping):
        if budget.get("timesteps"):
            parts.append(f"{int(budget['timesteps']):,} steps")
        if budget.get("seconds"):
            parts.append(f"{float(budget['seconds']):g} s")
    return parts


def budget_text(protocol: Mapping[str, Any], entry: str) -> str:
    """Describe an entry's training budget, including any charged ES pretraining.

    Args:
        protocol: The resolved protocol.
        entry: The algorithm entry.

    Returns:
        E.g. ``"1,000,000 steps"``, ``"1,000,000 steps or 3600 s"`` (whichever comes first) or
        ``"500,000 steps (incl. ES pretraining 200,000 steps)"``; ``"?"`` when unknown.
    """
    spec = _dig(protocol, "algorithms", entry)
    budget = _dig(spec, "budget") or _dig(protocol, "budget")
    text = " or ".join(_budget_parts(budget)) or "?"
    pre = _dig(spec, "pretrain")
    if isinstance(pre, Mapping):
        pre_text = " or ".join(_budget_parts(pre)) or "?"
        counted = pre.get("counts_toward_budget", True)
        text += f" ({'incl.' if counted else 'plus'} ES pretraining {pre_text})"
    return text


def provenance_fields(provenance: Mapping[str, Any]) -> dict[str, str]:
    """Pick the es_bench version, git commit and a one-line hardware description.

    Reads the layout of ``es_bench.protocols.provenance.collect``: ``es_bench``,
    ``git.commit``/``git.dirty``, ``machine.cpu``/``usable_cores``/``memory_gib``, ``jobs`` and
    ``threads_per_run``.

    Args:
        provenance: A session's provenance dict (see the store's ``sessions`` table).

    Returns:
        ``{"es_bench": ..., "commit": ..., "hardware": ...}``; ``"?"`` where unknown. A commit
        from a dirty tree gets a ``+dirty`` suffix.
    """
    version = _dig(provenance, "es_bench")
    commit = _dig(provenance, "git", "commit")
    dirty = _dig(provenance, "git", "dirty")
    machine = _dig(provenance, "machine") or {}
    parts = [str(machine["cpu"])] if machine.get("cpu") else []
    if machine.get("usable_cores"):
        parts.append(f"{machine['usable_cores']} usable cores")
    if machine.get("memory_gib"):
        parts.append(f"{machine['memory_gib']:g} GiB")
    jobs, threads = _dig(provenance, "jobs"), _dig(provenance, "threads_per_run")
    if jobs:
        text = f"{jobs} parallel run{'s' if jobs != 1 else ''}"
        if threads:
            text += f" x {threads} thread{'s' if threads != 1 else ''}"
        parts.append(text)
    return {
        "es_bench": "?" if not version else str(version),
        "commit": "?" if not commit else str(commit)[:12] + ("+dirty" if dirty else ""),
        "hardware": ", ".join(parts) or "?",
    }


def load_results(run_dir: Path) -> Results:
    """Read a run directory's store and group its runs by entry x grid point.

    Args:
        run_dir: The ``--out`` directory of an ``es-bench run`` (or its ``store.sqlite``).

    Returns:
        The grouped results.

    Raises:
        ConfigError: If the directory holds no store.
    """
    with Store(run_dir) as store:
        protocol = store.protocol_config()
        protocol_name = store.protocol_name() or Path(run_dir).name
        sessions = store.sessions()
        runs = store.runs()
        curves = store.curves()
        finals = store.final_metrics()
        thresholds = store.thresholds()
    keyed: dict[tuple[str, int], list[RunRecord]] = {}
    for r in runs:  # protocol order: first appearance of (entry, grid index)
        keyed.setdefault((r.entry, r.grid_index), []).append(r)
    groups = []
    fractions: dict[float, float] = {}
    for (entry, grid_index), members in keyed.items():
        done, unfinished = [], []
        for r in sorted(members, key=lambda m: (m.seed, m.run_id)):
            if r.status == "finished" and r.run_id in finals:
                by_fraction = {t.fraction: t for t in thresholds.get(r.run_id, [])}
                for t in by_fraction.values():
                    fractions.setdefault(t.fraction, t.threshold)
                curve = tuple(curves.get(r.run_id, []))
                done.append(RunData(r, curve, finals[r.run_id], by_fraction))
            else:
                unfinished.append(r)
        head = members[0]
        label = f"{entry}[{_grid_label(head.grid_point)}]" if head.grid_point else entry
        groups.append(
            Group(
                label,
                entry,
                head.algo,
                grid_index,
                dict(head.grid_point),
                head.pretrain_from,
                tuple(done),
                tuple(unfinished),
            )
        )
    return Results(
        name=Path(run_dir).name,
        protocol_name=protocol_name,
        protocol=protocol,
        env_id=_env_id(protocol, runs),
        sessions=tuple(sessions),
        groups=tuple(groups),
        fractions=tuple(sorted(fractions)),
        threshold_values=dict(sorted(fractions.items())),
    )


def _censored(runs: Sequence[RunData], fraction: float, attr: str) -> list[float]:
    """Per run, the time (``attr``) it reached ``fraction``; inf if censored or not recorded."""
    out = []
    for r in runs:
        t = r.thresholds.get(fraction)
        out.append(float(getattr(t, attr)) if t is not None and t.reached else math.inf)
    return out


def summarize(group: Group, fractions: Sequence[float]) -> GroupSummary:
    """Compute a group's table numbers.

    Args:
        group: The group.
        fractions: The threshold fractions to summarise.

    Returns:
        The summary (NaN estimates when the group has no finished run).
    """
    per_threshold = {}
    for f in fractions:
        secs = _censored(group.runs, f, "seconds")
        n_ok = sum(math.isfinite(s) for s in secs)
        threshold = next((r.thresholds[f].threshold for r in group.runs if f in r.thresholds), math.nan)
        per_threshold[f] = ThresholdSummary(
            fraction=f,
            threshold=threshold,
            seconds=stats.median_time_to_threshold(secs),
            steps=stats.median_time_to_threshold(_censored(group.runs, f, "steps")),
            cpu_seconds=stats.median_time_to_threshold(_censored(group.runs, f, "cpu_seconds")),
            success=stats.success_rate(n_ok, len(secs)),
        )

    def med(values: list[float]) -> float:
        return float(np.median(values)) if values else math.nan

    def iqm(values: list[float], metric: str) -> stats.Estimate:
        return stats.iqm_ci(values, n_resamples=N_RESAMPLES, rng=stable_seed(group.label, metric))

    return GroupSummary(
        group=group,
        final_return=iqm([r.final.final_return_mean for r in group.runs], "final_return"),
        auc_seconds=iqm([r.final.auc_seconds for r in group.runs], "auc_seconds"),
        thresholds=per_threshold,
        pretrain_seconds=med([r.final.pretrain_seconds for r in group.runs]),
        pretrain_steps=med([float(r.final.pretrain_timesteps) for r in group.runs]),
        total_seconds=med([r.final.seconds for r in group.runs]),
        total_steps=med([float(r.final.timesteps) for r in group.runs]),
    )


def pretrained_pairs(groups: Sequence[Group]) -> list[tuple[Group, Group]]:
    """Pair each pretrained group with every from-scratch group of the same algorithm.

    Args:
        groups: All groups of a run directory.

    Returns:
        ``(pretrained, scratch)`` pairs, both with finished runs, in protocol order.
    """
    pairs = []
    for pre in groups:
        if pre.pretrain_from is None or not pre.runs:
            continue
        for scratch in groups:
            if scratch.pretrain_from is None and scratch.algo == pre.algo and scratch.runs:
                pairs.append((pre, scratch))
    return pairs


def compare_pretrained(pre: Group, scratch: Group, fractions: Sequence[float]) -> PairSummary:
    """Probability of improvement of a pretrained group over a from-scratch group.

    Args:
        pre: The pretrained group (its ES time is charged in its clocks).
        scratch: The from-scratch group of the same algorithm.
        fractions: Threshold fractions for the time comparisons.

    Returns:
        P(pretrained better) for the final return and for time-to-threshold, with CIs.
    """

    def poi(x: list[float], y: list[float], lower: bool, metric: str) -> stats.Estimate:
        return stats.probability_of_improvement_ci(
            x,
            y,
            lower_is_better=lower,
            n_resamples=N_RESAMPLES,
            rng=stable_seed(pre.label, scratch.label, metric),
        )

    def times(f: float, attr: str) -> stats.Estimate:
        x, y = _censored(pre.runs, f, attr), _censored(scratch.runs, f, attr)
        return poi(x, y, True, f"{attr}@{f!r}")

    final = poi(
        [r.final.final_return_mean for r in pre.runs],
        [r.final.final_return_mean for r in scratch.runs],
        False,
        "final_return",
    )
    return PairSummary(
        pre.label,
        scratch.label,
        final,
        {f: times(f, "seconds") for f in fractions},
        {f: times(f, "steps") for f in fractions},
    )


def robustness(summaries: Sequence[GroupSummary], fraction: float) -> list[Robustness]:
    """Summarise each entry's grid: configurations that reach the threshold, time spread.

    The counts and the spread come from :func:`es_bench.protocols.metrics.grid_robustness`
    (the same numbers ``es-bench run`` prints); the final-return range from the summaries.

    Args:
        summaries: Summaries of every group (entries without a grid are skipped).
        fraction: The threshold fraction.

    Returns:
        One row per entry with more than one grid point, in protocol order.
    """
    by_entry: dict[str, list[GroupSummary]] = {}
    for s in summaries:
        if s.group.runs:
            by_entry.setdefault(s.group.entry, []).append(s)
    rows = []
    for entry, members in by_entry.items():
        if len(members) < 2:
            continue
        records = {
            m.group.grid_index: [r.thresholds[fraction] for r in m.group.runs if fraction in r.thresholds]
            for m in members
        }
        grid = grid_robustness(records)
        medians = [m for m in grid.median_seconds.values() if math.isfinite(m)]
        finals = [m.final_return.value for m in members]
        rows.append(
            Robustness(
                entry=entry,
                fraction=fraction,
                n_configs=grid.n_configs,
                n_reached=grid.n_reaching,
                n_runs_reached=sum(t.reached for recs in records.values() for t in recs),
                n_runs=sum(len(recs) for recs in records.values()),
                min_median=min(medians, default=math.inf),
                max_median=max(medians, default=math.inf),
                spread=grid.spread_seconds,
                final_return_spread=(min(finals), max(finals)),
            )
        )
    return rows
