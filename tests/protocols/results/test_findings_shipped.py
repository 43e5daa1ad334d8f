"""The shipped findings page regenerates byte for byte from the committed stores and claims."""

from __future__ import annotations

from pathlib import Path

from es_bench.protocols.results.claims import grade_claims, load_claims, render_findings

ROOT = Path(__file__).resolve().parents[3]


def test_campaign_findings_regenerate_from_the_committed_stores() -> None:
    spec = load_claims(ROOT / "campaign" / "claims.yaml")
    page = render_findings(spec, grade_claims(spec, ROOT))
    shipped = (ROOT / "campaign" / "FINDINGS.md").read_text(encoding="utf-8")
    assert page == shipped, "regenerate: es-bench claims campaign/claims.yaml --out campaign/FINDINGS.md"


def test_every_claim_has_a_verdict_from_the_rule() -> None:
    spec = load_claims(ROOT / "campaign" / "claims.yaml")
    allowed = ("**confirmed**", "**refuted**", "**inconclusive**", "**no effect detected**",
               "not testable at this budget", "not yet run")
    for verdict in grade_claims(spec, ROOT):
        assert verdict.verdict.startswith(allowed), (verdict.claim.id, verdict.verdict)
