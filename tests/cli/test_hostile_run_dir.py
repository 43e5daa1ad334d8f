"""Hostile run directories, stores and output folders: one line, the right exit code, nothing lost.

Every case runs the real command line and checks three things: the exit code (2 for a user's
mistake or the machine's state, 3 for an internal error), a message of exactly one line on
stderr with no traceback, and that nothing of the user's was deleted, overwritten or modified
(files still there with the same bytes, finished runs still in the store).
"""

from __future__ import annotations

import ctypes
import errno
import json
import os
import shutil
import sqlite3
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.store import Store

TINY = """\
name: tiny-hostile
env: {id: CartPole-v1}
seeds: [0]
budget: {timesteps: 400}
eval: {every_steps: 200, episodes: 2}
threshold: {fractions: [0.25], reference: {random: 20, optimal: 500}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000}
    policy_kwargs: {net_arch: [16]}
"""
MANIFEST = ".es_bench_run.json"


# ---------------------------------------------------------------------------------- helpers


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    """The stderr of the last command: exactly one line, an es-bench message, no traceback."""
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("es-bench: "), err
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (relative path -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def finished_runs(run_dir: Path) -> dict[str, int]:
    """Finished run ids -> number of curve points, read read-only."""
    with Store(run_dir, readonly=True) as store:
        return {r.run_id: len(store.curve(r.run_id)) for r in store.runs(status="finished")}


def user_folder(tmp_path: Path) -> Path:
    """A folder of a user's own files, es_bench-looking names included."""
    folder = tmp_path / "mine"
    (folder / "models").mkdir(parents=True)
    (folder / "report").mkdir()
    (folder / "notes.txt").write_text("my notes\n")
    (folder / "protocol.yaml").write_text("my own protocol\n")
    (folder / "models" / "thesis_model.zip").write_bytes(b"PK my model")
    (folder / "models" / "0123456789ab.zip").write_bytes(b"PK looks like a run id")
    (folder / "report" / "report.md").write_text("# my report\n")
    return folder


def foreign_sqlite(path: Path, wal: bool = False) -> None:
    """An SQLite database that is not an es_bench store (rollback journal unless ``wal``)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    con = sqlite3.connect(path)
    if wal:
        con.execute("PRAGMA journal_mode = WAL")
    con.execute("CREATE TABLE accounts (id INTEGER, balance REAL)")
    con.execute("INSERT INTO accounts VALUES (1, 100.0)")
    con.commit()
    con.close()


def journal_mode_byte(path: Path) -> int:
    """Byte 18 of an SQLite header: 1 rollback journal, 2 WAL."""
    return path.read_bytes()[18]


@pytest.fixture(scope="module")
def finished_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(protocol, run directory) of one finished run of TINY, made once for the module."""
    tmp = tmp_path_factory.mktemp("hostile")
    protocol = write(tmp, TINY)
    out = tmp / "run"
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]) == 0
    return protocol, out


@pytest.fixture
def run_dir(finished_dir: tuple[Path, Path], tmp_path: Path) -> tuple[Path, Path]:
    """A private copy of the finished run directory (protocol, run dir)."""
    protocol, out = finished_dir
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    return protocol, copy


# --------------------------------------------------------------- `run --out` that is not usable


def _existing_file(tmp: Path) -> Path:
    path = tmp / "results.txt"
    path.write_text("keep me\n")
    return path


def _under_a_file(tmp: Path) -> Path:
    return _existing_file(tmp) / "sub"


def _broken_link(tmp: Path) -> Path:
    link = tmp / "link"
    link.symlink_to(tmp / "nowhere")
    return link


def _long_name(tmp: Path) -> Path:
    return tmp / ("n" * 300)


def _long_path(tmp: Path) -> Path:
    return tmp.joinpath(*["d" * 200] * 30)


def _fifo(tmp: Path) -> Path:
    path = tmp / "pipe"
    os.mkfifo(path)
    return path


BAD_OUT: dict[str, tuple[Callable[[Path], Path], str]] = {
    "existing file": (_existing_file, "is a file, not a directory"),
    "under a file": (_under_a_file, "Not a directory"),
    "dev null": (lambda tmp: Path("/dev/null"), "is a device, not a directory"),
    "broken symlink": (_broken_link, "is a broken symbolic link"),
    "name too long": (_long_name, "File name too long"),
    "path too long": (_long_path, "File name too long"),
    "named pipe": (_fifo, "is a pipe or socket"),
}


@pytest.mark.parametrize("fresh", [False, True], ids=["plain", "fresh"])
@pytest.mark.parametrize("case", sorted(BAD_OUT))
def test_run_out_that_is_not_a_directory(case, fresh, tmp_path, capsys):
    make, expected = BAD_OUT[case]
    protocol = write(tmp_path, TINY)
    out = make(tmp_path)
    before = snapshot(tmp_path)
    args = ["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]
    assert main([*args, "--fresh"] if fresh else args) == 2
    line = one_line_error(capsys)
    assert expected in line and "--out" in line
    assert len(line) < 400  # a long path is shortened, not printed whole
    assert snapshot(tmp_path) == before  # nothing created, nothing changed


@pytest.mark.parametrize("value", ["", "   "])
def test_run_out_empty_is_an_error(value, tmp_path, capsys, monkeypatch):
    protocol = write(tmp_path, TINY)
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path)
    assert main(["run", str(protocol), "--out", value, "--quiet", "--fresh"]) == 2
    assert "an empty path" in one_line_error(capsys)
    assert snapshot(tmp_path) == before  # the current directory was not used


# ------------------------------------------------------------ a user's folder is never touched


@pytest.mark.parametrize("fresh", [False, True], ids=["plain", "fresh"])
def test_a_users_folder_is_refused_and_kept(fresh, tmp_path, capsys):
    protocol = write(tmp_path, TINY)
    folder = user_folder(tmp_path)
    before = snapshot(folder)
    args = ["run", str(protocol), "--out", str(folder), "--quiet", "--no-report"]
    assert main([*args, "--fresh"] if fresh else args) == 2
    line = one_line_error(capsys)
    assert "not an es_bench run directory" in line and "pick an empty or new directory" in line
    assert ("--fresh deletes nothing" in line) == fresh
    assert snapshot(folder) == before
    assert sorted(p.name for p in folder.iterdir()) == ["models", "notes.txt", "protocol.yaml", "report"]


@pytest.mark.parametrize("wal", [False, True], ids=["rollback", "wal"])
@pytest.mark.parametrize("fresh", [False, True], ids=["plain", "fresh"])
def test_a_foreign_store_sqlite_is_not_a_run_directory(wal, fresh, tmp_path, capsys):
    protocol = write(tmp_path, TINY)
    folder = tmp_path / "theirs"
    foreign_sqlite(folder / "store.sqlite", wal=wal)
    before = snapshot(folder)
    args = ["run", str(protocol), "--out", str(folder), "--quiet", "--no-report"]
    assert main([*args, "--fresh"] if fresh else args) == 2
    assert "not an es_bench run directory" in one_line_error(capsys)
    assert snapshot(folder) == before
    assert journal_mode_byte(folder / "store.sqlite") == (2 if wal else 1)  # never switched to WAL
    assert not (folder / "store.sqlite-wal").exists()


def test_a_text_file_named_store_sqlite_is_not_a_run_directory(tmp_path, capsys):
    protocol = write(tmp_path, TINY)
    folder = tmp_path / "theirs"
    folder.mkdir()
    (folder / "store.sqlite").write_text("not a database\n")
    assert main(["run", str(protocol), "--out", str(folder), "--quiet", "--fresh"]) == 2
    assert "not an es_bench run directory" in one_line_error(capsys)
    assert (folder / "store.sqlite").read_text() == "not a database\n"


# ------------------------------------------------------------------ --fresh on a run directory


def test_fresh_deletes_only_what_es_bench_made(run_dir, capsys):
    protocol, out = run_dir
    assert json.loads((out / MANIFEST).read_text())["written_by"] == "es_bench"
    mine = {
        "notes.txt": b"mine",
        "models/thesis_model.zip": b"PK mine",
        "report/notes.md": b"# mine",
        "checkpoints/README": b"mine",
    }
    made = [
        "models/0123456789ab.zip",
        "report/report.md",
        "report/curves_steps.png",
        "checkpoints/0123456789ab/state.json",
    ]
    for name, data in mine.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    for name in made:
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(b"es_bench")
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report", "--fresh"]) == 0
    for name, data in mine.items():
        assert (out / name).read_bytes() == data, name
    for name in made:
        assert not (out / name).exists(), name
    with Store(out, readonly=True) as store:
        assert len(store.sessions()) == 1 and [r.attempts for r in store.runs()] == [1]


def test_fresh_removes_emptied_es_bench_folders(run_dir):
    protocol, out = run_dir
    (out / "models").mkdir()
    (out / "models" / "0123456789ab.zip").write_bytes(b"es_bench")
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report", "--fresh"]) == 0
    assert not (out / "models").exists()


def test_a_tampered_manifest_cannot_widen_fresh(run_dir, tmp_path):
    protocol, out = run_dir
    victim = tmp_path / "victim.txt"
    victim.write_text("keep\n")
    (out / "mine.txt").write_text("keep\n")
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["entries"] += ["../victim.txt", "mine.txt", "/etc/hostname"]
    (out / MANIFEST).write_text(json.dumps(manifest))
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report", "--fresh"]) == 0
    assert victim.read_text() == "keep\n" and (out / "mine.txt").read_text() == "keep\n"


def test_an_unreadable_manifest_still_marks_a_run_directory(run_dir):
    protocol, out = run_dir
    (out / MANIFEST).write_text("{ not json")
    (out / "mine.txt").write_text("keep\n")
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report", "--fresh"]) == 0
    assert (out / "mine.txt").read_text() == "keep\n"
    assert json.loads((out / MANIFEST).read_text())["written_by"] == "es_bench"  # rewritten


def test_a_run_directory_from_before_the_manifest_is_recognised(run_dir, capsys):
    protocol, out = run_dir
    (out / MANIFEST).unlink()
    before = finished_runs(out)
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]) == 0
    assert (out / MANIFEST).exists() and finished_runs(out) == before


# ------------------------------------------------------------ corrupt or foreign stores in a run dir


def _garbage(path: Path) -> None:
    path.write_bytes(b"this is not SQLite, only text\n" * 10)


def _foreign(path: Path) -> None:
    path.unlink()
    foreign_sqlite(path)


def _truncated(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])


def _zeroed_page(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[4096 : 4096 * 3] = bytes(4096 * 2)
    path.write_bytes(bytes(data))


def _directory(path: Path) -> None:
    path.unlink()
    path.mkdir()


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _newer_schema(path: Path) -> None:
    con = sqlite3.connect(path)
    con.execute("UPDATE meta SET value = '99' WHERE key = 'schema_version'")
    con.commit()
    con.close()


DAMAGED: dict[str, tuple[Callable[[Path], None], str]] = {
    "garbage": (_garbage, "not an SQLite database"),
    "foreign sqlite": (_foreign, "not an es_bench results store"),
    "truncated": (_truncated, "damaged"),
    "zeroed pages": (_zeroed_page, "damaged"),
    "a directory": (_directory, "is a directory"),
    "newer schema": (_newer_schema, "results store schema 99"),
}


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_run_on_a_damaged_store_is_one_line_and_changes_nothing(case, run_dir, capsys):
    spoil, expected = DAMAGED[case]
    protocol, out = run_dir
    spoil(out / "store.sqlite")
    before = snapshot(out)
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]) == 2
    line = one_line_error(capsys)
    assert expected in line, line
    assert snapshot(out) == before
    assert not (out / "store.sqlite-wal").exists()


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_report_on_a_damaged_store_is_one_line_and_changes_nothing(case, run_dir, capsys):
    spoil, expected = DAMAGED[case]
    _, out = run_dir
    spoil(out / "store.sqlite")
    before = snapshot(out)
    assert main(["report", str(out)]) == 2
    assert expected in one_line_error(capsys)
    assert snapshot(out) == before


@pytest.mark.parametrize("case", ["garbage", "foreign sqlite", "empty"])
def test_leaderboard_and_backup_on_a_foreign_store(case, run_dir, tmp_path, capsys):
    spoil = {"garbage": _garbage, "foreign sqlite": _foreign, "empty": _empty}[case]
    _, out = run_dir
    spoil(out / "store.sqlite")
    before = snapshot(out)
    assert main(["leaderboard", str(out), "--out", str(tmp_path / "boards")]) == 2
    assert "store" in one_line_error(capsys)
    assert main(["backup", str(out), str(tmp_path / "copy.sqlite")]) == 2
    assert "store" in one_line_error(capsys)
    assert snapshot(out) == before
    assert not (tmp_path / "boards").exists() and not (tmp_path / "copy.sqlite").exists()


@pytest.mark.parametrize("fresh", [False, True], ids=["plain", "fresh"])
def test_a_damaged_store_without_a_manifest_is_not_deleted(fresh, run_dir, capsys):
    """No manifest: es_bench cannot tell it made the damaged store.sqlite, so it keeps it."""
    protocol, out = run_dir
    (out / MANIFEST).unlink()
    _zeroed_page(out / "store.sqlite")
    before = snapshot(out)
    args = ["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]
    assert main([*args, "--fresh"] if fresh else args) == 2
    assert "cannot tell that it made this directory" in one_line_error(capsys)
    assert snapshot(out) == before


def test_fresh_replaces_a_damaged_store_of_a_run_directory(run_dir, capsys):
    protocol, out = run_dir
    _garbage(out / "store.sqlite")
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report"]) == 2
    assert "--fresh" in one_line_error(capsys)  # the way out is named
    assert main(["run", str(protocol), "--out", str(out), "--quiet", "--no-report", "--fresh"]) == 0
    assert len(finished_runs(out)) == 1


# ------------------------------------------------------------------------- report and leaderboard


def test_report_reads_a_store_without_changing_it(run_dir, capsys):
    _, out = run_dir
    before = (out / "store.sqlite").read_bytes()
    assert main(["report", str(out)]) == 0
    assert (out / "store.sqlite").read_bytes() == before
    assert not (out / "store.sqlite-wal").exists() and not (out / "store.sqlite-shm").exists()
    assert (out / "report" / "report.md").exists()
    assert not [p for p in (out / "report").iterdir() if ".tmp-" in p.name]  # written atomically


def test_report_when_report_is_a_file(run_dir, capsys):
    _, out = run_dir
    (out / "report").write_text("my report, not a folder\n")
    assert main(["report", str(out)]) == 2
    assert "cannot write the report (File exists)" in one_line_error(capsys)
    assert (out / "report").read_text() == "my report, not a folder\n"


@pytest.mark.parametrize("value", ["file", "dev null", "empty", "under a file"])
def test_leaderboard_out_that_is_not_a_folder(value, run_dir, tmp_path, capsys):
    _, out = run_dir
    target = {
        "file": str(_existing_file(tmp_path)),
        "dev null": "/dev/null",
        "empty": "",
        "under a file": str(tmp_path / "results.txt" / "boards"),
    }[value]
    (tmp_path / "results.txt").write_text("keep me\n")
    assert main(["leaderboard", str(out), "--out", target]) == 2
    line = one_line_error(capsys)
    assert "--out" in line or "results.txt" in line
    assert (tmp_path / "results.txt").read_text() == "keep me\n"


@pytest.mark.parametrize("args", [["report", ""], ["backup", "", "x.sqlite"], ["backup", "RUN", ""]])
def test_empty_paths_are_errors(args, run_dir, tmp_path, capsys, monkeypatch):
    _, out = run_dir
    monkeypatch.chdir(tmp_path)
    argv = [str(out) if a == "RUN" else a for a in args]
    assert main(argv) == 2
    assert "an empty path" in one_line_error(capsys)


# ----------------------------------------------------------------------------------- backup


def test_backup_never_overwrites(run_dir, tmp_path, capsys):
    _, out = run_dir
    dest = tmp_path / "copy.sqlite"
    dest.write_text("precious\n")
    assert main(["backup", str(out), str(dest)]) == 2
    assert "already exists" in one_line_error(capsys)
    assert dest.read_text() == "precious\n"


@pytest.mark.parametrize("where", ["missing folder", "a folder"])
def test_backup_to_a_bad_place(where, run_dir, tmp_path, capsys):
    _, out = run_dir
    dest = tmp_path / "nope" / "copy.sqlite" if where == "missing folder" else tmp_path
    assert main(["backup", str(out), str(dest)]) == 2
    assert ("no such directory" if where == "missing folder" else "already exists") in one_line_error(capsys)


# --------------------------------------------------------------------- the machine's state


def test_full_disk_while_running_is_one_line_and_keeps_finished_runs(run_dir, capsys, monkeypatch):
    """SQLite's own 'database or disk is full' (no page left), as the store records a grown study."""
    protocol, out = run_dir
    before = finished_runs(out)
    text = TINY.replace("seeds: [0]", "seeds: [0, 1, 2]") + "# " + "x" * 20000 + "\n"  # needs new pages
    grown = write(protocol.parent, text, name="grown.yaml")
    from es_bench.protocols.store import database

    original = database.Store._set_pragmas

    def tiny_disk(self):
        original(self)
        pages = self._conn.execute("PRAGMA page_count").fetchone()[0]
        self._conn.execute(f"PRAGMA max_page_count = {pages}")

    monkeypatch.setattr(database.Store, "_set_pragmas", tiny_disk)
    code = main(["run", str(grown), "--out", str(out), "--quiet", "--no-report"])
    line = one_line_error(capsys)
    assert code == 2, line
    assert "the disk is full" in line and "finished runs are kept" in line
    monkeypatch.undo()
    assert finished_runs(out) == before


def test_no_space_writing_the_run_directory_is_one_line(tmp_path, capsys, monkeypatch):
    from es_bench.protocols.execution import runner

    def full(path, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(runner, "write_atomic", full)
    protocol = write(tmp_path, TINY)
    assert main(["run", str(protocol), "--out", str(tmp_path / "run"), "--quiet"]) == 2
    line = one_line_error(capsys)
    assert "No space left on device" in line and "free some space" in line


def test_no_space_writing_the_report_is_one_line(run_dir, capsys, monkeypatch):
    from es_bench.protocols.results import report

    def full(path, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(report, "write_atomic", full)
    _, out = run_dir
    assert main(["report", str(out)]) == 2
    line = one_line_error(capsys)
    assert "cannot write the report" in line and "free some space" in line
    assert len(finished_runs(out)) == 1


def test_an_unexpected_error_is_an_internal_error_exit_3(capsys, monkeypatch):
    from es_bench.cli import commands

    def broken(*args, **kwargs):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(commands, "cmd_envs", broken)
    monkeypatch.delenv("ES_BENCH_DEBUG", raising=False)
    assert main(["envs"]) == 3
    line = one_line_error(capsys)
    assert line == (
        "es-bench: internal error: RuntimeError: boom second line (please report; traceback with "
        "ES_BENCH_DEBUG=1)"
    )
    monkeypatch.setenv("ES_BENCH_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        main(["envs"])


def test_an_escaped_os_error_of_the_machine_is_exit_2(capsys, monkeypatch):
    from es_bench.cli import commands

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", "/somewhere/file")

    monkeypatch.setattr(commands, "cmd_envs", denied)
    assert main(["envs"]) == 2
    assert one_line_error(capsys) == (
        "es-bench: error: /somewhere/file: Permission denied; check the permissions, or pick another path"
    )


# ------------------------------------------------------------------- read-only directories

CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER = 1, 2, 3
PR_CAPBSET_DROP = 24


def _drop_root_powers() -> None:
    """In the child: as root, give up bypassing file permissions (the bounding set, for exec)."""
    if os.geteuid() != 0:
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER):
        if libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """The real console command, with file permissions enforced even for root."""
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run(
        [sys.executable, "-m", "es_bench.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=cwd,
        env=env,
        preexec_fn=_drop_root_powers,
    )


@pytest.fixture
def readonly(tmp_path: Path) -> Iterator[Callable[[Path], None]]:
    """Make folders read-only (and back afterwards); skip where permissions cannot be enforced."""
    probe = tmp_path / "probe"
    probe.mkdir(mode=0o555)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", f"open({str(probe / 'x')!r}, 'w')"],
            capture_output=True,
            preexec_fn=_drop_root_powers,
            check=False,
        )
    except OSError:
        proc = None
    if proc is None or proc.returncode == 0:
        pytest.skip("file permissions cannot be enforced here")
    made: list[Path] = []

    def make(folder: Path) -> None:
        folder.chmod(0o555)
        made.append(folder)

    yield make
    for folder in [*made, probe]:
        folder.chmod(0o755)


def assert_one_line(proc: subprocess.CompletedProcess[str], code: int, expected: str) -> None:
    """Exit code, a single stderr line naming ``expected``, no traceback."""
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == code, proc.stderr
    assert len(lines) == 1 and lines[0].startswith("es-bench: error: "), proc.stderr
    assert expected in lines[0], lines[0]


def test_report_on_a_read_only_run_directory(run_dir, readonly):
    _, out = run_dir
    readonly(out)
    before = snapshot(out)
    proc = cli("report", str(out))
    assert_one_line(proc, 2, "cannot write the report (Permission denied)")
    assert "time to 25%" in proc.stdout  # the summary was still printed
    assert snapshot(out) == before


def test_report_in_a_read_only_directory_with_a_wal_it_cannot_read(run_dir, readonly):
    """A -wal holding results, no -shm, a read-only folder: said, not read as a partial store."""
    _, out = run_dir
    with Store(out) as store:  # leave a WAL with committed frames, as a kill -9 does
        store.begin_session("es-bench run x", {})
        shutil.copy(out / "store.sqlite-wal", out.parent / "kept-wal")
    shutil.copy(out.parent / "kept-wal", out / "store.sqlite-wal")
    readonly(out)
    proc = cli("report", str(out))
    assert_one_line(proc, 2, "SQLite cannot read it in this read-only directory")


def test_run_in_a_read_only_directory(tmp_path, readonly):
    protocol = write(tmp_path, TINY)
    target = tmp_path / "target"
    target.mkdir()
    readonly(target)
    proc = cli("run", str(protocol), "--out", str(target), "--quiet")
    assert_one_line(proc, 2, "cannot write in the run directory (Permission denied)")
    proc = cli("run", str(protocol), "--out", str(target / "sub"), "--quiet")
    assert_one_line(proc, 2, "cannot create the run directory (Permission denied)")
    assert list(target.iterdir()) == []


def test_resume_in_a_read_only_run_directory(run_dir, readonly):
    protocol, out = run_dir
    readonly(out)
    before = snapshot(out)
    proc = cli("run", str(protocol), "--out", str(out), "--quiet")
    assert_one_line(proc, 2, "cannot write in the run directory (Permission denied)")
    after = snapshot(out)
    assert after.pop(".lock") and before.pop(".lock")  # the lock file holds the last pid
    assert after == before


def test_leaderboard_and_backup_into_a_read_only_folder(run_dir, tmp_path, readonly):
    _, out = run_dir
    folder = tmp_path / "ro"
    folder.mkdir()
    readonly(folder)
    assert_one_line(cli("leaderboard", str(out), "--out", str(folder)), 2, "cannot write the leaderboards")
    assert_one_line(cli("backup", str(out), str(folder / "copy.sqlite")), 2, "cannot write the backup")
    assert list(folder.iterdir()) == []


def test_backup_of_a_read_only_run_directory_works(run_dir, tmp_path, readonly):
    _, out = run_dir
    readonly(out)
    before = snapshot(out)
    proc = cli("backup", str(out), str(tmp_path / "copy.sqlite"))
    assert proc.returncode == 0, proc.stderr
    assert snapshot(out) == before
    assert finished_runs(tmp_path / "copy.sqlite") == finished_runs(out)


def test_console_errors_are_one_line_without_traceback(tmp_path):
    """The real console script, not only main(): bad --out, foreign store."""
    protocol = write(tmp_path, TINY)
    assert_one_line(cli("run", str(protocol), "--out", "/dev/null"), 2, "is a device")
    foreign_sqlite(tmp_path / "f" / "store.sqlite")
    assert_one_line(cli("report", str(tmp_path / "f")), 2, "not an es_bench results store")
