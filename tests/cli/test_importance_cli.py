"""``es-bench importance``: the ranking table on stdout, one-line errors with exit code 2."""

from __future__ import annotations

import sys

import pytest
from support import synthetic_store

from es_bench.cli import main


@pytest.fixture(scope="module")
def grid_store(tmp_path_factory):
    """The report tests' synthetic store: es has a 2-point sigma grid, dqn and es_dqn none."""
    return synthetic_store.build(tmp_path_factory.mktemp("synthetic") / "run")


def _error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("es-bench: error: ") and "\n" not in err and "Traceback" not in err, err
    return err


def test_importance_prints_the_ranking(grid_store, capsys):
    assert main(["importance", str(grid_store), "--objective", "final_return"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"tiny-synthetic ({grid_store}): hyperparameter importance by fANOVA (Optuna, seed 0)"
    assert lines[1] == "objective: final return, median over each configuration's seeds (higher is better)"
    i = lines.index("es (ESAlgo): 2 grid points, 4 seeds each")
    assert lines[i + 1 : i + 4] == ["parameter  importance", "---------  ----------", "sigma      1.000"]
    # final returns: sigma=0.01 -> 10 20 30 40 (median 25), sigma=0.1 -> 0 1 2 30 (median 1.5)
    assert "es     2               1.5  13.25   25   23.5" in lines
    assert lines[-2:] == [
        "not ranked: dqn (it has no grid or search, so one configuration)",
        "not ranked: es_dqn (it has no grid or search, so one configuration)",
    ]


def test_importance_steps_to_threshold(grid_store, capsys):
    assert main(["importance", str(grid_store), "--entry", "es", "--fraction", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "objective: env steps to the 50% threshold" in out
    # sigma=0.01: 100k 50k 40k 30k steps (median 45,000); sigma=0.1: 3 of 4 censored at 100k (x2)
    assert "es     2               45,000  122,500  200,000  4.44x    1/2" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--entry", "dqn"], "--entry dqn: dqn has no grid or search, so one configuration; nothing to rank"),
        (["--entry", "nope"], "--entry 'nope': "),
        (["--fraction", "0.3"], "--fraction 0.3: "),
    ],
)
def test_importance_errors(grid_store, capsys, argv, message):
    assert main(["importance", str(grid_store), *argv]) == 2
    assert message in _error(capsys)


def test_importance_of_a_directory_without_a_store(tmp_path, capsys):
    assert main(["importance", str(tmp_path)]) == 2
    assert "no results store" in _error(capsys)


def test_importance_without_optuna(grid_store, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna -> ImportError
    assert main(["importance", str(grid_store)]) == 2
    expected = 'needs Optuna and scikit-learn (optuna is not installed); pip install "es-bench[optuna]"'
    assert expected in _error(capsys)


def test_importance_bad_objective_is_a_usage_error(grid_store, capsys):
    assert main(["importance", str(grid_store), "--objective", "auc"]) == 2
    assert "invalid choice: 'auc'" in capsys.readouterr().err
