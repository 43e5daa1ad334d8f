"""A tiny real protocol end to end through ``main([...])``: two algorithms, two seeds, a grid of two."""

from __future__ import annotations

import pytest
from support.protocol_helpers import BASE, ES_BASE, write

from es_bench.cli import main
from es_bench.protocols.store import Store
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import expand, resolve_thresholds


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("e2e")
    path = write(tmp, BASE)
    out = tmp / "run"
    code = main(["run", str(path), "--out", str(out), "--quiet", "--no-report"])
    return path, out, code


def test_exit_code_and_results(tiny_run, capsys):
    path, out, code = tiny_run
    assert code == 0
    loaded = load_protocol(path)
    expected = {r.run_id: r for r in expand(loaded.protocol, resolve_thresholds(loaded.protocol))}
    with Store(out) as store:
        runs = store.runs()
        assert {r.run_id for r in runs} == set(expected)
        assert all(r.status == "finished" and r.attempts == 1 for r in runs)
        finals = store.final_metrics()
        thresholds = store.thresholds()
        for r in runs:
            curve = store.curve(r.run_id)
            assert [p.timesteps for p in curve] == [0, 300, 600]
            assert [p.eval_index for p in curve] == [0, 1, 2]
            assert all(p.n_episodes == 2 and len(p.returns) == 2 for p in curve)
            secs = [p.seconds for p in curve]
            assert secs == sorted(secs) and all(p.wall_seconds >= p.seconds for p in curve)
            assert finals[r.run_id].timesteps == 600
            assert finals[r.run_id].final_return_mean == curve[-1].return_mean
            assert [t.fraction for t in thresholds[r.run_id]] == [0.05, 0.25]
        prov = store.provenance()
        assert prov["packages"]["stable-baselines3"] and prov["machine"]["cpu_count"]
        assert "commit" in prov["git"]
        assert store.protocol_config()["name"] == "tiny"
    assert (out / "protocol.yaml").read_text() == path.read_text()


def test_rerun_skips_finished_runs(tiny_run, capsys):
    path, out, _ = tiny_run
    with Store(out) as store:
        before = {r.run_id: (r.attempts, r.finished_at) for r in store.runs()}
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 0
    printed = capsys.readouterr().out
    assert "time to 25% [s] median [n/N]" in printed and "ppo" in printed and "dqn" in printed
    with Store(out) as store:
        assert {r.run_id: (r.attempts, r.finished_at) for r in store.runs()} == before
        assert len(store.sessions()) == 1  # a rerun with nothing left records no session


def test_terminal_report_and_leaderboard_show_the_same_numbers(tiny_run, tmp_path):
    """One results pipeline: the same headline cells in the terminal, the report and the leaderboard."""
    from es_bench.protocols.results.leaderboard import write_leaderboards
    from es_bench.protocols.results.report import write_report
    from es_bench.protocols.results.terminal import summary_table

    _, out, _ = tiny_run
    terminal = summary_table(out)
    report = write_report(out).read_text()
    (page, *_) = write_leaderboards([out], tmp_path / "boards")
    lines = page.read_text().splitlines()
    board_rows = [line.split(" | ") for line in lines if line[:4] in {"| 1 ", "| 2 ", "| 3 "}]
    assert len(board_rows) == 3
    for cells in board_rows:
        label, final, seconds, steps = cells[1], cells[5], cells[6], cells[7]
        row = next(line for line in terminal.splitlines() if line.startswith(label + " "))
        assert final in row and seconds in row and steps in row, (row, cells)
        assert final in report
    assert "IQM = interquartile mean" in terminal.split("time to 25% [s]")[-1]  # defined in the footer


def test_report_command(tiny_run, capsys):
    _, out, _ = tiny_run
    assert main(["report", str(out)]) == 0
    assert "final return" in capsys.readouterr().out


def test_parallel_jobs_give_the_same_results(tiny_run, tmp_path):
    path, out, _ = tiny_run
    code = main(["run", str(path), "--out", str(tmp_path / "par"), "--jobs", "2", "--quiet", "--no-report"])
    assert code == 0
    with Store(out) as serial, Store(tmp_path / "par") as parallel:
        a = {k: v.final_return_mean for k, v in serial.final_metrics().items()}
        b = {k: v.final_return_mean for k, v in parallel.final_metrics().items()}
    assert a == b


def test_changed_protocol_needs_fresh(tiny_run, tmp_path, capsys):
    _, out, _ = tiny_run
    changed = write(tmp_path, BASE.replace("seeds: [0, 1]", "seeds: [0, 2]"))
    assert main(["run", str(changed), "--out", str(out), "--quiet", "--no-report"]) == 2
    assert "different protocol" in capsys.readouterr().err


def test_es_pretraining_is_charged(tmp_path):
    path = write(tmp_path, ES_BASE)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 0
    with Store(out) as store:
        es_dqn = next(r for r in store.runs() if r.entry == "es_dqn")
        assert es_dqn.pretrain_from == "es"
        curve = store.curve(es_dqn.run_id)
        final = store.final_metrics()[es_dqn.run_id]
    phases = [p.phase for p in curve]
    assert phases[0] == "pretrain" and phases[-1] == "train"
    first_train = next(p for p in curve if p.phase == "train")
    assert first_train.timesteps == final.pretrain_timesteps >= 1000  # ES steps, not t=0
    assert first_train.seconds >= final.pretrain_seconds > 0
    assert [p.timesteps for p in curve] == sorted(p.timesteps for p in curve)
    assert final.timesteps == 3000  # counts_toward_budget: ES + DQN = the budget


def test_seconds_budget_stops_an_algorithm_that_ignores_false(tmp_path):
    # sb3-contrib's ARS ignores `on_step() -> False`; the runner stops it anyway.
    text = """\
name: ars
env: {id: CartPole-v1}
seeds: [0]
budget: {timesteps: 10_000_000, seconds: 1.0}
eval: {every_seconds: 0.5, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
algorithms:
  ars: {algo: ARS, policy: LinearPolicy, hyperparams: {n_delta: 2}}
"""
    out = tmp_path / "run"
    assert main(["run", str(write(tmp_path, text)), "--out", str(out), "--quiet", "--no-report"]) == 0
    with Store(out) as store:
        (final,) = store.final_metrics().values()
    assert final.stop_reason == "seconds"
    assert 1.0 <= final.seconds < 3.0
    assert final.timesteps < 10_000_000
