"""How every results table writes its numbers and cells: one formatter, one table renderer each.

The end-of-run terminal table, ``es-bench report`` and the leaderboards all format numbers with
:func:`format_number`, threshold fractions with :func:`format_fraction`, and render with
:func:`markdown_table` (files) or :func:`text_table` (the terminal).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["format_fraction", "format_number", "markdown_table", "text_table"]


def format_number(value: float, digits: int = 4) -> str:
    """Format a number for a table.

    Args:
        value: The number.
        digits: Significant figures for numbers below ``10**digits``; larger numbers, and
            whole numbers from 1000 up (env steps), are written in full with thousands
            separators (``25,000``, ``1,500``; not ``2.5e+04``).

    Returns:
        The text; ``∞``/``-∞`` for infinities and ``n/a`` for NaN.
    """
    if math.isnan(value):
        return "n/a"
    if math.isinf(value):
        return "∞" if value > 0 else "-∞"
    if abs(value) >= 10**digits or (abs(value) >= 1000 and float(value).is_integer()):
        return f"{value:,.0f}"
    return f"{value:.{digits}g}"


def format_fraction(fraction: float) -> str:
    """Render a threshold fraction as a percentage, e.g. ``0.25 -> "25%"``.

    Args:
        fraction: The threshold as a fraction of optimal.

    Returns:
        The percentage text (no trailing zeros).
    """
    return f"{fraction * 100:.6g}%"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Render a GitHub-flavoured markdown table (``|`` in cells escaped).

    Args:
        header: Column titles.
        rows: Cells, one sequence per row, as text.

    Returns:
        The table, ending with a newline.
    """

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    out = [line(header), "|" + "|".join("---" for _ in header) + "|"]
    out += [line(r) for r in rows]
    return "\n".join(out) + "\n"


def text_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Render a plain-text table with aligned columns and a dashed rule under the header.

    Args:
        header: Column titles.
        rows: Cells, one sequence per row, as text.

    Returns:
        The table (no trailing newline); trailing spaces are stripped from every line. The
        last column is ragged (long text such as sources may run on), so its rule is as wide
        as its title.
    """
    table = [list(header), *(list(r) for r in rows)]
    widths = [max(len(str(r[i])) for r in table) for i in range(len(header))]
    rule = [*widths[:-1], len(str(header[-1]))]
    lines = []
    for k, row in enumerate(table):
        lines.append("  ".join(str(c).ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in rule))
    return "\n".join(lines)
