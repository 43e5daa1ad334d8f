"""``es-bench export RUN_DIR (--csv | --json) [--out FILE] [--runs]``: read-only tables of results."""

from __future__ import annotations

import csv
import io
import json
import sqlite3

import pytest
from support import synthetic_store

from es_bench.cli import main
from es_bench.protocols.store import CurvePoint, RunRecord, Store


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return synthetic_store.build(tmp_path_factory.mktemp("synthetic") / "run")


def _export(capsys, *args):
    code = main(["export", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def _snapshot(path):
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


def test_csv_per_evaluation_on_stdout(run_dir, capsys):
    code, out, err = _export(capsys, run_dir, "--csv")
    assert code == 0 and err == ""
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 16 * 11
    row = next(r for r in rows if r["label"] == "es_dqn seed=1" and r["eval_index"] == "1")
    assert {
        k: row[k]
        for k in (
            "entry",
            "algo",
            "grid.sigma",
            "pretrain_from",
            "phase",
            "timesteps",
            "seconds",
            "return_mean",
            "returns",
        )
    } == {
        "entry": "es_dqn",
        "algo": "DQN",
        "grid.sigma": "",
        "pretrain_from": "es",
        "phase": "pretrain",
        "timesteps": "10000",
        "seconds": "10.0",
        "return_mean": "1.0",
        "returns": "[0.5,1.5]",
    }
    assert next(r for r in rows if r["label"] == "es seed=3")["grid.sigma"] == "0.01"


def test_json_per_run_into_a_file(run_dir, tmp_path, capsys):
    dest = tmp_path / "runs.json"
    code, out, _ = _export(capsys, run_dir, "--json", "--runs", "--out", dest)
    assert code == 0 and out == f"export: {dest} (17 rows, one per run)\n"
    records = json.loads(dest.read_text())
    assert len(records) == 17
    es = [r for r in records if r["entry"] == "es" and r["grid.sigma"] == 0.1]
    assert [(r["seed"], r["final_return_mean"], r["reached_0.25"], r["seconds_to_0.25"]) for r in es] == [
        (0, 0.0, False, None),
        (1, 1.0, False, None),
        (2, 2.0, False, None),
        (3, 30.0, True, 20.0),
    ]
    failed = records[-1]
    assert (failed["label"], failed["status"], failed["error"], failed["timesteps"]) == (
        "dqn seed=4",
        "failed",
        "RuntimeError: boom",
        None,
    )
    code, stdout_text, _ = _export(capsys, run_dir, "--json", "--runs")
    assert code == 0 and stdout_text == dest.read_text()


def test_export_changes_nothing_in_the_run_directory(run_dir, tmp_path, capsys):
    before = _snapshot(run_dir)
    assert _export(capsys, run_dir, "--csv", "--runs")[0] == 0
    assert _export(capsys, run_dir, "--json", "--out", tmp_path / "e.json")[0] == 0
    assert _snapshot(run_dir) == before


def test_a_study_still_running_is_exported(tmp_path, capsys):
    run_dir = synthetic_store.build(tmp_path / "live")
    with Store(run_dir) as writer:  # a live writer: its WAL is beside the store
        writer.register_runs([RunRecord("live-1", "dqn seed=7", "dqn", "DQN", 7, 0, {}, None, {"s": 7})])
        attempt = writer.claim_run("live-1", None)
        writer.add_eval(
            "live-1",
            attempt,
            CurvePoint("live-1", 0, "train", 0, 0.0, 0.0, 0.0, -1.0, 0.0, 2, 7.0, (-1.0, -1.0)),
        )
        assert (run_dir / "store.sqlite-wal").exists()
        code, out, _ = _export(capsys, run_dir, "--json")
    assert code == 0
    live = [r for r in json.loads(out) if r["run_id"] == "live-1"]
    assert [(r["status"], r["eval_index"], r["return_mean"]) for r in live] == [("running", 0, -1.0)]


def _foreign(path):
    path.mkdir()
    conn = sqlite3.connect(path / "store.sqlite")
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    return path


def _garbage(path):
    path.mkdir()
    (path / "store.sqlite").write_bytes(b"this is no database" * 100)
    return path


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda p: p / "missing", "no results store (store.sqlite) in this directory"),
        (lambda p: (p / "empty").mkdir() or p / "empty", "no results store (store.sqlite) in this directory"),
        (lambda p: _foreign(p / "foreign"), "not an es_bench results store (no schema_version)"),
        (lambda p: _garbage(p / "garbage"), "not an SQLite database, so not an es_bench results store"),
    ],
    ids=["missing", "no-store", "foreign", "damaged"],
)
def test_a_bad_run_dir_is_one_line_exit_2(tmp_path, capsys, make, expected):
    code, out, err = _export(capsys, make(tmp_path), "--csv")
    assert code == 2 and out == ""
    assert err.startswith("es-bench: error: ") and expected in err and err.count("\n") == 1


def test_bad_out_is_one_line_exit_2(run_dir, tmp_path, capsys):
    code, _, err = _export(capsys, run_dir, "--csv", "--out", tmp_path)
    assert code == 2
    assert (
        err == f"es-bench: error: --out: {tmp_path} is a directory; give a file in it, e.g. --out "
        f"{tmp_path / 'results.csv'}\n"
    )
    code, _, err = _export(capsys, run_dir, "--csv", "--out", tmp_path / "no" / "x.csv")
    assert code == 2 and f"the directory {tmp_path / 'no'} does not exist" in err
    before = _snapshot(run_dir)
    code, _, err = _export(capsys, run_dir, "--json", "--out", run_dir / "store.sqlite")
    assert code == 2 and "is the results store of" in err
    assert _snapshot(run_dir) == before


def test_a_format_is_required(run_dir, capsys):
    code, _, err = _export(capsys, run_dir)
    assert code == 2 and "one of the arguments --csv --json is required" in err
