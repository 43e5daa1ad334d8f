"""Leaderboards: per-env tables, ranking, byte-for-byte regeneration."""

from __future__ import annotations

from pathlib import Path

import pytest
from support.synthetic_store import build

from es_bench.protocols.results.leaderboard import SOURCES_FILENAME, env_slug, write_leaderboards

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
    assert len(rows) == 8  # 4 configurations x 2 run directories
    labels = [r.split("|")[2].strip() for r in rows]
    # ranked by median time to 25%: es[sigma=0.01] 25 s, es_dqn 50 s, dqn 85 s, sigma=0.1 never
    assert labels == ["es[sigma=0.01]"] * 2 + ["es_dqn"] * 2 + ["dqn"] * 2 + ["es[sigma=0.1]"] * 2
    first = [c.strip() for c in rows[0].strip("|").split("|")]
    assert first == [
        "1",
        "es[sigma=0.01]",
        "`flappy-a`",
        "100 s",
        "4",
        "25 [10, 40]",
        "25 [4/4]",
        "25,000 [4/4]",
        "Synthetic CPU, 2 usable cores, 8 GiB, 2 parallel runs x 1 thread",
        "0.1.0",
        "`0123456789ab`",
        "`es-bench run protocols/quick/tiny.yaml --out runs/tiny`",
    ]
    assert "not reached [1/4]" in rows[-1]
    assert "Hopper" not in text


def test_regenerating_gives_identical_files(boards, tmp_path):
    dirs, out, _ = boards
    before = _snapshot(out)
    write_leaderboards(list(reversed(dirs)), out)  # input order must not matter
    assert _snapshot(out) == before


def test_shipped_leaderboards_regenerate(tmp_path):
    """The committed leaderboards/*.md are exactly what the committed stores produce."""
    sources = REPO / "leaderboards" / SOURCES_FILENAME
    dirs = [REPO / line for line in sources.read_text().splitlines() if line.strip()]
    missing = [d for d in dirs if not (d / "store.sqlite").exists()]
    assert dirs and not missing, f"leaderboards/{SOURCES_FILENAME} names stores not committed: {missing}"
    out = tmp_path / "leaderboards"
    for page in write_leaderboards(dirs, out):
        if page.suffix == ".md":
            shipped = REPO / "leaderboards" / page.name
            assert shipped.read_bytes() == page.read_bytes(), f"{page.name} is stale; regenerate"
