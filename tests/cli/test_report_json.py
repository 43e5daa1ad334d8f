"""``es-bench report RUN_DIR --json``: the summary numbers as JSON, nothing written."""

from __future__ import annotations

import json

import pytest
from support import synthetic_store

from es_bench.cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    return synthetic_store.build(tmp_path_factory.mktemp("synthetic") / "run")


def _report(run_dir, capsys):
    before = sorted(p.name for p in run_dir.rglob("*"))
    assert main(["report", str(run_dir), "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and sorted(p.name for p in run_dir.rglob("*")) == before  # no plots, no report.md
    return json.loads(out)


def _config(data, label):
    (found,) = [c for c in data["configurations"] if c["label"] == label]
    return found


def test_summary_numbers_per_configuration(run_dir, capsys):
    data = _report(run_dir, capsys)
    assert (data["protocol"], data["env_id"]) == ("tiny-synthetic", "FlappyBird-v0")
    assert data["thresholds"] == [{"fraction": 0.25, "threshold": 5.0}, {"fraction": 0.5, "threshold": 10.0}]
    assert [c["label"] for c in data["configurations"]] == [
        "es[sigma=0.01]",
        "es[sigma=0.1]",
        "dqn",
        "es_dqn",
    ]
    es = _config(data, "es[sigma=0.01]")  # final returns 10 20 30 40; times to 5: 50 30 20 20 s
    assert (es["final_return"]["iqm"], es["final_return"]["low"], es["final_return"]["high"]) == (
        25.0,
        10.0,
        40.0,
    )
    quarter = es["thresholds"][0]
    assert quarter["fraction"] == 0.25 and quarter["threshold"] == 5.0
    assert quarter["seconds"] == {
        "median": 25.0,
        "reached": True,
        "n_success": 4,
        "n_total": 4,
        "horizon": None,
    }
    assert quarter["steps"]["median"] == 25_000.0
    assert (quarter["success"]["n_success"], quarter["success"]["rate"]) == (4, 1.0)


def test_not_reached_and_unfinished_are_explicit(run_dir, capsys):
    data = _report(run_dir, capsys)
    half = _config(data, "es[sigma=0.1]")["thresholds"][1]  # only seed 3 reaches 10
    assert half["fraction"] == 0.5
    assert half["seconds"] == {
        "median": None,
        "reached": False,
        "n_success": 1,
        "n_total": 4,
        "horizon": 100.0,
    }
    dqn = _config(data, "dqn")
    assert (dqn["seeds_finished"], dqn["seeds_total"], dqn["seeds"]) == (4, 5, [0, 1, 2, 3])
    es_dqn = _config(data, "es_dqn")
    assert (es_dqn["pretrain_from"], es_dqn["median_pretrain_seconds"]) == ("es", 20.0)
    assert data["failed_runs"] == [
        {"run_id": "failed-dqn-4", "label": "dqn seed=4", "error": "RuntimeError: boom"}
    ]


def test_a_missing_run_dir_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope"), "--json"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "no results store" in err
