"""Grade a paper's claims against stored results, by a rule written before the runs.

A claims file (YAML) names, for each claim, the test that checks it, the run directories and
the configurations (group labels such as ``es[sigma=0.05]`` or ``dqn_tuned``, or entry names
for grid tests) it compares. :func:`grade_claims` reads the stores read-only, computes the
numbers with the same functions every table uses (:mod:`.summary`, :mod:`.stats`) and gives
each claim one verdict:

* **not yet run**: a side has no finished run (its runs are pending in the store);
* **not testable at this budget**: a side reached the threshold in at most half of its seeds
  (and, for final-return tests, its curve did not flatten above the trivial return), with the
  measured cost of a budget that would test it when the claim names one;
* **not testable at this threshold**: the claim's threshold (``fraction`` of optimal) is at or
  below the trivial return stored with it (what standing still earns, for example), so reaching
  it says nothing about learning; the claim needs a higher ``fraction``;
* **not testable on mixed machines**: the compared runs ran on machines with different CPUs
  and the answer depends on the machine: the claim is graded in seconds, or a side's runs were
  stopped by a seconds budget (``budget.seconds``), which buys more env steps on a faster CPU.
  (Env-step verdicts of step budgets stand; only their seconds comparison is withheld.)
* **confirmed** / **refuted**: the 95% interval of the effect excludes "no difference" in the
  claim's / the opposite direction;
* **inconclusive**: testable, but the interval includes "no difference".

The tests:

``sooner``
    ``a`` reaches ``fraction`` of optimal sooner than ``b``: P(a sooner) with its Newcombe
    interval at the two groups' common horizon, on env steps and on training seconds (each
    graded; the claim's ``clock`` gives the headline verdict).
``higher_final``
    ``a``'s final return is higher than ``b``'s: P(a higher) with its Newcombe interval.
``hyper_sensitive``
    entry ``a`` is more sensitive to its hyperparameter grid than entry ``b``: over all grid
    runs, P(a run of ``b`` reaches the threshold while one of ``a`` does not) (Newcombe); the
    per-configuration median final returns are shown beside it.
``seed_sensitive``
    ``a`` varies more across seeds than ``b``: the Brown–Forsythe test (Levene's test around
    the median, ``scipy.stats.levene(center="median")``) on the final returns at the 5% level,
    the direction given by the interquartile ranges.
``plateau``
    ``a``'s curve flattens near ``value``: testable once the curve has flattened; confirmed
    when the final-return IQM interval holds ``value``, refuted when it does not.

A claim that something does *not* help (``expect: no_effect``) is refuted when the effect is
confirmed, confirmed when the opposite effect is, and otherwise "no effect detected", which is
weaker than confirmed: the interval still allows an effect.

``render_findings`` writes the rule and one table row per claim; the output depends on the
stores only, so it regenerates byte for byte.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import scipy.stats as sps
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from es_bench.errors import ConfigError
from es_bench.protocols.results import stats
from es_bench.protocols.results.conditions import (
    contended_runs,
    dirty_sessions,
    machines,
    mixed_machines_text,
    seconds_capped,
    trivial_crossing,
    trivial_return,
)
from es_bench.protocols.results.formatting import format_fraction, format_number, markdown_table
from es_bench.protocols.results.loading import Group, Results, budget_text, distinct_provenance, load_results
from es_bench.protocols.results.summary import (
    GroupSummary,
    compare_pretrained,
    summarize,
)
from es_bench.protocols.store import write_atomic

TestName = Literal["sooner", "higher_final", "hyper_sensitive", "seed_sensitive", "plateau"]
FLAT_SHARE = 0.05
"""A curve has *flattened* when its seed-median return moved by less than this share of the
optimal return over the last half of its evaluations (and ended above the trivial return)."""
LEVEL = 0.05
"""Significance level of the Brown–Forsythe test (the intervals are 95%)."""
TRIVIAL_THRESHOLD = "not testable at this threshold"
"""The verdict of a claim whose threshold is at or below the trivial return."""
MIXED_MACHINES = "not testable on mixed machines"
"""The verdict of a claim whose answer depends on the machine while its runs ran on several:
one graded in seconds, or one where a seconds budget stopped runs (what it buys in env steps
depends on the CPU)."""


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Claim(_Spec):
    """One claim of the paper and how it is tested."""

    id: str = Field(min_length=1)
    paper: str = Field(min_length=1, description="the claim, as the paper makes it")
    test: TestName
    run_dir: str = Field(min_length=1)
    b_run_dir: str | None = None
    a: str = Field(min_length=1)
    fraction: float = Field(default=0.25, gt=0, le=1)
    clock: Literal["steps", "seconds"] = "steps"
    b: str | None = None
    expect: Literal["holds", "no_effect"] = "holds"
    value: float | None = None
    needed_timesteps: int | None = Field(default=None, gt=0)
    note: str = ""


    @model_validator(mode="after")
    def _needs_b(self) -> Claim:
        if self.test != "plateau" and self.b is None:
            raise ValueError(f"test {self.test!r} compares two sides: give b")
        if self.test == "plateau" and self.value is None:
            raise ValueError("test 'plateau' needs the value the paper says the curve flattens at")
        return self


class ClaimsFile(_Spec):
    """A claims file: the grading rule (text) and the claims."""

    title: str = "Findings"
    rule: str = Field(min_length=1)
    claims: list[Claim] = Field(min_length=1)


@dataclass(frozen=True)
class Verdict:
    """The graded claim: its verdict, the numbers behind it and where they come from."""

    claim: Claim
    verdict: str
    measured: str
    evidence: str


def load_claims(path: str | Path) -> ClaimsFile:
    """Read and validate a claims file.

    Raises:
        ConfigError: If the file is missing, not YAML, or does not match the schema.
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"cannot read the claims file {str(path)!r}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "cannot be parsed"
        raise ConfigError(
            f"the claims file {str(path)!r} is not valid YAML{where}: {problem}; fix the YAML"
        ) from None
    try:
        return ClaimsFile.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(top level)"
        msg = " ".join(str(first["msg"]).split())
        raise ConfigError(
            f"claims file {str(path)!r}: {where}: {msg}; see docs/reports.md (claims files)"
        ) from None


# ----------------------------------------------------------------------------- selection
def _groups(results: Results, name: str, *, entry: bool) -> list[Group]:
    """The groups labelled ``name`` (or, with ``entry``, every grid point of entry ``name``)."""
    found = [g for g in results.groups if (g.entry if entry else g.label) == name]
    if not found:
        known = sorted({g.entry if entry else g.label for g in results.groups})
        raise ConfigError(
            f"{'entry' if entry else 'configuration'} {name!r} is not in {results.name!r}; "
            f"it holds {', '.join(known)}"
        )
    return found


def _flattened(group: Group, optimal: float | None, trivial: float | None) -> bool:
    """Whether the group's seed-median curve moved less than FLAT_SHARE of optimal late on."""
    if not group.runs or optimal is None or not math.isfinite(optimal) or optimal <= 0:
        return False
    n = min(len(r.curve) for r in group.runs)
    if n < 4:
        return False
    returns = np.array([[p.return_mean for p in r.curve[:n]] for r in group.runs])
    median = np.median(returns, axis=0)
    late = median[n // 2 :]
    if trivial is not None and median[-1] <= trivial:
        return False
    return float(late.max() - late.min()) < FLAT_SHARE * optimal


def _optimal(results: Results) -> float | None:
    ref = results.protocol.get("reference") if isinstance(results.protocol, dict) else None
    threshold = results.protocol.get("threshold") if isinstance(results.protocol, dict) else None
    for source in (threshold, ref):
        if isinstance(source, dict):
            inner = source.get("reference") if "reference" in source else source
            if isinstance(inner, dict) and isinstance(inner.get("optimal"), (int, float)):
                return float(inner["optimal"])
    return None


def _trivial_reason(claim: Claim, groups: Sequence[Group]) -> str | None:
    """Why the claim's threshold tests nothing, when it is at or below the trivial return.

    A threshold that the trivial policy already earns (Hopper's 25%: balancing in place) is
    reached by runs that have learned nothing, so counting crossings of it would grade noise.
    """
    f = claim.fraction
    for g in groups:
        crossing = trivial_crossing(g.runs, f)
        if crossing is not None:
            threshold, trivial = crossing
            return (
                f"{format_fraction(f)} of optimal is a return of {_n(threshold)}, at or below the "
                f"trivial return {_n(trivial)} ({g.label}): reaching it needs no learning; "
                "the claim needs a higher fraction"
            )
    return None


def _optimal_from_thresholds(group: Group, fraction: float, definition: str) -> float | None:
    """The optimal return implied by a stored threshold (``paper``: threshold / fraction)."""
    for r in group.runs:
        t = r.thresholds.get(fraction)
        if t is not None and definition == "paper":
            return t.threshold / fraction
    return None


# ----------------------------------------------------------------------------- formatting
def _n(value: float) -> str:
    return format_number(value, 4)


def _steps(value: float) -> str:
    return f"{value:,.0f}" if math.isfinite(value) else "not reached"


def _p(estimate: stats.Estimate) -> str:
    return f"{estimate.value:.2f} [{_bound(estimate.low)}, {_bound(estimate.high)}]"


def _bound(value: float) -> str:
    """An interval bound to 2 decimals, with more where 2 would show 0.50 for a bound that is not.

    The verdict compares the bounds with 0.5 strictly, so a bound of 0.4990 printed as ``0.50``
    would read as touching 0.5 beside a verdict that says it does not.
    """
    for digits in range(2, 7):
        text = f"{value:.{digits}f}"
        if value == 0.5 or text.rstrip("0") != "0.5":
            return text
    return text


def _direction(estimate: stats.Estimate) -> str:
    """``confirmed`` (interval above 0.5), ``refuted`` (below) or ``inconclusive``."""
    if estimate.low > 0.5:
        return "confirmed"
    if estimate.high < 0.5:
        return "refuted"
    return "inconclusive"


def _graded(direction: str, expect: str) -> str:
    """The claim's verdict from the effect's direction (``no_effect`` claims invert it)."""
    if expect == "holds":
        return direction
    return {"confirmed": "refuted", "refuted": "confirmed", "inconclusive": "no effect detected"}[direction]


def _seeds(groups: Sequence[Group]) -> str:
    seeds = sorted({s for g in groups for s in g.seeds})
    if not seeds:
        return "none finished"
    if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return "seeds " + ", ".join(map(str, seeds))


def _evidence(results: Results, groups: Sequence[Group], budget: str) -> str:
    """Where the groups' numbers come from: the commits and conditions of the sessions that ran them."""
    sessions = results.group_sessions(*groups)
    commits = sorted({p.get("commit", "?") for p in distinct_provenance(sessions)})
    contended = contended_runs(groups)
    n_runs = sum(len(g.runs) for g in groups)
    conditions = []
    if dirty_sessions(results, sessions):
        conditions.append("⚠ dirty tree")
    if contended:
        conditions.append(f"⚠ contended [{len(contended)}/{n_runs} runs]: seconds overstate")
    mixed = mixed_machines_text(machines([(results, groups)]))
    if mixed:
        conditions.append(f"{mixed}: seconds not comparable")
    state = "; ".join(conditions) if conditions else "clean commit, uncontended"
    return (
        f"`{results.name}` (`{results.protocol_name}`), {budget}, {_seeds(groups)}, "
        f"commit {', '.join(f'`{c}`' for c in commits)}; {state}"
    )


def _pair_evidence(ra: Results, ga: Sequence[Group], rb: Results, gb: Sequence[Group]) -> str:
    """The evidence of both sides: one store's (with both sides' runs), or each store's."""
    if rb is ra:
        budgets = dict.fromkeys([_budget(ra, ga[0]), _budget(ra, gb[0])])
        return _evidence(ra, [*ga, *gb], " / ".join(budgets))
    return _evidence(ra, ga, _budget(ra, ga[0])) + "; " + _evidence(rb, gb, _budget(rb, gb[0]))


def _budget(results: Results, group: Group) -> str:
    return f"budget {budget_text(results.protocol, group.entry, group.grid_point)}"


def _cost(claim: Claim, groups: Sequence[Group]) -> str:
    """The measured CPU cost of a budget that would test the claim (``needed_timesteps``).

    Where every run already trained ``needed_timesteps`` env steps, that budget has been tried
    and did not test the claim: the text says so instead of costing it.
    """
    if claim.needed_timesteps is None:
        return ""
    trained = [r.final.timesteps for g in groups for r in g.runs]
    if trained and min(trained) >= claim.needed_timesteps:
        return (
            f"; every run already trained at least {claim.needed_timesteps:,} env steps "
            "(the claim's needed_timesteps): a larger budget is needed"
        )
    parts = []
    for g in groups:
        per_step = [r.final.cpu_seconds / r.final.timesteps for r in g.runs if r.final.timesteps > 0]
        if not per_step:
            continue
        hours = float(np.median(per_step)) * claim.needed_timesteps * max(len(g.runs), 1) / 3600
        parts.append(f"{g.label} {_n(hours)} CPU h")
    if not parts:
        return ""
    return (
        f"; a budget of {claim.needed_timesteps:,} env steps at these seeds would cost "
        f"{', '.join(parts)} here (measured CPU s per env step)"
    )


# ----------------------------------------------------------------------------- tests
def _pending(claim: Claim, sides: Sequence[tuple[Results, Sequence[Group]]]) -> Verdict | None:
    """``not yet run`` while a side has no finished run or runs still to run.

    Part of a configuration's seeds is never graded: the rule reads all of them.
    """
    for results, groups in sides:
        waiting = [r for g in groups for r in g.unfinished if r.status != "failed"]
        if waiting and any(g.runs for g in groups):
            done = sum(len(g.runs) for g in groups)
            label = ", ".join(g.label for g in groups[:3]) + (" ..." if len(groups) > 3 else "")
            return Verdict(
                claim,
                "not yet run",
                f"{label}: {done} of {done + len(waiting)} runs finished in `{results.name}`; "
                "graded once all have",
                f"`{results.name}` (`{results.protocol_name}`): rerun the protocol on the directory "
                "to finish them",
            )
        if not any(g.runs for g in groups):
            waiting = sum(len(g.unfinished) for g in groups)
            label = ", ".join(g.label for g in groups[:3]) + (" ..." if len(groups) > 3 else "")
            return Verdict(
                claim,
                "not yet run",
                f"{label}: no finished run; {waiting} runs pending in `{results.name}`",
                f"`{results.name}` (`{results.protocol_name}`): its runs are registered and pending; "
                "rerun the protocol on the directory to fill them",
            )
    return None


def _reach_text(s: GroupSummary, fraction: float, clock: str) -> str:
    t = s.thresholds[fraction]
    median = t.steps if clock == "steps" else t.seconds
    value = _steps(median.median) if clock == "steps" else (
        f"{_n(median.median)} s" if median.reached else "not reached"
    )
    return f"{value} [{median.n_success}/{median.n_total}]"


def _reached_half(s: GroupSummary, fraction: float) -> bool:
    return s.thresholds[fraction].steps.reached


def _sooner(claim: Claim, ra: Results, rb: Results) -> Verdict:
    (ga,), (gb,) = _groups(ra, claim.a, entry=False), _groups(rb, claim.b, entry=False)
    pending = _pending(claim, [(ra, [ga]), (rb, [gb])])
    if pending:
        return pending
    f = claim.fraction
    sa, sb = summarize(ga, [f]), summarize(gb, [f])
    pair = compare_pretrained(ga, gb, [f])
    pct = format_fraction(f)
    measured = (
        f"to {pct}: {ga.label} {_reach_text(sa, f, 'steps')} env steps, {_reach_text(sa, f, 'seconds')}; "
        f"{gb.label} {_reach_text(sb, f, 'steps')} env steps, {_reach_text(sb, f, 'seconds')}; "
        f"P({ga.label} sooner) in env steps {_p(pair.faster_steps[f])}, in seconds {_p(pair.faster[f])}"
    )
    evidence = _pair_evidence(ra, [ga], rb, [gb])
    trivial = _trivial_reason(claim, [ga, gb])
    if trivial:
        return Verdict(claim, TRIVIAL_THRESHOLD, f"{measured}; {trivial}", evidence)
    if not (_reached_half(sa, f) and _reached_half(sb, f)):
        short = [g.label for g, s in ((ga, sa), (gb, sb)) if not _reached_half(s, f)]
        return Verdict(
            claim,
            "not testable at this budget",
            measured + f"; {', '.join(short)} reached {pct} in at most half of the seeds"
            + _cost(claim, [ga, gb]),
            evidence,
        )
    by_steps = _graded(_direction(pair.faster_steps[f]), claim.expect)
    cpus = machines([(ra, [ga]), (rb, [gb])])
    if len(cpus) > 1:
        withheld = f"not compared (runs on {len(cpus)} machines: {'; '.join(cpus)})"
        if claim.clock == "seconds":
            verdict = f"{MIXED_MACHINES} (seconds); in env steps {by_steps}, in seconds {withheld}"
        else:
            verdict = f"**{by_steps}** (steps); in seconds {withheld}"
        return Verdict(claim, verdict, measured, evidence)
    by_seconds = _graded(_direction(pair.faster[f]), claim.expect)
    headline = by_steps if claim.clock == "steps" else by_seconds
    verdict = f"**{headline}** ({claim.clock}); in env steps {by_steps}, in seconds {by_seconds}"
    return Verdict(claim, verdict, measured, evidence)


def _higher_final(claim: Claim, ra: Results, rb: Results) -> Verdict:
    (ga,), (gb,) = _groups(ra, claim.a, entry=False), _groups(rb, claim.b, entry=False)
    pending = _pending(claim, [(ra, [ga]), (rb, [gb])])
    if pending:
        return pending
    f = claim.fraction
    sa, sb = summarize(ga, [f]), summarize(gb, [f])
    pair = compare_pretrained(ga, gb, [f])
    measured = (
        f"final return IQM {ga.label} {sa.final_return.format()}, {gb.label} {sb.final_return.format()}; "
        f"P({ga.label} higher) {_p(pair.final_return)}"
    )
    evidence = _pair_evidence(ra, [ga], rb, [gb])
    testable = []
    for results, g, s in ((ra, ga, sa), (rb, gb, sb)):
        definition = str((results.protocol.get("threshold") or {}).get("definition", "random_offset"))
        optimal = _optimal_from_thresholds(g, f, definition) or _optimal(results)
        testable.append(_reached_half(s, f) or _flattened(g, optimal, trivial_return(g.runs, f)))
    if not all(testable):
        return Verdict(
            claim,
            "not testable at this budget",
            measured + "; a side neither reached the threshold in more than half of its seeds nor "
            "flattened" + _cost(claim, [ga, gb]),
            evidence,
        )
    return Verdict(claim, f"**{_graded(_direction(pair.final_return), claim.expect)}**", measured, evidence)


def _hyper_sensitive(claim: Claim, ra: Results, rb: Results) -> Verdict:
    ga, gb = _groups(ra, claim.a, entry=True), _groups(rb, claim.b, entry=True)
    pending = _pending(claim, [(ra, ga), (rb, gb)])
    if pending:
        return pending
    f = claim.fraction
    pct = format_fraction(f)

    def reached(groups: Sequence[Group]) -> list[float]:
        return [float(bool(r.thresholds.get(f) and r.thresholds[f].reached)) for g in groups for r in g.runs]

    def config_medians(groups: Sequence[Group]) -> list[float]:
        return [float(np.median([r.final.final_return_mean for r in g.runs])) for g in groups if g.runs]

    xa, xb = reached(ga), reached(gb)
    # the claim "a is more sensitive" is confirmed when b's runs reach the threshold more often
    p = stats.probability_of_improvement_ci(xb, xa)
    ma, mb = config_medians(ga), config_medians(gb)
    measured = (
        f"grid runs reaching {pct}: {claim.a} {int(sum(xa))}/{len(xa)} ({len(ga)} configurations), "
        f"{claim.b} {int(sum(xb))}/{len(xb)} ({len(gb)} configurations); P(a {claim.b} run reaches it "
        f"and a {claim.a} run does not, ties half) {_p(p)}; per-configuration median final returns "
        f"{claim.a} {_n(min(ma))}-{_n(max(ma))}, {claim.b} {_n(min(mb))}-{_n(max(mb))}"
    )
    evidence = _pair_evidence(ra, ga, rb, gb)
    trivial = _trivial_reason(claim, [*ga, *gb])
    if trivial:
        return Verdict(claim, TRIVIAL_THRESHOLD, f"{measured}; {trivial}", evidence)
    return Verdict(claim, f"**{_graded(_direction(p), claim.expect)}**", measured, evidence)


def _iqr(values: Sequence[float]) -> float:
    q1, q3 = np.percentile(values, [25, 75])
    return float(q3 - q1)


def _seed_sensitive(claim: Claim, ra: Results, rb: Results) -> Verdict:
    (ga,), (gb,) = _groups(ra, claim.a, entry=False), _groups(rb, claim.b, entry=False)
    pending = _pending(claim, [(ra, [ga]), (rb, [gb])])
    if pending:
        return pending
    f = claim.fraction
    sa, sb = summarize(ga, [f]), summarize(gb, [f])
    fa = [r.final.final_return_mean for r in ga.runs]
    fb = [r.final.final_return_mean for r in gb.runs]
    evidence = _pair_evidence(ra, [ga], rb, [gb])
    if len(fa) < 3 or len(fb) < 3:
        return Verdict(
            claim,
            "not testable at this budget",
            f"{len(fa)} and {len(fb)} seeds: too few to compare spreads",
            evidence,
        )
    p_value = float(sps.levene(fa, fb, center="median").pvalue)
    iqr_a, iqr_b = _iqr(fa), _iqr(fb)
    measured = (
        f"final-return IQR across seeds {ga.label} {_n(iqr_a)} (range {_n(min(fa))}-{_n(max(fa))}, "
        f"{len(fa)} seeds), {gb.label} {_n(iqr_b)} (range {_n(min(fb))}-{_n(max(fb))}, {len(fb)} seeds); "
        f"Brown–Forsythe p = {p_value:.3g}"
    )
    trivial = _trivial_reason(claim, [ga, gb])
    if trivial:
        return Verdict(claim, TRIVIAL_THRESHOLD, f"{measured}; {trivial}", evidence)
    if not (_reached_half(sa, f) and _reached_half(sb, f)):
        return Verdict(
            claim,
            "not testable at this budget",
            measured + f"; a side reached {format_fraction(f)} in at most half of its seeds: the spread "
            "of runs that have not learned is not their stability" + _cost(claim, [ga, gb]),
            evidence,
        )
    if p_value >= LEVEL:
        verdict = "inconclusive"
    else:
        verdict = "confirmed" if iqr_a > iqr_b else "refuted"
    return Verdict(claim, f"**{verdict}**", measured, evidence)


def _plateau(claim: Claim, ra: Results, _rb: Results) -> Verdict:
    (ga,) = _groups(ra, claim.a, entry=False)
    pending = _pending(claim, [(ra, [ga])])
    if pending:
        return pending
    f = claim.fraction
    sa = summarize(ga, [f])
    definition = str((ra.protocol.get("threshold") or {}).get("definition", "random_offset"))
    optimal = _optimal_from_thresholds(ga, f, definition) or _optimal(ra)
    flat = _flattened(ga, optimal, None)
    final = sa.final_return
    measured = f"final return IQM {ga.label} {final.format()}; the paper's plateau {_n(claim.value)}"
    evidence = _evidence(ra, [ga], _budget(ra, ga))
    if not flat:
        return Verdict(
            claim,
            "not testable at this budget",
            measured + "; the curve has not flattened" + _cost(claim, [ga]),
            evidence,
        )
    inside = final.low <= claim.value <= final.high
    return Verdict(claim, f"**{'confirmed' if inside else 'refuted'}**", measured, evidence)


_TESTS = {
    "plateau": _plateau,
    "sooner": _sooner,
    "higher_final": _higher_final,
    "hyper_sensitive": _hyper_sensitive,
    "seed_sensitive": _seed_sensitive,
}


def grade_claims(spec: ClaimsFile, base: str | Path = ".") -> list[Verdict]:
    """Grade every claim of ``spec``; run directories are relative to ``base``.

    Raises:
        ConfigError: If a run directory holds no store or a named configuration is missing.
    """
    base = Path(base)
    cache: dict[str, Results] = {}

    def results(run_dir: str) -> Results:
        if run_dir not in cache:
            cache[run_dir] = load_results(base / run_dir)
        return cache[run_dir]

    verdicts = []
    for claim in spec.claims:
        missing = [d for d in (claim.run_dir, claim.b_run_dir) if d and not (base / d).exists()]
        if missing:
            verdicts.append(
                Verdict(claim, "not yet run", f"no store at `{missing[0]}` yet", "no store yet")
            )
            continue
        ra = results(claim.run_dir)
        rb = results(claim.b_run_dir) if claim.b_run_dir else ra
        verdict = _TESTS[claim.test](claim, ra, rb)
        verdicts.append(_machine_bound(verdict, ra, rb) or verdict)
    return verdicts


def _machine_bound(verdict: Verdict, ra: Results, rb: Results) -> Verdict | None:
    """``not testable on mixed machines`` for a graded claim whose seconds budget bought different data.

    A run stopped by its seconds budget trained as many env steps as its machine managed in
    that time, so where the compared runs ran on several CPUs neither their steps nor their
    returns are on one footing. Verdicts that grade nothing yet (not yet run, not testable)
    are kept as they are.

    Returns:
        The replacement verdict, or None to keep ``verdict``.
    """
    claim = verdict.claim
    if verdict.verdict in ("not yet run", "not testable at this budget", TRIVIAL_THRESHOLD):
        return None
    entry = claim.test == "hyper_sensitive"
    sides = [(ra, _groups(ra, claim.a, entry=entry))]
    if claim.b is not None:
        sides.append((rb, _groups(rb, claim.b, entry=entry)))
    capped = [label for _, groups in sides for label in seconds_capped(groups)]
    cpus = machines(sides)
    if not capped or len(cpus) < 2:
        return None
    why = (
        f"; {', '.join(capped)}: runs stopped by a seconds budget, on {len(cpus)} machines "
        f"({'; '.join(cpus)}): the env steps that budget bought depend on the CPU"
    )
    return Verdict(claim, MIXED_MACHINES, verdict.measured + why, verdict.evidence)


def render_findings(spec: ClaimsFile, verdicts: Sequence[Verdict]) -> str:
    """The findings page: the rule, then one row per claim (markdown)."""
    rows = []
    for i, v in enumerate(verdicts, start=1):
        measured = v.measured + (f". {v.claim.note}" if v.claim.note else "")
        rows.append([str(i), v.claim.paper, measured, v.verdict, v.evidence])
    table = markdown_table(["#", "the paper claims", "es_bench measured", "verdict", "evidence"], rows)
    return (
        f"# {spec.title}\n\n"
        "Generated by `es-bench claims` from the committed stores; do not edit by hand, regenerate.\n\n"
        f"{spec.rule.strip()}\n\n{table}"
    )


def write_findings(claims_path: str | Path, out: str | Path, base: str | Path = ".") -> Path:
    """Grade a claims file and write its findings page (atomically). Returns the page's path."""
    out = Path(out)
    if out.is_dir():
        example = str(out / "FINDINGS.md")
        raise ConfigError(f"the findings page {str(out)!r} is a directory; give a file, e.g. {example!r}")
    spec = load_claims(claims_path)
    page = render_findings(spec, grade_claims(spec, base))
    return write_atomic(out, page)


__all__ = [
    "Claim",
    "ClaimsFile",
    "Verdict",
    "grade_claims",
    "load_claims",
    "render_findings",
    "write_findings",
]
