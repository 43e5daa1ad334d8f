"""Hyperparameter importance: which grid or search keys drive an entry's results (``es-bench importance``).

For each entry with a ``grid:`` or a ``search:``, the finished configurations (grid points or
trials, :func:`~es_bench.protocols.results.loading.load_results`'s groups) become one in-memory
Optuna study: one trial per configuration, its value the **median over the configuration's
seeds** of :func:`~es_bench.protocols.results.metrics.run_objective` (env steps to a threshold,
a censored run counting as ``1 + censored_penalty`` times the steps it trained; or the final
return). Optuna's fANOVA (``FanovaImportanceEvaluator``, seeded) then ranks the keys by the
share of the objective's variance across configurations that each explains on its own.

The keys' distributions: a search's are its ``search.params`` (as the sampler drew from them);
a grid key's values are its *levels*, numbers by rank (``0, 1, 2`` for ``[2.5e-4, 5e-4, 1e-3]``,
so each grid value weighs the same whatever its spacing) and other values as categories. A key
with one value is listed as constant, not ranked. The spread of the per-configuration medians
(min / median / max) is printed beside the ranking: how much the entry's result moves over its
grid or search at all, which is what "more sensitive to its hyperparameters" means.

The store is opened read-only. Optuna and scikit-learn (fANOVA's random forest) are optional:
``pip install "es-bench[optuna]"``.
"""

from __future__ import annotations

import math
import statistics
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from es_bench.errors import ConfigError
from es_bench.protocols.results.formatting import format_fraction, format_number, text_table
from es_bench.protocols.results.loading import Group, dig, load_results
from es_bench.protocols.results.metrics import CENSORED_PENALTY, run_objective

INSTALL_HINT = 'pip install "es-bench[optuna]"'
OBJECTIVES = ("steps_to_threshold", "final_return")
DEFAULT_FRACTION = 0.25


@dataclass(frozen=True)
class Configuration:
    """One grid point or trial: its values and the median of its seeds' objective.

    Attributes:
        values: The grid or trial values, by key.
        value: The median over the finished seeds of the run objective.
        seeds: Finished seeds.
        censored: Finished seeds that never reached the threshold (``steps_to_threshold``).
    """

    values: Mapping[str, Any]
    value: float
    seeds: int
    censored: int = 0


@dataclass(frozen=True)
class EntryImportance:
    """The importance ranking of one entry.

    Attributes:
        entry: The entry's name.
        algo: Its algorithm.
        source: ``"grid"`` or ``"search"``.
        configurations: Its finished configurations.
        importances: ``(key, importance)``, most important first (they sum to 1; all 0 when
            every configuration has the same objective).
        constant: Keys with a single value across the configurations (not ranked).
        censored_penalty: The penalty its censored runs were counted with (its search's, or
            :data:`~es_bench.protocols.results.metrics.CENSORED_PENALTY`).
    """

    entry: str
    algo: str
    source: str
    configurations: Sequence[Configuration]
    importances: Sequence[tuple[str, float]]
    constant: Sequence[str] = field(default_factory=tuple)
    censored_penalty: float = CENSORED_PENALTY

    def spread(self) -> tuple[float, float, float]:
        """``(min, median, max)`` of the per-configuration medians."""
        values = [c.value for c in self.configurations]
        return min(values), float(statistics.median(values)), max(values)


@dataclass(frozen=True)
class ImportanceReport:
    """``es-bench importance``'s result for one run directory."""

    run_dir: str
    protocol_name: str
    objective: str
    fraction: float | None
    seed: int
    entries: Sequence[EntryImportance]
    skipped: Sequence[tuple[str, str]] = field(default_factory=tuple)


def _import_optuna() -> Any:
    try:
        import optuna
        import sklearn  # noqa: F401  (fANOVA's random forest)
    except ImportError as exc:
        raise ConfigError(
            f"es-bench importance needs Optuna and scikit-learn ({exc.name} is not installed); {INSTALL_HINT}"
        ) from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def _search_distribution(optuna: Any, spec: Mapping[str, Any]) -> Any:
    """The Optuna distribution of a stored ``search.params`` entry (as the search sampled it)."""
    dists = optuna.distributions
    if spec.get("choices") is not None:
        return dists.CategoricalDistribution(spec["choices"])
    low, high, step, log = spec["low"], spec["high"], spec.get("step"), bool(spec.get("log"))
    if all(type(v) is int for v in (low, high)) and (step is None or type(step) is int):
        return dists.IntDistribution(low, high, log=log, step=step or 1)
    return dists.FloatDistribution(float(low), float(high), log=log, step=step)


def _is_number(value: Any) -> bool:
    return type(value) in (int, float)


def _levels(values: list[Any]) -> list[Any]:
    """A grid key's distinct values: numbers ascending, others in order of appearance."""
    distinct: list[Any] = []
    for v in values:
        if not any(v == d and type(v) is type(d) for d in distinct):
            distinct.append(v)
    if all(_is_number(v) for v in distinct):
        return sorted(distinct)
    return distinct


def _level(levels: list[Any], value: Any) -> int:
    return next(i for i, v in enumerate(levels) if v == value and type(v) is type(value))


def _reached(thresholds: Sequence[Any], fraction: float | None) -> bool:
    return any(t.reached for t in thresholds if fraction is not None and math.isclose(t.fraction, fraction))


def _configurations(
    groups: Sequence[Group], objective: str, fraction: float | None, penalty: float
) -> list[Configuration]:
    out = []
    for g in groups:
        values, censored = [], 0
        for run in g.runs:
            thresholds = list(run.thresholds.values())
            value = run_objective(objective, run.final, thresholds, fraction, penalty)
            if math.isfinite(value):
                values.append(value)
                censored += objective == "steps_to_threshold" and not _reached(thresholds, fraction)
        if values:
            median = float(statistics.median(values))
            out.append(Configuration(dict(g.grid_point), median, len(values), censored))
    return out


def _rank(
    optuna: Any, configs: Sequence[Configuration], search: Mapping[str, Any] | None, seed: int
) -> tuple[list[tuple[str, float]], list[str]]:
    """The fANOVA importances of the varying keys (ties by name), and the constant keys."""
    keys = sorted({k for c in configs for k in c.values})
    dists: dict[str, Any] = {}
    encode: dict[str, Any] = {}
    constant = []
    for key in keys:
        seen = [c.values.get(key) for c in configs]
        levels = _levels(seen)
        if len(levels) < 2:
            constant.append(key)
            continue
        spec = dig(search, "params", key) if search is not None else None
        if isinstance(spec, Mapping):
            dists[key] = _search_distribution(optuna, spec)
            encode[key] = lambda v: v
        elif all(_is_number(v) for v in levels):
            dists[key] = optuna.distributions.IntDistribution(0, len(levels) - 1)
            encode[key] = lambda v, levels=levels: _level(levels, v)
        else:
            dists[key] = optuna.distributions.CategoricalDistribution(list(range(len(levels))))
            encode[key] = lambda v, levels=levels: _level(levels, v)
    if not dists:
        return [], constant
    if len({c.value for c in configs}) == 1:
        return [(key, 0.0) for key in dists], constant
    study = optuna.create_study()
    for c in configs:
        params = {key: encode[key](c.values.get(key)) for key in dists}
        study.add_trial(optuna.trial.create_trial(params=params, distributions=dists, value=c.value))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        found = optuna.importance.get_param_importances(
            study, evaluator=optuna.importance.FanovaImportanceEvaluator(seed=seed)
        )
    ranked = sorted(((k, float(v)) for k, v in found.items()), key=lambda kv: (-kv[1], keys.index(kv[0])))
    return ranked, constant


def _check_fraction(fractions: Sequence[float], fraction: float, run_dir: str) -> None:
    if not any(math.isclose(fraction, f) for f in fractions):
        known = ", ".join(f"{f:g}" for f in fractions) or "none"
        raise ConfigError(
            f"--fraction {fraction:g}: {run_dir} records the threshold fractions {known}; pick one of them"
        )


def importance(
    run_dir: str | Path,
    *,
    entry: str | None = None,
    objective: str = "steps_to_threshold",
    fraction: float = DEFAULT_FRACTION,
    seed: int = 0,
) -> ImportanceReport:
    """Rank each entry's grid or search keys by fANOVA importance (read-only on the store).

    Args:
        run_dir: An ``es-bench run`` directory (or its ``store.sqlite``).
        entry: Only this entry (default: every entry with a grid or search).
        objective: ``"steps_to_threshold"`` or ``"final_return"``.
        fraction: The threshold of ``steps_to_threshold``.
        seed: fANOVA's random-forest seed.

    Returns:
        The rankings, one per entry with at least 2 finished configurations.

    Raises:
        ConfigError: One line: not a store, an unknown entry or objective, a fraction the store
            does not record, an entry without a grid or search or with fewer than 2 finished
            configurations, Optuna or scikit-learn missing.
    """
    shown = str(run_dir)
    if objective not in OBJECTIVES:
        raise ConfigError(f"--objective {objective!r}: use one of {', '.join(OBJECTIVES)}")
    results = load_results(Path(run_dir))
    names = list(dict.fromkeys(g.entry for g in results.groups))
    if entry is not None and entry not in names:
        raise ConfigError(
            f"--entry {entry!r}: {shown} has no such entry; its entries are {', '.join(names) or 'none'}"
        )
    frac = fraction if objective == "steps_to_threshold" else None
    if frac is not None:
        _check_fraction(results.fractions, frac, shown)
    optuna = _import_optuna()
    ranked, skipped = [], []
    for name in [entry] if entry is not None else names:
        groups = [g for g in results.groups if g.entry == name]
        search = dig(results.protocol, "algorithms", name, "search")
        is_search = any(isinstance(dig(r.run.config, "trial"), Mapping) for g in groups for r in g.runs)
        if not any(g.grid_point for g in groups):
            skipped.append((name, "no grid or search, so one configuration"))
            continue
        stored_penalty = dig(search, "censored_penalty") if is_search else None
        penalty = CENSORED_PENALTY if stored_penalty is None else float(stored_penalty)
        configs = _configurations(groups, objective, frac, penalty)
        if len(configs) < 2:
            skipped.append((name, f"{len(configs)} finished configuration(s), and ranking needs 2 or more"))
            continue
        importances, constant = _rank(optuna, configs, search if is_search else None, seed)
        source = "search" if is_search else "grid"
        ranked.append(EntryImportance(name, groups[0].algo, source, configs, importances, constant, penalty))
    if entry is not None and skipped:
        fix = "finish more of its runs" if "finished" in skipped[0][1] else "give it a grid: or a search:"
        raise ConfigError(f"--entry {entry}: {entry} has {skipped[0][1]}; nothing to rank: {fix}")
    if not ranked:
        why = "; ".join(f"{n}: {w}" for n, w in skipped)
        raise ConfigError(
            f"{shown}: no entry to rank ({why}); importance needs an entry with a grid: or a search: "
            "and 2 or more finished configurations"
        )
    return ImportanceReport(shown, results.protocol_name, objective, frac, seed, ranked, skipped)


def _objective_text(report: ImportanceReport, penalties: set[float]) -> str:
    if report.objective == "final_return":
        return "final return, median over each configuration's seeds (higher is better)"
    times = " or ".join(f"{1 + p:g}x" for p in sorted(penalties))
    assert report.fraction is not None
    return (
        f"env steps to the {format_fraction(report.fraction)} threshold, median over each configuration's "
        f"seeds; a run that never reaches it counts as {times} the steps it trained (lower is better)"
    )


def _seeds_text(configs: Sequence[Configuration]) -> str:
    low, high = min(c.seeds for c in configs), max(c.seeds for c in configs)
    if low == high:
        return f"{low} seed{'s' if low != 1 else ''} each"
    return f"{low}-{high} seeds each"


def _range_text(objective: str, low: float, high: float) -> str:
    if objective == "final_return":
        return format_number(high - low)
    return f"{high / low:.3g}x" if low > 0 else "n/a"


def importance_text(report: ImportanceReport) -> str:
    """The rankings as text: a table per entry, then the objective's spread by entry."""
    penalties = {e.censored_penalty for e in report.entries}
    lines = [
        f"{report.protocol_name} ({report.run_dir}): hyperparameter importance by fANOVA "
        f"(Optuna, seed {report.seed})",
        f"objective: {_objective_text(report, penalties)}",
    ]
    for e in report.entries:
        what = "grid points" if e.source == "grid" else "search trials"
        seeds = _seeds_text(e.configurations)
        lines += ["", f"{e.entry} ({e.algo}): {len(e.configurations)} {what}, {seeds}"]
        rows = [(key, f"{value:.3f}") for key, value in e.importances]
        rows += [(key, "constant") for key in e.constant]
        lines.append(text_table(("parameter", "importance"), rows))
        if e.importances and all(v == 0.0 for _, v in e.importances):
            lines.append("(every configuration has the same objective: nothing to rank)")
    steps = report.objective == "steps_to_threshold"
    header: tuple[str, ...] = ("entry", "configurations", "min", "median", "max")
    header = (*header, "max/min" if steps else "max-min")
    if steps:
        header = (*header, "with a censored run")
    rows = []
    for e in report.entries:
        low, mid, high = e.spread()
        row = [e.entry, str(len(e.configurations)), *(format_number(v) for v in (low, mid, high))]
        row.append(_range_text(report.objective, low, high))
        if steps:
            row.append(f"{sum(c.censored > 0 for c in e.configurations)}/{len(e.configurations)}")
        rows.append(row)
    lines += ["", "objective across configurations (the per-configuration medians):"]
    lines.append(text_table(header, rows))
    for name, why in report.skipped:
        lines.append(f"not ranked: {name} (it has {why})")
    return "\n".join(lines)

