"""Markdown pieces the report's modules share."""

from __future__ import annotations

from collections.abc import Sequence


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A Markdown table; a | inside a cell (|roll|) is escaped so that it does not split the cell."""

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    return [line(header), "|---" * len(header) + "|", *(line(r) for r in rows), ""]
