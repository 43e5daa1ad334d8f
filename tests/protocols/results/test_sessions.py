"""Session summaries: how long a store took, on what, and with which command."""

from __future__ import annotations

import json
import sqlite3

from support.synthetic_store import PROVENANCE, build

from es_bench.protocols.results.loading import load_results
from es_bench.protocols.results.sessions import session_summaries, session_table_rows


def _second_session(run_dir, *, closed: bool) -> None:
    """Session 2 (another commit, no end recorded unless ``closed``) reran the es_dqn runs."""
    provenance = json.loads(json.dumps(PROVENANCE))
    provenance["git"]["commit"] = "fedcba987654"
    con = sqlite3.connect(run_dir / "store.sqlite")
    with con:
        con.execute("UPDATE sessions SET started_at = 1000, finished_at = 4600 WHERE session_id = 1")
        con.execute(
            "INSERT INTO sessions(session_id, started_at, finished_at, command, provenance) "
            "VALUES (2, 10000, ?, ?, ?)",
            (17200 if closed else None, f"es-bench run p.yaml --out {run_dir} --rerun contended",
             json.dumps(provenance)),
        )
        con.execute("UPDATE runs SET session_id = 2, finished_at = 10000 + 900 * seed WHERE entry = 'es_dqn'")
    con.close()


def test_each_session_with_finished_runs_is_summarized(tmp_path):
    run_dir = build(tmp_path / "runs" / "one", name="one")
    _second_session(run_dir, closed=False)
    results = load_results(run_dir)
    first, second = session_summaries(results, "runs/one")
    es_dqn = next(g for g in results.groups if g.entry == "es_dqn")
    n_all = sum(len(g.runs) for g in results.groups)
    assert (first.session_id, first.runs_finished, first.closed) == (1, n_all - len(es_dqn.runs), True)
    assert first.hours == 1.0 and first.commit == "0123456789ab"
    # unclosed: its wall time runs to its last finished run (seed 3: 10000 + 2700)
    assert (second.session_id, second.runs_finished, second.closed) == (2, len(es_dqn.runs), False)
    assert second.hours == 2700 / 3600 and second.commit == "fedcba987654"
    assert second.command == "es-bench run p.yaml --out runs/one --rerun contended"
    assert second.cpu_hours == sum(r.final.cpu_seconds for r in es_dqn.runs) / 3600
    rows = session_table_rows([first, second], "one")
    assert rows[0][:5] == ["`one`", "1", "1970-01-01 00:16 UTC", "1 h", str(first.runs_finished)]
    assert rows[1][3] == "0.75 h (unclosed)"


def test_closed_session_uses_its_recorded_end_and_idle_sessions_are_left_out(tmp_path):
    run_dir = build(tmp_path / "runs" / "one", name="one")
    _second_session(run_dir, closed=True)
    con = sqlite3.connect(run_dir / "store.sqlite")
    with con:  # a session that finished no run (e.g. stopped at once)
        con.execute(
            "INSERT INTO sessions(session_id, started_at, finished_at, command, provenance) "
            "VALUES (3, 20000, 20001, 'es-bench run p.yaml', ?)",
            (json.dumps(PROVENANCE),),
        )
    con.close()
    summaries = session_summaries(load_results(run_dir), "runs/one")
    assert [s.session_id for s in summaries] == [1, 2]
    assert summaries[1].closed and summaries[1].hours == 2.0
