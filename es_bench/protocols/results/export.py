"""``es-bench export``: a run directory's results as CSV or JSON, read-only on its store.

The tables are those of :mod:`es_bench.protocols.store.tables` (one row per evaluation, or one
row per run with its final metrics and threshold crossings). CSV cells: empty for None,
``true``/``false``, lists and mappings as compact JSON, floats as Python writes them (the
shortest text that reads back the same). JSON is a list of records (one object per row, one
row per line); NaN and infinities, which JSON cannot hold, become ``null``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from es_bench.errors import ConfigError
from es_bench.protocols.store import STORE_COMPANIONS, Store, store_path, write_atomic
from es_bench.protocols.store.tables import Table, table

__all__ = ["FORMATS", "export_table", "json_safe", "table_csv", "table_json", "write_export"]

FORMATS = ("csv", "json")
"""The formats ``es-bench export`` writes."""


def export_table(run_dir: str | Path, per: str = "eval") -> Table:
    """Read a run directory's table through a read-only store (nothing on disk changes).

    Args:
        run_dir: The run directory (or its ``store.sqlite``), finished or still running.
        per: ``"eval"`` (one row per evaluation) or ``"run"`` (one row per run).

    Raises:
        StoreError: If there is no store there, or it is foreign or damaged.
    """
    with Store(run_dir, readonly=True) as store:
        return table(store, per)


def json_safe(value: Any) -> Any:
    """``value`` with NaN and infinite floats as None, at any depth (JSON cannot hold them)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple | dict):
        return json.dumps(json_safe(value), separators=(",", ":"), allow_nan=False)
    if isinstance(value, float):
        return repr(value)
    return str(value)


def table_csv(data: Table) -> str:
    """The table as CSV text, a header line first (see the module docstring for the cells)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(data.columns)
    for row in data.rows:
        writer.writerow([_csv_cell(row[c]) for c in data.columns])
    return buffer.getvalue()


def table_json(data: Table) -> str:
    """The table as a JSON list of records (its keys in column order), one record per line."""
    lines = [json.dumps({c: json_safe(row[c]) for c in data.columns}, allow_nan=False) for row in data.rows]
    return "[\n" + ",\n".join(lines) + "\n]\n" if lines else "[]\n"


def write_export(path: str | Path, text: str, run_dir: str | Path) -> Path:
    """Write an export file atomically (a reader never sees half of it).

    Args:
        path: The file to write (replaced if it exists).
        text: Its contents.
        run_dir: The run directory exported: its store is never overwritten.

    Raises:
        ConfigError: If ``path`` is a directory, its directory does not exist, or it is the
            store itself.
    """
    out = Path(path)
    if not str(path).strip():
        raise ConfigError(f"--out: got {str(path)!r}, an empty path; give a file, e.g. --out results.csv")
    if out.is_dir():
        raise ConfigError(f"--out: {out} is a directory; give a file in it, e.g. --out {out / 'results.csv'}")
    if not out.parent.is_dir():
        raise ConfigError(f"--out: the directory {out.parent} does not exist; create it or give another path")
    store = store_path(run_dir).resolve()
    if out.resolve() in {Path(str(store) + suffix) for suffix in ("", *STORE_COMPANIONS)}:
        raise ConfigError(f"--out: {out} is the results store of {run_dir}; give another file")
    return write_atomic(out, text)
