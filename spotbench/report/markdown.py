"""Markdown pieces and number formats the report's modules share."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from spotbench.report.aggregate import Estimate


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A Markdown table; a | inside a cell (|roll|) is escaped so that it does not split the cell."""

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    return [line(header), "|---" * len(header) + "|", *(line(r) for r in rows), ""]


def fmt(value: float, digits: int = 3) -> str:
    """A number for people: `digits` significant figures in plain notation with thousands
    separators (119,000, 0.0664), ∞ for an infinite value, "no data" for NaN."""
    if math.isnan(value):
        return "no data"
    if math.isinf(value):
        return "∞" if value > 0 else "−∞"
    if value == 0:
        return "0"
    rounded = float(f"{value:.{digits - 1}e}")
    decimals = digits - 1 - math.floor(math.log10(abs(rounded)))
    if decimals > 6:
        return f"{rounded:.{digits - 1}e}"
    return f"{rounded:,.{max(0, decimals)}f}"


def fmt_estimate(e: Estimate) -> str:
    return f"{fmt(e.value)} [{fmt(e.low)}, {fmt(e.high)}]" if e.has_data else "no data"


def fmt_probability(p: float, low: float, high: float) -> str:
    return "no data" if math.isnan(p) else f"{p:.2f} [{low:.2f}, {high:.2f}]"
