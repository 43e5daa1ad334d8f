"""Optuna searches: the trials of each entry with a ``search:``, run one after another into the store.

A trial is a run configuration like a grid point: the entry with the trial's values applied at
their dotted paths (:func:`~es_bench.protocols.study.plan.trial_runs`), run on the search's seeds,
recorded in the run directory's store with ``grid_index`` = the trial number and the number (and
the search's hash) in each run's configuration. Its objective is the median over its seeds of
:func:`~es_bench.protocols.results.metrics.run_objective`; a trial with a failed run is told to
Optuna as failed (``TrialState.FAIL``), and its failed runs are redone on a rerun, as every failed
run is.

Trials are sequential (each asks the sampler after the ones before it are told); a trial's seeds
run in parallel on the executor. Each trial's sampler is seeded from the search's ``seed`` and the
trial number, so the values asked depend only on the seed and the earlier trials' results.
Resume: on a rerun, the trials already in the store are read back in order and told to the
study (``optuna.trial.create_trial`` and ``study.add_trial``, their unfinished runs run first),
and only then are new ones asked for: a search killed after ``k`` trials asks the same trial
``k`` as one never interrupted.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from es_bench.errors import ConfigError
from es_bench.protocols.execution.run_records import run_record
from es_bench.protocols.execution.single_run import RunOutcome
from es_bench.protocols.results.metrics import run_objective
from es_bench.protocols.store import RunRecord, Store
from es_bench.protocols.study.plan import RunSpec, trial_runs
from es_bench.protocols.study.schema import (
    SEARCH_OBJECTIVES,
    TPE_STARTUP_TRIALS,
    AlgorithmEntry,
    Protocol,
    Search,
    SearchParam,
)

INSTALL_HINT = 'pip install "es-bench[optuna]"'

EventFn = Callable[[dict[str, Any]], None]


def import_optuna() -> Any:
    """Optuna (an optional dependency), with its per-trial log lines turned off.

    Raises:
        ConfigError: If Optuna is not installed, naming the install command.
    """
    try:
        import optuna
    except ImportError:
        raise ConfigError(f"a search: needs Optuna, which is not installed; {INSTALL_HINT}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def distribution(optuna: Any, param: SearchParam) -> Any:
    """The Optuna distribution of one searched value."""
    if param.choices is not None:
        return optuna.distributions.CategoricalDistribution(param.choices)
    if param.is_int:
        return optuna.distributions.IntDistribution(
            int(param.low), int(param.high), log=param.log, step=int(param.step or 1)  # type: ignore[arg-type]
        )
    return optuna.distributions.FloatDistribution(
        float(param.low), float(param.high), log=param.log, step=param.step  # type: ignore[arg-type]
    )


def trial_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number`` of a search seeded with ``seed`` (NumPy's SeedSequence)."""
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


def make_sampler(optuna: Any, search: Search, number: int) -> Any:
    """The sampler that asks trial ``number``: TPE or random, seeded by :func:`trial_seed`."""
    seed = trial_seed(search.seed, number)
    if search.sampler == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    startup = TPE_STARTUP_TRIALS if search.startup_trials is None else search.startup_trials
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=startup)


def objective_fraction(protocol: Protocol, search: Search) -> float | None:
    """The threshold fraction of a ``steps_to_threshold`` search (default: the protocol's lowest)."""
    if search.objective != "steps_to_threshold":
        return None
    return search.fraction if search.fraction is not None else min(protocol.threshold.fractions)


class SearchPlan:
    """The searches of a protocol and the trials its store already holds.

    Args:
        protocol: The checked protocol.
        thresholds: Its resolved thresholds.
        store: The run directory's store (read here; written by :meth:`run`).
        selected: The entries to run (``--only``); the others' stored trials still count as
            this study's runs.

    Attributes:
        stored_ids: Run ids of the stored trials that belong to these searches as they are now
            (the same entry, search, seeds and values): the runs a grown study must keep.
        total: Runs of the selected searches (trials x seeds).
        done: Of those, the runs already finished.

    Raises:
        ConfigError: If a search is selected and Optuna is not installed.
    """

    def __init__(
        self,
        protocol: Protocol,
        thresholds: tuple[tuple[float, float], ...],
        store: Store,
        selected: set[str] | None = None,
    ) -> None:
        self.protocol = protocol
        self.thresholds = thresholds
        self.store = store
        searches = {n: e for n, e in protocol.algorithms.items() if e.search is not None}
        self.names = [n for n in searches if selected is None or n in selected]
        self._optuna = import_optuna() if self.names else None  # before any run: fail fast
        self._stored: dict[str, dict[int, dict[str, Any]]] = {n: {} for n in searches}
        self.stored_ids: set[str] = set()
        checked: dict[tuple[str, int, str], set[str]] = {}
        finished: set[str] = set()
        for r in store.runs():
            number = _trial_number(r)
            if r.entry not in searches or number is None:
                continue
            key = (r.entry, number, repr(sorted(r.grid_point.items())))
            if key not in checked:
                checked[key] = {s.run_id for s in self._specs(r.entry, number, r.grid_point)}
            if r.run_id in checked[key]:
                self.stored_ids.add(r.run_id)
                self._stored[r.entry].setdefault(number, dict(r.grid_point))
                if r.status == "finished":
                    finished.add(r.run_id)
        self.total = 0
        self.done = 0
        for name in self.names:
            search = searches[name].search
            assert search is not None
            self.total += search.trials * len(search.seeds or protocol.seeds)
            for number, point in self._stored[name].items():
                if number < search.trials:
                    self.done += sum(s.run_id in finished for s in self._specs(name, number, point))

    def _specs(self, name: str, number: int, point: Mapping[str, Any]) -> list[RunSpec]:
        """A stored trial's runs as the search makes them now ([] if its values no longer fit)."""
        try:
            return trial_runs(self.protocol, name, number, dict(point), self.thresholds)
        except Exception:  # a stored value this entry no longer takes: not one of its trials
            return []

    def run(
        self, executor: Any, run_dir: str | Path, session_id: int | None, on_event: EventFn | None = None
    ) -> Iterator[RunOutcome]:
        """Run every selected search (entries in protocol order) and yield each run's outcome."""
        for name in self.names:
            yield from self._search(self._optuna, name, executor, run_dir, session_id, on_event)

    def _search(
        self,
        optuna: Any,
        name: str,
        executor: Any,
        run_dir: str | Path,
        session_id: int | None,
        on_event: EventFn | None,
    ) -> Iterator[RunOutcome]:
        entry: AlgorithmEntry = self.protocol.algorithms[name]
        search = entry.search
        assert search is not None
        dists = {key: distribution(optuna, param) for key, param in search.params.items()}
        direction = SEARCH_OBJECTIVES[search.objective]
        study = optuna.create_study(
            study_name=name, direction=direction, sampler=make_sampler(optuna, search, 0)
        )
        stored = self._stored[name]
        for number in range(search.trials):
            asked = None
            point = stored.get(number)
            if point is None:
                study.sampler = make_sampler(optuna, search, number)
                asked = study.ask(dists)
                point = dict(asked.params)
            point = {key: point[key] for key in search.params if key in point}
            specs = trial_runs(self.protocol, name, number, point, self.thresholds)
            self.store.register_runs(run_record(s) for s in specs)
            finished = {r.run_id for r in self.store.runs(status="finished", entry=name)}
            todo = [s for s in specs if s.run_id not in finished]
            yield from executor.run(todo, run_dir, session_id, on_event)
            value = self.trial_value(search, specs)
            state = optuna.trial.TrialState.COMPLETE if value is not None else optuna.trial.TrialState.FAIL
            if asked is not None:
                study.tell(asked, value, state=state)
            else:  # read back from the store: told as it was
                study.add_trial(
                    optuna.trial.create_trial(params=point, distributions=dists, value=value, state=state)
                )

    def trial_value(self, search: Search, specs: Sequence[RunSpec]) -> float | None:
        """The median over a trial's seeds of its runs' objective; None if a run is not finished."""
        fraction = objective_fraction(self.protocol, search)
        values = []
        for spec in specs:
            final = self.store.final_metrics(spec.run_id).get(spec.run_id)
            if final is None:
                return None
            value = run_objective(
                search.objective,
                final,
                self.store.thresholds(spec.run_id).get(spec.run_id, []),
                fraction,
                search.censored_penalty,
            )
            if not math.isfinite(value):
                return None
            values.append(value)
        return float(statistics.median(values)) if values else None


def _trial_number(record: RunRecord) -> int | None:
    """The search trial a stored run belongs to (None: not a trial's run)."""
    trial = record.config.get("trial") if isinstance(record.config, Mapping) else None
    number = trial.get("number") if isinstance(trial, Mapping) else None
    return number if type(number) is int and number >= 0 else None
