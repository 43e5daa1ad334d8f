"""Claims files: every test and verdict of es_bench.protocols.results.claims on a synthetic store.

The synthetic store (tests/support/synthetic_store.py) has, to 25% (return 5), es[sigma=0.01]
at 20-50 s on all four seeds, es[sigma=0.1] on one seed of four, dqn at 70-100 s on all four;
final returns 10-40 (es[sigma=0.01]), 0-30 (es[sigma=0.1]), 5-8 (dqn).
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
import scipy.stats as sps

from es_bench.errors import ConfigError
from es_bench.protocols.results import stats
from es_bench.protocols.results.claims import (
    ClaimsFile,
    Verdict,
    grade_claims,
    load_claims,
    render_findings,
    write_findings,
)
from es_bench.protocols.store import RunRecord, Store
from tests.support import synthetic_store


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("claims")
    synthetic_store.build(root / "store")
    pending = RunRecord("pending-ppo-0", "ppo seed=0", "ppo", "PPO", 0, 0, {}, None, {"entry": "ppo"})
    with Store(root / "store") as store:
        store.register_runs([pending])
    return root


def _spec(*claims: dict) -> ClaimsFile:
    return ClaimsFile.model_validate({"rule": "the rule", "claims": list(claims)})


def _grade(base: Path, **claim: object) -> str:
    claim = {"id": "c", "paper": "a claim", "run_dir": "store", **claim}
    (verdict,) = grade_claims(_spec(claim), base)
    return verdict.verdict


def test_sooner_confirmed_and_refuted_by_the_newcombe_interval(base: Path) -> None:
    # every es[sigma=0.01] seed reaches 25% before every dqn seed: P = 1 with 4 v 4 seeds
    low, _ = stats.newcombe_interval(1.0, 4, 4)
    assert low > 0.5
    assert _grade(base, test="sooner", a="es[sigma=0.01]", b="dqn").startswith("**confirmed** (steps)")
    assert _grade(base, test="sooner", a="dqn", b="es[sigma=0.01]").startswith("**refuted** (steps)")


def _sparse_sooner(base: Path, needed_timesteps: int) -> Verdict:
    """Grade es[sigma=0.1] (1 seed of 4 reaches 25%) against dqn, costing ``needed_timesteps``."""
    spec = _spec(
        {"id": "c", "paper": "p", "test": "sooner", "run_dir": "store", "a": "es[sigma=0.1]", "b": "dqn",
         "needed_timesteps": needed_timesteps}
    )
    (v,) = grade_claims(spec, base)
    assert v.verdict == "not testable at this budget"
    return v


def test_sooner_is_not_testable_when_a_side_reached_it_in_half_its_seeds_or_less(base: Path) -> None:
    v = _sparse_sooner(base, 1_000_000)
    assert "es[sigma=0.1] reached 25% in at most half of the seeds" in v.measured
    # the cost of a budget that would test it, from the runs' measured CPU seconds per env step:
    # 200 CPU s / 100,000 steps = 2 ms a step, x 1M steps x 4 seeds = 8,000 CPU s = 2.222 CPU h
    assert "es[sigma=0.1] 2.222 CPU h" in v.measured


def test_a_needed_budget_the_runs_already_had_is_not_costed(base: Path) -> None:
    # the synthetic runs trained 100,000 env steps: a "needed" budget of 100,000 was tried already
    v = _sparse_sooner(base, 100_000)
    assert "every run already trained at least 100,000 env steps" in v.measured
    assert "a larger budget is needed" in v.measured
    assert "CPU h" not in v.measured


def test_a_no_effect_claim_is_refuted_by_a_confirmed_effect(base: Path) -> None:
    verdict = _grade(base, test="sooner", a="es[sigma=0.01]", b="dqn", expect="no_effect")
    assert verdict.startswith("**refuted** (steps)")


def test_higher_final(base: Path) -> None:
    assert _grade(base, test="higher_final", a="es[sigma=0.01]", b="dqn") == "**confirmed**"
    assert _grade(base, test="higher_final", a="dqn", b="es[sigma=0.01]") == "**refuted**"


def test_hyper_sensitive_counts_every_grid_run(base: Path) -> None:
    spec = _spec(
        {"id": "c", "paper": "p", "test": "hyper_sensitive", "run_dir": "store", "a": "es", "b": "dqn"}
    )
    (v,) = grade_claims(spec, base)
    assert "es 5/8 (2 configurations), dqn 4/4 (1 configurations)" in v.measured
    # P(a dqn run reaches it and an es run does not) = (4 x 3 + 0.5 x 4 x 5) / 32 = 0.6875
    assert "0.69 [" in v.measured
    low, high = stats.newcombe_interval(0.6875, 4, 8)
    assert low < 0.5 < high
    assert v.verdict == "**inconclusive**"


def test_seed_sensitive_uses_brown_forsythe(base: Path) -> None:
    p_value = sps.levene([10, 20, 30, 40], [5, 6, 7, 8], center="median").pvalue
    expected = "**confirmed**" if p_value < 0.05 else "**inconclusive**"
    assert _grade(base, test="seed_sensitive", a="es[sigma=0.01]", b="dqn") == expected


def test_a_threshold_at_or_below_the_trivial_return_tests_nothing(tmp_path: Path) -> None:
    # trivial return 7: the 25% threshold (return 5) needs no learning, the 50% one (10) does
    synthetic_store.build(tmp_path / "store", trivial=7.0)
    for test, a, b in (("sooner", "es[sigma=0.01]", "dqn"), ("seed_sensitive", "es[sigma=0.01]", "dqn"),
                       ("hyper_sensitive", "es", "dqn")):
        spec = _spec({"id": "c", "paper": "p", "test": test, "run_dir": "store", "a": a, "b": b})
        (v,) = grade_claims(spec, tmp_path)
        assert v.verdict == "not testable at this threshold", test
        assert "25% of optimal is a return of 5, at or below the trivial return 7" in v.measured
        assert "the claim needs a higher fraction" in v.measured
    # at 50% the same claim is graded by the budget rule: dqn never reaches return 10
    spec = _spec({"id": "c", "paper": "p", "test": "sooner", "run_dir": "store", "a": "es[sigma=0.01]",
                  "b": "dqn", "fraction": 0.5})
    (v,) = grade_claims(spec, tmp_path)
    assert v.verdict == "not testable at this budget"
    assert "dqn reached 50% in at most half of the seeds" in v.measured


def test_the_evidence_names_only_the_sessions_that_ran_the_claims_runs(tmp_path: Path) -> None:
    # a second session, from a dirty tree at another commit, ran es_dqn seeds 0-1 only
    synthetic_store.build(tmp_path / "store")
    synthetic_store.add_session(
        tmp_path / "store", "entry = 'es_dqn' AND seed < 2", dirty=True, commit="fedcba987654"
    )

    def evidence(a: str) -> str:
        claim = {"id": "c", "paper": "p", "test": "higher_final", "run_dir": "store", "a": a, "b": "dqn"}
        spec = _spec(claim)
        (v,) = grade_claims(spec, tmp_path)
        return v.evidence

    assert "commit `0123456789ab`; clean commit, uncontended" in evidence("es[sigma=0.01]")
    assert "commit `0123456789ab`, `fedcba987654+dirty`; ⚠ dirty tree" in evidence("es_dqn")


def _mixed(tmp_path: Path, stop_reason: str, cpu: str | None = "Other CPU") -> Path:
    """The synthetic store with its dqn runs run by a second session on ``cpu``."""
    synthetic_store.build(tmp_path / "store")
    synthetic_store.add_session(tmp_path / "store", "entry = 'dqn'", cpu=cpu)
    synthetic_store.set_stop_reason(tmp_path / "store", stop_reason)
    return tmp_path


def test_mixed_machines_withhold_the_seconds_of_a_step_budget(tmp_path: Path) -> None:
    base = _mixed(tmp_path, "timesteps")
    claim = {"id": "c", "paper": "p", "test": "sooner", "run_dir": "store", "a": "es[sigma=0.01]", "b": "dqn"}
    (steps,) = grade_claims(_spec(claim), base)
    assert steps.verdict == (
        "**confirmed** (steps); in seconds not compared (runs on 2 machines: Other CPU; Synthetic CPU)"
    )
    assert "⚠ mixed machines [Other CPU; Synthetic CPU]: seconds not comparable" in steps.evidence
    (seconds,) = grade_claims(_spec({**claim, "clock": "seconds"}), base)
    assert seconds.verdict.startswith("not testable on mixed machines (seconds); in env steps confirmed")
    # a final-return claim at a step budget does not depend on the machine
    assert _grade(base, test="higher_final", a="es[sigma=0.01]", b="dqn").startswith("**")


def test_a_seconds_budget_on_mixed_machines_grades_nothing(tmp_path: Path) -> None:
    # the synthetic runs stop at their 100-s budget: on another CPU it buys other env steps
    base = _mixed(tmp_path, "seconds")
    claim = {"id": "c", "paper": "p", "run_dir": "store", "a": "es[sigma=0.01]", "b": "dqn"}
    for test in ("sooner", "higher_final", "seed_sensitive"):
        (v,) = grade_claims(_spec({**claim, "test": test}), base)
        assert v.verdict == "not testable on mixed machines", test
        assert "es[sigma=0.01], dqn: runs stopped by a seconds budget, on 2 machines" in v.measured
    # the same comparison within one machine is graded
    (one,) = grade_claims(_spec({**claim, "test": "sooner", "b": "es_dqn"}), base)
    assert one.verdict.startswith("**")


def test_a_session_that_recorded_no_machine_is_not_another_machine(tmp_path: Path) -> None:
    base = _mixed(tmp_path, "seconds", cpu=None)
    assert _grade(base, test="sooner", a="es[sigma=0.01]", b="dqn").startswith("**confirmed** (steps)")


def test_plateau_needs_a_flat_curve(base: Path) -> None:
    # the synthetic returns grow linearly to the end: never flat
    assert _grade(base, test="plateau", a="es[sigma=0.01]", value=40) == "not testable at this budget"


def test_pending_runs_and_missing_stores_are_not_yet_run(base: Path) -> None:
    assert _grade(base, test="sooner", a="ppo", b="dqn") == "not yet run"
    spec = _spec({"id": "c", "paper": "p", "test": "sooner", "run_dir": "nowhere", "a": "x", "b": "y"})
    (v,) = grade_claims(spec, base)
    assert (v.verdict, v.measured) == ("not yet run", "no store at `nowhere` yet")


def test_an_unknown_configuration_names_what_the_store_holds(base: Path) -> None:
    with pytest.raises(ConfigError, match=r"configuration 'es' is not in 'store'; it holds dqn, es\[sigma"):
        _grade(base, test="sooner", a="es", b="dqn")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("rule: r\nclaims: [{id: c, paper: p, test: sooner, run_dir: d, a: x}]", "give b"),
        ("rule: r\nclaims: [{id: c, paper: p, test: fastest, run_dir: d, a: x, b: y}]", "claims.0.test"),
        ("rule: r\nclaims: [{id: c, paper: p, test: plateau, run_dir: d, a: x}]", "needs the value"),
        ("rule: [unclosed", "is not valid YAML"),
    ],
)
def test_bad_claims_files_get_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "claims.yaml"
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    with pytest.raises(ConfigError, match=message) as info:
        load_claims(path)
    assert "\n" not in str(info.value)


def test_the_page_holds_the_rule_and_a_row_per_claim_and_is_deterministic(base: Path, tmp_path: Path) -> None:
    claims = tmp_path / "claims.yaml"
    claims.write_text(
        "rule: Written before the runs.\nclaims:\n"
        "  - {id: a, paper: ES sooner, test: sooner, run_dir: store, a: 'es[sigma=0.01]', b: dqn}\n"
        "  - {id: b, paper: DQN higher, test: higher_final, run_dir: store, a: dqn, b: 'es[sigma=0.01]'}\n",
        encoding="utf-8",
    )
    first = write_findings(claims, tmp_path / "FINDINGS.md", base).read_text(encoding="utf-8")
    second = render_findings(load_claims(claims), grade_claims(load_claims(claims), base))
    assert first == second
    assert "Written before the runs." in first
    rows = [line for line in first.splitlines() if line.startswith("| ")]
    assert [r.split(" | ")[0] for r in rows] == ["| #", "| 1", "| 2"]
    assert "| ES sooner |" in first and "| DQN higher |" in first


def test_the_cli_prints_the_page_and_refuses_a_directory_for_out(base: Path, tmp_path: Path, capsys) -> None:
    from es_bench.cli.main import main

    claims = tmp_path / "claims.yaml"
    claims.write_text(
        "rule: R.\nclaims:\n"
        "  - {id: a, paper: P, test: sooner, run_dir: store, a: dqn, b: 'es[sigma=0.01]'}\n",
        encoding="utf-8",
    )
    assert main(["claims", str(claims), "--base", str(base)]) == 0
    assert "| 1 | P |" in capsys.readouterr().out
    assert main(["claims", str(claims), "--base", str(base), "--out", str(tmp_path)]) == 2
    assert "is a directory; give a file" in capsys.readouterr().err


def test_a_configuration_with_runs_still_to_run_is_not_graded(tmp_path: Path) -> None:
    synthetic_store.build(tmp_path / "store")
    extra = RunRecord("pending-dqn-9", "dqn seed=9", "dqn", "DQN", 9, 0, {}, None, {"entry": "dqn", "s": 9})
    with Store(tmp_path / "store") as store:
        store.register_runs([extra])
    spec = _spec(
        {"id": "c", "paper": "p", "test": "sooner", "run_dir": "store", "a": "es[sigma=0.01]", "b": "dqn"}
    )
    (v,) = grade_claims(spec, tmp_path)
    assert v.verdict == "not yet run"
    assert "dqn: 4 of 5 runs finished" in v.measured  # the failed seed-4 run is not waiting


@pytest.mark.parametrize(
    ("low", "high", "shown"),
    [
        (0.0, 0.4990, "0.00 [0.00, 0.499]"),  # row 13's bound: below 0.5, so it must not read 0.50
        (0.5004, 0.90, "0.00 [0.5004, 0.90]"),
        (0.5, 0.79, "0.00 [0.50, 0.79]"),  # a bound that is 0.5 keeps two digits
        (0.21, 0.505, "0.00 [0.21, 0.51]"),  # one that only rounds near 0.5 too
    ],
)
def test_a_bound_that_rounds_to_one_half_gets_the_digits_that_show_its_side(
    low: float, high: float, shown: str
) -> None:
    from es_bench.protocols.results.claims import _p

    assert _p(stats.Estimate(0.0, low, high)) == shown
