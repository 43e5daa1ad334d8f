"""The ``es-bench`` command line: exit codes, one-line errors, subcommands."""

from __future__ import annotations

import subprocess
import sys

import pytest

from es_bench.cli import main


def test_envs_lists_reference_scores(capsys):
    assert main(["envs"]) == 0
    out = capsys.readouterr().out
    assert "FlappyBird-v0" in out and "optimal" in out


def test_report_of_missing_dir_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("es-bench: error: ") and "no results store" in err and "\n" not in err


def test_bad_jobs(tmp_path, capsys):
    assert main(["run", "x.yaml", "--jobs", "0"]) == 2
    assert "--jobs: got 0" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [[], ["frobnicate"], ["run"]])
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    assert "usage: es-bench" in capsys.readouterr().err


def test_help_exits_0(capsys):
    assert main(["--help"]) == 0
    assert "validate" in capsys.readouterr().out


def test_console_script_no_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nenv: {id: CartPole-v1}\nbudget: {timesteps: -1}\n")
    res = subprocess.run(
        [sys.executable, "-m", "es_bench.cli", "validate", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1
    assert f"{bad}:3: budget.timesteps: must be > 0, got -1" in res.stderr


def test_leaderboard_command_on_a_missing_run_dir_is_one_line_exit_2(tmp_path, capsys):
    from es_bench.cli import main

    code = main(["leaderboard", str(tmp_path / "nope"), "--out", str(tmp_path / "lb")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("es-bench: error:") and len(err.strip().splitlines()) == 1


def test_backup_subcommand_is_listed_and_a_missing_run_dir_is_one_line(tmp_path, capsys):
    assert main(["--help"]) == 0
    assert "backup" in capsys.readouterr().out
    assert main(["backup", str(tmp_path / "nope"), str(tmp_path / "copy.sqlite")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("es-bench: error:") and "no results store" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "copy.sqlite").exists()


def test_exit_codes_are_distinct():
    import importlib

    cli_main = importlib.import_module("es_bench.cli.main")  # the module (the package exports main())
    codes = [cli_main.EXIT_OK, cli_main.EXIT_RUNS_FAILED, cli_main.EXIT_USAGE, cli_main.EXIT_INTERNAL]
    assert codes == [0, 1, 2, 3] and cli_main.EXIT_INTERRUPTED == 130 and cli_main.EXIT_TERMINATED == 143


def test_video_of_a_model_zip_needs_an_env(tmp_path, capsys):
    from es_bench.cli import main

    assert main(["video", str(tmp_path / "model.zip"), str(tmp_path / "out.mp4")]) == 2
    err = capsys.readouterr().err
    assert "--env: give the env id to play a model zip on" in err and "Traceback" not in err
