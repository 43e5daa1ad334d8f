"""Apply a tuning store's written selection rule: print every grid point, ranked, and the winner.

The rule (stated in ``protocols/campaign/flappy_tuning.yaml`` before the runs): the grid point
with the fewest median env steps to the threshold over the tuning seeds (runs that never reached
it count as never), ties broken by the higher final-return IQM. The script only reads the store,
so the choice can be checked by anyone holding it.

Usage::

    python scripts/select_tuned.py campaign/stores/flappy-tuning --entry dqn --fraction 0.25
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from es_bench.protocols.results.formatting import format_number, markdown_table
from es_bench.protocols.results.loading import load_results
from es_bench.protocols.results.summary import GroupSummary, summarize


def ranked(run_dir: Path, entry: str, fraction: float) -> list[GroupSummary]:
    """The entry's grid points, best first by the selection rule."""
    results = load_results(run_dir)
    summaries = [summarize(g, [fraction]) for g in results.groups if g.entry == entry and g.runs]
    if not summaries:
        entries = sorted({g.entry for g in results.groups})
        raise SystemExit(f"no finished runs of entry {entry!r} in {run_dir}; entries: {', '.join(entries)}")

    def key(s: GroupSummary) -> tuple[float, float]:
        steps = s.thresholds[fraction].steps.median
        return (steps if not math.isnan(steps) else math.inf, -s.final_return.value)

    return sorted(summaries, key=key)


def main(argv: list[str] | None = None) -> int:
    """Print the ranking table and the selected grid point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--entry", required=True)
    parser.add_argument("--fraction", type=float, default=0.25)
    args = parser.parse_args(argv)
    rows = []
    for rank, s in enumerate(ranked(args.run_dir, args.entry, args.fraction), start=1):
        t = s.thresholds[args.fraction]
        rows.append(
            [
                str(rank),
                s.group.label,
                str(len(s.group.runs)),
                f"{format_number(t.steps.median)} [{t.steps.n_success}/{t.steps.n_total}]",
                s.final_return.format(),
                format_number(s.total_seconds),
            ]
        )
    header = ["rank", "grid point", "seeds", "env steps to threshold, median [n/N]", "final return IQM", "s"]
    print(markdown_table(header, rows))
    unfinished = sum(len(g.unfinished) for g in load_results(args.run_dir).groups if g.entry == args.entry)
    pending = f" ({unfinished} runs of {args.entry} not finished yet)" if unfinished else ""
    print(f"\nselected: {rows[0][1]}{pending}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
