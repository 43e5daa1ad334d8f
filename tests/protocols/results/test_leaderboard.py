"""Leaderboards: per-env tables, ranking, byte-for-byte regeneration."""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

import pytest
from support.synthetic_store import add_session, build

from es_bench.protocols.results import stats
from es_bench.protocols.results.leaderboard import SOURCES_FILENAME, env_slug, write_leaderboards
from es_bench.protocols.results.loading import portable_command

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def boards(tmp_path_factory):
    root = tmp_path_factory.mktemp("lb")
    dirs = [
        build(root / "runs" / "flappy-b", name="flappy-b"),
        build(root / "runs" / "flappy-a", name="flappy-a"),
        build(root / "runs" / "hopper", name="hopper-quick", env_id="es_bench/Hopper-v0"),
    ]
    out = root / "leaderboards"
    return dirs, out, write_leaderboards(dirs, out)


def _coverage_mark(seeds: int) -> str:
    """The '(NN% CI)' mark the tables put after an IQM interval of this many seeds."""
    coverage = stats.measured_coverage("iqm", "order_statistic", seeds)
    assert coverage is not None and coverage < stats.ACCEPTED_COVERAGE  # 4 seeds: marked
    return f" ({int(100 * coverage)}% CI)"


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_env_slug():
    assert env_slug("es_bench/Breakout-v0") == "es_bench-Breakout-v0"
    assert env_slug("FlappyBird-v0") == "FlappyBird-v0"


def test_one_page_per_env_with_plots(boards):
    _, out, written = boards
    names = [p.relative_to(out).as_posix() for p in written]
    assert names[0] == "FlappyBird-v0.md"
    assert "es_bench-Hopper-v0.md" in names
    assert "FlappyBird-v0/flappy-a_seconds.png" in names
    assert "es_bench-Hopper-v0/hopper-quick_steps.png" in names
    assert names[-1] == SOURCES_FILENAME
    assert (out / SOURCES_FILENAME).read_text() == "runs/flappy-a\nruns/flappy-b\nruns/hopper\n"
    for p in written:
        assert p.exists() and p.stat().st_size > 0


def test_table_rows_ranked_with_provenance(boards):
    _, out, _ = boards
    text = (out / "FlappyBird-v0.md").read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == 6  # 3 complete configurations x 2 run directories
    labels = [r.split("|")[2].strip() for r in rows]
    # ranked by median env steps to 25%: es[sigma=0.01] 25,000, es_dqn 50,000, sigma=0.1 never
    assert labels == ["es[sigma=0.01]"] * 2 + ["es_dqn"] * 2 + ["es[sigma=0.1]"] * 2
    # dqn's seed 4 failed (it runs again on the next `es-bench run`): not ranked, below the ranking
    ranking, in_progress = text.split("## Configurations with runs still to run (not ranked)")
    assert "| dqn |" not in ranking
    unranked = [line for line in in_progress.splitlines() if line.startswith("| – |")]
    assert [r.split("|")[2].strip() for r in unranked] == ["dqn"] * 2
    assert all("⚠ incomplete [4/5 runs finished]" in r for r in unranked)
    first = [c.strip() for c in rows[0].strip("|").split("|")]
    assert first == [
        "1",
        "es[sigma=0.01]",
        "`flappy-a`",
        "100 s",
        "4",
        f"25 [10, 40]{_coverage_mark(4)}",
        "25,000 [4/4]",
        "25 [4/4]",
        "50 [4/4]",  # CPU seconds: 2 per training second
        "≥ 5 (random-offset)",
        "ok",
        "Synthetic CPU, 2 usable cores, 8 GiB, 2 parallel runs x 1 thread",
        "0.1.0",
        "`0123456789ab`",
        "`es-bench run protocols/quick/tiny.yaml --out runs/flappy-a`",  # --out as sources.txt names it
    ]
    assert "not reached [1/4]" in rows[-1]
    assert "Hopper" not in text
    assert "`random-offset`: random + 25% × (optimal − random)" in text
    assert "crossing resolution" not in text  # no run recorded the evaluation before its crossing


def _page(root: Path, prepare=None, **kw) -> tuple[str, list[list[str]]]:
    """The page of one synthetic store (``build(**kw)``, then ``prepare(run_dir)``) and its rows."""
    run_dir = build(root / "runs" / "one", name="one", **kw)
    if prepare is not None:
        prepare(run_dir)
    (page, *_) = write_leaderboards([run_dir], root / "boards")
    text = page.read_text(encoding="utf-8")
    header = next(line for line in text.splitlines() if line.startswith("| rank |"))
    titles = [c.strip() for c in header.strip("|").split("|")]
    rows = [
        dict(zip(titles, (c.strip() for c in line.strip("|").split("|")), strict=True))
        for line in text.splitlines()
        if line.startswith("| ") and (line[2].isdigit() or line.startswith("| – |"))
    ]
    return text, rows


def test_ranked_by_env_steps_not_seconds(tmp_path):
    # es_dqn takes 50 s to 25% (es[sigma=0.01]: 25 s) but at 100 steps per second only 5,000
    # env steps (es[sigma=0.01]: 25,000): it ranks first
    _, rows = _page(tmp_path, steps_scale={"es_dqn": 0.1})
    ranked = [r["algorithm"] for r in rows if r["rank"] != "–"]
    assert ranked == ["es_dqn", "es[sigma=0.01]", "es[sigma=0.1]"]  # dqn has a run to run: unranked
    assert rows[0]["time to 25% [env steps] median [n/N]"] == "5,000 [4/4]"
    assert rows[0]["time to 25% [s] median [n/N]"] == "50 [4/4]"
    assert rows[0]["time to 25% [CPU s] median [n/N]"] == "100 [4/4]"


def test_dirty_and_contended_rows_are_marked(tmp_path):
    # seeds 0 and 1 of dqn got half a core; 0.9 exactly is not contended
    ratios = {("dqn", 0, 0): 0.5, ("dqn", 0, 1): 0.5, ("es", 0, 0): 0.9}
    text, rows = _page(tmp_path, dirty=True, cpu_ratios=ratios)
    by_label = {r["algorithm"]: r for r in rows}
    # dqn's fifth run (seed 4) is not finished
    assert by_label["dqn"]["conditions"] == (
        "⚠ incomplete [4/5 runs finished]; ⚠ dirty tree; ⚠ contended [2/4 runs]"
    )
    assert by_label["es[sigma=0.01]"]["conditions"] == "⚠ dirty tree"
    assert "`⚠ contended [n/N runs]`: n runs got less than 90% of a core" in text
    _, clean = _page(tmp_path / "clean", record_conditions=True)
    assert {r["algorithm"]: r["conditions"] for r in clean if r["conditions"] != "ok"} == {
        "dqn": "⚠ incomplete [4/5 runs finished]"
    }


def test_a_row_whose_runs_ran_on_machines_with_other_cpus_is_marked(tmp_path):
    # dqn seeds 0-1 ran again on another CPU; es_dqn seeds 0-1 in a session that recorded none
    def second_sessions(run_dir):
        add_session(run_dir, "entry = 'dqn' AND seed < 2", cpu="Other CPU")
        con = sqlite3.connect(run_dir / "store.sqlite")
        with con:
            con.execute(
                "INSERT INTO sessions(session_id, started_at, finished_at, command, provenance) "
                "VALUES (3, 1, 2, 'es-bench run p.yaml', '{}')"
            )
            con.execute("UPDATE runs SET session_id = 3 WHERE entry = 'es_dqn' AND seed < 2")
        con.close()

    text, rows = _page(tmp_path, prepare=second_sessions)
    by_label = {r["algorithm"]: r["conditions"] for r in rows}
    assert by_label["dqn"] == "⚠ incomplete [4/5 runs finished]; ⚠ mixed machines [Other CPU; Synthetic CPU]"
    assert by_label["es_dqn"] == "ok" and by_label["es[sigma=0.01]"] == "ok"
    assert "`⚠ mixed machines [CPU; CPU]`: the row's runs ran on machines with different CPUs" in text


def test_provenance_and_command_are_those_of_the_sessions_that_ran_the_row(tmp_path):
    # the es_dqn runs were run again by a second session, from a dirty tree on other hardware,
    # whose command names the run directory by an absolute path
    run_dir = build(tmp_path / "runs" / "one", name="one")
    second = f"es-bench run protocols/quick/tiny.yaml --out {run_dir.resolve()} --rerun contended"
    add_session(
        run_dir, "entry = 'es_dqn' AND seed < 2", dirty=True, commit="fedcba987654", command=second
    )
    (page, *_) = write_leaderboards([run_dir], tmp_path / "boards")
    text = page.read_text(encoding="utf-8")
    header = next(line for line in text.splitlines() if line.startswith("| rank |"))
    titles = [c.strip() for c in header.strip("|").split("|")]
    rows = {
        r["algorithm"]: r
        for r in (
            dict(zip(titles, (c.strip() for c in line.strip("|").split("|")), strict=True))
            for line in text.splitlines()
            if line.startswith("| ") and (line[2].isdigit() or line.startswith("| – |"))
        )
    }
    first = "`es-bench run protocols/quick/tiny.yaml --out runs/one`"
    assert rows["es_dqn"]["reproduce"] == (
        f"{first}; then `es-bench run protocols/quick/tiny.yaml --out runs/one --rerun contended`"
    )
    assert rows["es_dqn"]["commit"] == "`0123456789ab`; `fedcba987654+dirty`"
    assert rows["es_dqn"]["conditions"] == "⚠ dirty tree"
    assert rows["dqn"]["reproduce"] == first and rows["dqn"]["commit"] == "`0123456789ab`"
    assert "dirty" not in rows["es[sigma=0.01]"]["conditions"]
    assert str(tmp_path) not in text


@pytest.mark.parametrize(
    ("command", "expected"),
    [
        ("es-bench run p.yaml --out /abs/runs/x --jobs 1", "es-bench run p.yaml --out runs/x --jobs 1"),
        ("es-bench run p.yaml --out=/abs/runs/x", "es-bench run p.yaml --out=runs/x"),
        ("es-bench run p.yaml", "es-bench run p.yaml"),
        ("es-bench run 'unbalanced", "es-bench run 'unbalanced"),
    ],
)
def test_portable_command(command, expected):
    assert portable_command(command, "runs/x") == expected


def test_contended_from_the_stored_ratio(tmp_path):
    # schema 2 stores cpu_wall_ratio; above, schema-1 runs had it computed from cpu_seconds
    _, rows = _page(tmp_path, record_conditions=True, cpu_ratios={("es_dqn", 0, 3): 0.89})
    assert {r["algorithm"]: r["conditions"] for r in rows}["es_dqn"] == "⚠ contended [1/4 runs]"


def test_trivial_threshold_is_marked(tmp_path):
    # trivial return 10: both thresholds (25% = 5, 50% = 10) are at or below it, the page stays at 25%
    _, rows = _page(tmp_path, trivial=10.0)
    assert {r["25% threshold (definition)"] for r in rows} == {"≥ 5 (random-offset) ⚠ ≤ trivial 10"}
    _, above = _page(tmp_path / "above", trivial=4.99)
    assert {r["25% threshold (definition)"] for r in above} == {"≥ 5 (random-offset)"}


def test_a_page_whose_25_percent_is_trivial_ranks_by_the_next_threshold(tmp_path):
    # trivial return 5 (Hopper's case: standing still earns more than 25%): ranked by 50% (return 10)
    text, rows = _page(tmp_path, trivial=5.0)
    assert (
        "Ranked by median env steps to 50% of optimal (then by median training seconds). "
        "25% of optimal is at or below what a trivial policy earns here" in text
    )
    assert {r["50% threshold (definition)"] for r in rows} == {"≥ 10 (random-offset)"}
    assert not any("25%" in title for title in rows[0])
    ranked = [r["algorithm"] for r in rows if r["rank"] != "–"]
    # es[sigma=0.01] reaches 10 at 100, 50, 40, 30 s (1,000 env steps a second) on all 4 seeds
    assert ranked[0] == "es[sigma=0.01]"
    assert rows[0]["time to 50% [env steps] median [n/N]"] == "45,000 [4/4]"


def test_paper_definition_is_named(tmp_path):
    text, rows = _page(tmp_path, definition="paper")
    assert "`paper`: 25% × optimal, the paper's definition" in text
    assert rows[0]["25% threshold (definition)"] == "≥ 5 (paper)"


def test_resolution_column_when_recorded(tmp_path):
    text, rows = _page(tmp_path, record_conditions=True)
    by_label = {r["algorithm"]: r for r in rows}
    column = "25% crossing resolution (largest gap)"
    # es[sigma=0.01] crosses 5 at 50, 30, 20, 20 s (previous evaluation 10 s before): the
    # coarsest is 20 s, (20 - 10) / 20 = 50%
    assert by_label["es[sigma=0.01]"][column] == "≤ 50% [4 crossings]"
    # dqn crosses at 100, 90, 80, 70 s: (70 - 60) / 70
    assert by_label["dqn"][column] == "≤ 14.3% [4 crossings]"
    assert by_label["es[sigma=0.1]"][column] == "≤ 50% [1 crossing]"
    assert "Crossing resolution: the largest (steps − steps of the evaluation before) / steps" in text


def test_regenerating_gives_identical_files(boards, tmp_path):
    dirs, out, _ = boards
    before = _snapshot(out)
    write_leaderboards(list(reversed(dirs)), out)  # input order must not matter
    assert _snapshot(out) == before


@pytest.mark.parametrize("folder", ["leaderboards", "leaderboards/preliminary"])
def test_shipped_leaderboards_regenerate(tmp_path, folder, monkeypatch):
    """The committed pages are exactly what the committed stores produce.

    ``sources.txt`` names the stores relative to the folder above the pages' folder; the pages
    were made from the repository root, which names them relative to it.
    """
    shipped_dir = REPO / folder
    sources = shipped_dir / SOURCES_FILENAME
    monkeypatch.chdir(REPO)
    dirs = [
        Path(os.path.relpath(shipped_dir.parent / line, REPO))
        for line in sources.read_text().splitlines()
        if line.strip()
    ]
    missing = [d for d in dirs if not (d / "store.sqlite").exists()]
    assert dirs and not missing, f"{folder}/{SOURCES_FILENAME} names stores not committed: {missing}"
    out = tmp_path / "parent" / Path(folder).name
    written = write_leaderboards(dirs, out)
    for page in written:
        if page.suffix == ".md":
            shipped = shipped_dir / page.name
            assert shipped.read_bytes() == page.read_bytes(), f"{folder}/{page.name} is stale; regenerate"
    pages = {p.name for p in written if p.suffix == ".md"}
    stale = {p.name for p in shipped_dir.glob("*.md") if p.name != "README.md"} - pages
    assert not stale, f"pages no store makes: {stale}"
