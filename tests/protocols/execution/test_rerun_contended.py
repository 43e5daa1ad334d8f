"""``es-bench run --rerun contended|other-cpu``: runs that shared a core (or ran on another
CPU) run again, the others are kept."""

from __future__ import annotations

import gc
import json
import os
import sqlite3
from pathlib import Path

import pytest
from support.cli_process import child_pids
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.execution.runner import run_protocol
from es_bench.protocols.store import Store

PROTOCOL = """\
name: rerun
env: {id: CartPole-v1}
seeds: [0, 1]
budget: {timesteps: 1000}
eval: {every_steps: 500, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 8, sigma: 0.1, learning_rate: 0.05}
    policy_kwargs: {net_arch: [8]}
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000, train_freq: 2}
    policy_kwargs: {net_arch: [8]}
"""


def _mark_contended(out, label_prefix: str, ratio: float = 0.5) -> list[str]:
    """Overwrite the stored CPU/wall ratio of the runs whose label starts with ``label_prefix``."""
    con = sqlite3.connect(out / "store.sqlite")
    try:
        ids = [r[0] for r in con.execute("SELECT run_id FROM runs WHERE label LIKE ?", (label_prefix + "%",))]
        con.executemany("UPDATE final SET cpu_wall_ratio = ? WHERE run_id = ?", [(ratio, i) for i in ids])
        con.commit()
    finally:
        con.close()
    return ids


def _first_run(proto, out) -> None:
    """Run the protocol, then record that every run got a whole core, so that the machine's
    load while the tests ran does not decide which runs count as contended."""
    run_protocol(proto, out=out, progress=False)
    _mark_contended(out, "", ratio=1.0)


def _state(out):
    with Store(out, readonly=True) as store:
        runs = {r.run_id: r for r in store.runs()}
        finals = store.final_metrics()
        curves = store.curves()
    return runs, finals, curves


def test_rerun_contended_runs_again_only_the_flagged_runs(tmp_path):
    proto = write(tmp_path, PROTOCOL)
    out = tmp_path / "out"
    _first_run(proto, out)
    flagged = _mark_contended(out, "es seed=0")
    assert len(flagged) == 1
    runs0, finals0, curves0 = _state(out)

    result = run_protocol(proto, out=out, progress=False, rerun="contended")

    runs1, finals1, curves1 = _state(out)
    assert [o.run_id for o in result.outcomes] == flagged
    assert all(r.status == "finished" for r in runs1.values())
    for run_id, run in runs1.items():
        if run_id in flagged:
            assert run.attempts == runs0[run_id].attempts + 1
            assert finals1[run_id].cpu_wall_ratio != 0.5  # measured again
        else:
            assert run.attempts == runs0[run_id].attempts
            assert finals1[run_id] == finals0[run_id]
        # env steps and returns do not depend on the machine: the rerun stores the same curve
        steps_returns = [(p.timesteps, p.return_mean) for p in curves1[run_id]]
        assert steps_returns == [(p.timesteps, p.return_mean) for p in curves0[run_id]]


def test_rerun_contended_respects_only(tmp_path):
    proto = write(tmp_path, PROTOCOL)
    out = tmp_path / "out"
    _first_run(proto, out)
    es_ids = _mark_contended(out, "es")
    dqn_ids = _mark_contended(out, "dqn")
    result = run_protocol(proto, out=out, progress=False, rerun="contended", only=["es"])
    assert sorted(o.run_id for o in result.outcomes) == sorted(es_ids)
    _, finals, _ = _state(out)
    assert all(finals[i].cpu_wall_ratio == 0.5 for i in dqn_ids)  # not selected: kept as it was


def test_rerun_with_nothing_contended_runs_nothing(tmp_path, capsys):
    proto = write(tmp_path, PROTOCOL)
    out = tmp_path / "out"
    _first_run(proto, out)
    code = main(["run", str(proto), "--out", str(out), "--rerun", "contended", "--no-report"])
    assert code == 0
    assert "0 contended run(s)" in capsys.readouterr().err


def _move_to_session(out, label: str, provenance: dict) -> list[str]:
    """Record a session with ``provenance`` and make it the one that ran the run ``label``."""
    con = sqlite3.connect(out / "store.sqlite")
    try:
        cur = con.execute(
            "INSERT INTO sessions(started_at, finished_at, command, provenance) VALUES (1, 2, 'x', ?)",
            (json.dumps(provenance),),
        )
        ids = [r[0] for r in con.execute("SELECT run_id FROM runs WHERE label = ?", (label,))]
        con.executemany("UPDATE runs SET session_id = ? WHERE run_id = ?", [(cur.lastrowid, i) for i in ids])
        con.commit()
    finally:
        con.close()
    return ids


def test_rerun_other_cpu_runs_again_the_runs_of_other_machines(tmp_path, capsys):
    proto = write(tmp_path, PROTOCOL)
    out = tmp_path / "out"
    _first_run(proto, out)
    other = {"machine": {"cpu": "Some Other CPU"}}
    moved = _move_to_session(out, "dqn seed=0", other) + _move_to_session(out, "dqn seed=1", other)
    _move_to_session(out, "es seed=1", {})  # no machine recorded: kept
    runs0, finals0, _ = _state(out)
    argv = ["run", str(proto), "--out", str(out), "--rerun", "other-cpu", "--no-report"]
    assert main(argv) == 0
    assert "2 run(s) that ran on another CPU than this machine's" in capsys.readouterr().err
    runs1, finals1, _ = _state(out)
    again = sorted(i for i in runs1 if runs1[i].attempts != runs0[i].attempts)
    assert again == sorted(moved)
    assert all(finals1[i] == finals0[i] for i in runs1 if i not in again)
    # they ran in this session, on this machine: a second rerun has nothing to do
    assert run_protocol(proto, out=out, progress=False, rerun="other-cpu").outcomes == []


def test_rerun_bad_choice_is_one_line(tmp_path, capsys):
    proto = write(tmp_path, PROTOCOL)
    assert main(["run", str(proto), "--rerun", "everything"]) == 2
    err = capsys.readouterr().err
    assert "--rerun" in err and "contended" in err and "Traceback" not in err


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
def test_no_es_worker_process_outlives_its_run(tmp_path):
    # ES with worker processes, run in this process (jobs 1): with the garbage collector off,
    # a worker that only a finalizer would stop would still be alive, holding the run
    # directory's lock, and the next `es-bench run` on the directory would be refused
    with_workers = "learning_rate: 0.05, backend: processes, n_workers: 2}"
    proto = write(tmp_path, PROTOCOL.replace("learning_rate: 0.05}", with_workers))
    out = tmp_path / "out"
    before = set(child_pids(os.getpid()))
    gc.disable()
    try:
        run_protocol(proto, out=out, progress=False, only=["es"])
        assert set(child_pids(os.getpid())) - before == set()
        run_protocol(proto, out=out, progress=False)  # the lock is free
    finally:
        gc.enable()
