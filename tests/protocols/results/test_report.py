"""write_report on a store built through the Store API (numbers in synthetic_store's table)."""

from __future__ import annotations

import re

import pytest
from matplotlib import image as mpimg
from support.synthetic_store import add_session, build

from es_bench.errors import ConfigError
from es_bench.protocols.results import stats
from es_bench.protocols.results.report import write_report
from es_bench.protocols.store import RunRecord, Store

MARK_4 = f" ({int(100 * stats.measured_coverage('iqm', 'order_statistic', 4))}% CI)"
"""The coverage mark after an IQM interval over 4 seeds (measured coverage below 93%)."""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    run_dir = build(tmp_path_factory.mktemp("run") / "tiny")
    path = write_report(run_dir)
    return run_dir, path, path.read_text(encoding="utf-8")


def test_pngs_exist_and_are_valid_images(report):
    _, path, text = report
    names = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert {"curves_seconds.png", "curves_steps.png", "grid_final_return.png"} <= set(names)
    for name in names:
        img = mpimg.imread(path.parent / name)
        assert img.ndim == 3 and min(img.shape[:2]) > 200


def test_time_to_threshold_table(report):
    text = report[2]
    # es sigma=0.01, 25%: times 50 30 20 20 -> median (20+30)/2 = 25 s; steps x1000; CPU x2;
    # 4/4 -> Wilson lower bound 4 / (4 + 1.96^2) = 0.51
    assert "| es[sigma=0.01] | 4 | 4/4 [0.51, 1] | 25 [4/4] | 25,000 [4/4] | 50 [4/4] |" in text
    # dqn, 25%: 100 90 80 70 -> 85; es_dqn: 60 50 50 50 -> 50
    assert "| dqn | 4 | 4/4 [0.51, 1] | 85 [4/4] | 85,000 [4/4] | 170 [4/4] |" in text
    assert "| es_dqn | 4 | 4/4 [0.51, 1] | 50 [4/4] | 50,000 [4/4] | 100 [4/4] |" in text
    # es sigma=0.1 reaches 25% once in 4 -> censored median
    assert "| es[sigma=0.1] | 4 | 1/4 [0.046, 0.7] | not reached [1/4] |" in text
    # 50%: es_dqn -, 100, 100, 90 -> sorted 90 100 100 inf -> 100 [3/4]; dqn never
    assert "| es_dqn | 4 | 3/4 [0.3, 0.95] | 100 [3/4] |" in text
    assert "| dqn | 4 | 0/4 [0, 0.49] | not reached [0/4] |" in text


def test_final_return_table(report):
    text = report[2]
    # IQM of 4 = mean of the middle two: (20+30)/2 = 25, (1+2)/2 = 1.5, (6+7)/2 = 6.5
    assert f"| es[sigma=0.01] | 100 s | 4 | 25 [10, 40]{MARK_4} |" in text
    assert f"| es[sigma=0.1] | 100 s | 4 | 1.5 [0, 30]{MARK_4} |" in text
    assert f"| dqn | 100 s | 4 | 6.5 [5, 8]{MARK_4} |" in text
    assert f"| es_dqn | 100 s (incl. ES pretraining 20,000 steps) | 4 | 10.5 [9, 12]{MARK_4} |" in text


def test_probability_of_improvement(report):
    text = report[2]
    # final 9..12 all beat 5..8 -> 1; sooner to 25%: every pretrained time beats every scratch
    # one -> 1; to 50%: 3 pretrained runs beat all 4 censored dqn runs (12), the censored one
    # ties them (4 x 0.5 = 2) -> 14/16 = 0.875
    row = next(line for line in text.splitlines() if line.startswith("| es_dqn | dqn |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "20 s, 20,000 steps"
    # Newcombe score interval of 16/16 pairs at 4 vs 4 seeds: [0.582, 1], not the bootstrap's [1, 1]
    assert cells[3].startswith("1 [0.582, 1]")
    assert cells[4].startswith("1 [0.582, 1]") and cells[5].startswith("1 [0.582, 1]")
    assert cells[6].startswith("0.875 [") and cells[7].startswith("0.875 [")


def test_grid_robustness_and_unfinished(report):
    run_dir, _, text = report
    # es: sigma=0.01 has a finite median, sigma=0.1 not; 4 + 1 of 8 runs reached 25%
    assert "| es | 1/2 | 5/8 | 25 – 25 (×1) | 1.5 – 25 |" in text
    assert "| dqn seed=4 | failed | 1 | RuntimeError: boom |" in text
    assert "16 finished of 17" in text
    # the recorded command, with --out naming the run directory as the report was given it
    assert f"| reproduce | `es-bench run protocols/quick/tiny.yaml --out {run_dir.as_posix()}` |" in text
    assert "| commit | `0123456789ab` |" in text


def test_regenerating_gives_identical_files(report):
    run_dir, path, _ = report
    before = {p.name: p.read_bytes() for p in sorted(path.parent.iterdir())}
    write_report(run_dir)
    after = {p.name: p.read_bytes() for p in sorted(path.parent.iterdir())}
    assert before == after


def test_runs_on_machines_with_other_cpus_are_named(tmp_path):
    run_dir = build(tmp_path / "tiny")
    add_session(run_dir, "entry = 'dqn'", cpu="Other CPU")
    text = write_report(run_dir).read_text(encoding="utf-8")
    assert "⚠ mixed machines: the finished runs ran on 2 CPUs (Other CPU; Synthetic CPU)" in text


def test_one_machine_is_not_mixed(report):
    assert "mixed machines" not in report[2]


def test_store_without_finished_runs(tmp_path):
    with Store(tmp_path, create=True) as store:
        store.register_runs([RunRecord("r1", "es seed=0", "es", "ESAlgo", 0, 0, {}, None, {})])
    text = write_report(tmp_path).read_text(encoding="utf-8")
    assert "No finished runs yet." in text
    assert "| es seed=0 | pending | 0 |  |" in text


def test_missing_store_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no results store"):
        write_report(tmp_path)


def test_provenance_fields_read_the_collected_layout():
    import es_bench
    from es_bench.protocols.execution.provenance import collect
    from es_bench.protocols.results.loading import provenance_fields

    fields = provenance_fields(collect(threads_per_run=1, jobs=2))
    assert fields["es_bench"] == es_bench.__version__
    assert "usable cores" in fields["hardware"] and "2 parallel runs x 1 thread" in fields["hardware"]
    assert provenance_fields({}) == {"es_bench": "?", "commit": "?", "hardware": "?"}
    dirty = provenance_fields({"git": {"commit": "abcdef0123456789", "dirty": True}})
    assert dirty["commit"] == "abcdef012345+dirty"


def test_budget_text():
    from es_bench.protocols.results.loading import budget_text

    protocol = {
        "budget": {"timesteps": 1_000_000, "seconds": 3600.0},
        "algorithms": {
            "es": {"budget": None},
            "ppo": {"budget": {"timesteps": 500_000}, "pretrain": None},
            "es_ppo": {"pretrain": {"timesteps": 200_000, "counts_toward_budget": False}},
        },
    }
    assert budget_text(protocol, "es") == "1,000,000 steps or 3600 s"
    assert budget_text(protocol, "ppo") == "500,000 steps"
    assert budget_text(protocol, "es_ppo") == (
        "1,000,000 steps or 3600 s (plus ES pretraining 200,000 steps)"
    )
    assert budget_text({}, "x") == "?"
