"""A store's results as flat tables: one row per evaluation, or one row per run.

:func:`eval_table` and :func:`run_table` read a store through its read API and return the
columns and the rows (plain dicts of plain values), in protocol order; :func:`to_dataframe`
makes a pandas DataFrame of either (``Store.to_dataframe``). pandas is not a dependency of
es_bench: it is imported only here, when asked for.

Every row starts with the run's identity: ``run_id``, ``label``, ``entry``, ``algo``,
``env_id``, ``seed``, ``grid_index``, one ``grid.<key>`` column per grid key of the study
(None for runs without that key), ``pretrain_from``, ``status`` and ``attempts``. A row per
evaluation adds the fields of :class:`~.records.CurvePoint`; a row per run adds those of
:class:`~.records.FinalMetrics` (None until the run finished), ``error``, and per threshold
fraction ``F`` (written ``f"{F:g}"``): ``threshold_F`` (the return), ``reached_F``, and
``steps_to_F``, ``seconds_to_F``, ``cpu_seconds_to_F`` at the first evaluation that reached it
(None when it was not reached: the run's totals, its censoring times, are in ``timesteps``,
``seconds`` and ``cpu_seconds``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol

from es_bench.errors import MissingDependencyError, bad_value
from es_bench.protocols.store.records import CurvePoint, FinalMetrics, RunRecord, ThresholdRecord

if TYPE_CHECKING:  # pragma: no cover
    import pandas

__all__ = [
    "IDENTITY_COLUMNS",
    "StoreReader",
    "Table",
    "eval_table",
    "fraction_key",
    "run_table",
    "table",
    "to_dataframe",
]

IDENTITY_COLUMNS = ("run_id", "label", "entry", "algo", "env_id", "seed", "grid_index")
"""The first columns of every row; the ``grid.<key>`` columns and the run's state follow."""

_STATE_COLUMNS = ("pretrain_from", "status", "attempts")
_EVAL_COLUMNS = tuple(f.name for f in dataclasses.fields(CurvePoint) if f.name != "run_id")
_FINAL_COLUMNS = tuple(f.name for f in dataclasses.fields(FinalMetrics) if f.name != "run_id")
_THRESHOLD_CLOCKS = (("steps", "steps"), ("seconds", "seconds"), ("cpu_seconds", "cpu_seconds"))


class StoreReader(Protocol):
    """The part of :class:`~.database.Store`'s read API the tables read."""

    def runs(self) -> list[RunRecord]:
        """Runs in protocol order."""

    def curves(self) -> dict[str, list[CurvePoint]]:
        """Learning curves by run id."""

    def final_metrics(self) -> dict[str, FinalMetrics]:
        """Final metrics of finished runs by run id."""

    def thresholds(self) -> dict[str, list[ThresholdRecord]]:
        """Threshold records of finished runs by run id."""

    def protocol_config(self) -> dict[str, Any]:
        """The resolved protocol."""


@dataclasses.dataclass(frozen=True)
class Table:
    """Rows of equal columns.

    Attributes:
        columns: The column names, in order.
        rows: One dict per row, with every column as a key.
    """

    columns: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]


def fraction_key(fraction: float) -> str:
    """The text of a threshold fraction in column names: ``0.25`` -> ``"0.25"``, ``1.0`` -> ``"1"``."""
    return f"{fraction:g}"


def _grid_keys(runs: Sequence[RunRecord]) -> list[str]:
    """Every grid key of the runs, in order of first appearance."""
    keys: dict[str, None] = {}
    for r in runs:
        keys.update(dict.fromkeys(r.grid_point))
    return list(keys)


def _protocol_env_id(protocol: Mapping[str, Any]) -> str | None:
    env = protocol.get("env")
    if isinstance(env, Mapping) and isinstance(env.get("id"), str):
        return env["id"]
    return None


def _identity(run: RunRecord, grid_keys: Sequence[str], env_id: str | None) -> dict[str, Any]:
    """The identity columns of a run's rows."""
    config_env = run.config.get("env_id")
    row: dict[str, Any] = {
        "run_id": run.run_id,
        "label": run.label,
        "entry": run.entry,
        "algo": run.algo,
        "env_id": config_env if isinstance(config_env, str) else env_id,
        "seed": run.seed,
        "grid_index": run.grid_index,
    }
    for key in grid_keys:
        row[f"grid.{key}"] = run.grid_point.get(key)
    row.update(pretrain_from=run.pretrain_from, status=run.status, attempts=run.attempts)
    return row


def _head_columns(grid_keys: Sequence[str]) -> tuple[str, ...]:
    return (*IDENTITY_COLUMNS, *(f"grid.{k}" for k in grid_keys), *_STATE_COLUMNS)


def eval_table(store: StoreReader) -> Table:
    """One row per evaluation of every run (runs in protocol order, evaluations in order).

    A run without evaluations yet (pending) has no row; a running run has its evaluations so far.

    Args:
        store: An open store (read-only is enough).

    Returns:
        The table (see the module docstring for its columns).
    """
    runs = store.runs()
    grid_keys = _grid_keys(runs)
    env_id = _protocol_env_id(store.protocol_config())
    curves = store.curves()
    rows = []
    for run in runs:
        head = _identity(run, grid_keys, env_id)
        for point in curves.get(run.run_id, []):
            rows.append({**head, **{c: _plain(getattr(point, c)) for c in _EVAL_COLUMNS}})
    return Table((*_head_columns(grid_keys), *_EVAL_COLUMNS), tuple(rows))


def _fractions(
    store: StoreReader, thresholds: Mapping[str, Sequence[ThresholdRecord]]
) -> dict[float, float | None]:
    """Every threshold fraction, ascending, with its return: the protocol's and the recorded ones."""
    found: dict[float, float | None] = {}
    resolved = store.protocol_config().get("resolved_thresholds") or []
    for pair in resolved:
        if isinstance(pair, Sequence) and len(pair) == 2:
            found[float(pair[0])] = float(pair[1])
    for records in thresholds.values():
        for t in records:
            if found.get(t.fraction) is None:
                found[t.fraction] = t.threshold
    return dict(sorted(found.items()))


def _threshold_cells(fraction: float, value: float | None, record: ThresholdRecord | None) -> dict[str, Any]:
    key = fraction_key(fraction)
    reached = None if record is None else record.reached
    cells: dict[str, Any] = {
        f"threshold_{key}": value if record is None else record.threshold,
        f"reached_{key}": reached,
    }
    for name, attribute in _THRESHOLD_CLOCKS:
        cells[f"{name}_to_{key}"] = getattr(record, attribute) if reached else None
    return cells


def _threshold_columns(fraction: float) -> tuple[str, ...]:
    key = fraction_key(fraction)
    return (f"threshold_{key}", f"reached_{key}", *(f"{n}_to_{key}" for n, _ in _THRESHOLD_CLOCKS))


def run_table(store: StoreReader) -> Table:
    """One row per run (protocol order): its identity, final metrics and threshold crossings.

    Runs that have not finished are there too, their final metrics and crossings None.

    Args:
        store: An open store (read-only is enough).

    Returns:
        The table (see the module docstring for its columns).
    """
    runs = store.runs()
    grid_keys = _grid_keys(runs)
    env_id = _protocol_env_id(store.protocol_config())
    finals = store.final_metrics()
    thresholds = store.thresholds()
    fractions = _fractions(store, thresholds)
    rows = []
    for run in runs:
        final = finals.get(run.run_id)
        row = _identity(run, grid_keys, env_id)
        row.update({c: None if final is None else getattr(final, c) for c in _FINAL_COLUMNS})
        row["error"] = run.error.splitlines()[0] if run.error else None
        by_fraction = {t.fraction: t for t in thresholds.get(run.run_id, [])}
        for fraction, value in fractions.items():
            row.update(_threshold_cells(fraction, value, by_fraction.get(fraction)))
        rows.append(row)
    columns = (
        *_head_columns(grid_keys),
        *_FINAL_COLUMNS,
        "error",
        *(c for f in fractions for c in _threshold_columns(f)),
    )
    return Table(columns, tuple(rows))


def table(store: StoreReader, per: str = "eval") -> Table:
    """:func:`eval_table` (``per="eval"``) or :func:`run_table` (``per="run"``).

    Raises:
        ConfigError: If ``per`` is neither.
    """
    if per == "eval":
        return eval_table(store)
    if per == "run":
        return run_table(store)
    raise bad_value("per", per, "use 'eval' (one row per evaluation) or 'run' (one row per run)")


def to_dataframe(store: StoreReader, per: str = "eval") -> pandas.DataFrame:
    """The table of ``per`` (see :func:`table`) as a pandas DataFrame, its columns in order.

    Raises:
        MissingDependencyError: If pandas is not installed.
        ConfigError: If ``per`` is neither ``"eval"`` nor ``"run"``.
    """
    data = table(store, per)
    try:
        import pandas
    except ImportError:
        raise MissingDependencyError(
            "Store.to_dataframe needs pandas, which is not installed; install it with: pip install pandas"
        ) from None
    return pandas.DataFrame(list(data.rows), columns=list(data.columns))


def _plain(value: Any) -> Any:
    """Tuples as lists (a curve point's episode returns), so every table cell is JSON data."""
    return list(value) if isinstance(value, tuple) else value
