"""Copy the verdict study's tables from its report into the README and the pages of docs/, so that
they say what the committed study says and no table is retyped by hand.

    python scripts/readme_verdict.py            # build the study's report in a temporary copy, update the pages
    python scripts/readme_verdict.py --check    # exit 1 if a page is behind the study's report
    python scripts/readme_verdict.py --smoke    # update copies of the pages in a temporary folder

A page marks each copied block with a pair of comments, `<!-- report:NAME -->` and
`<!-- /report:NAME -->`; NAME is one of BLOCKS, each one report section, its first table, or some
columns of that table. Every block is on exactly one of PAGES (README.md and docs/*.md), wherever
it is: moving a block to another page needs no change here. Relative links in a copied block
(a figure of the report) are rewritten to resolve from the page it lands on.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from spotbench.fileio import atomic_write_text
from spotbench.report.build import write_report
from spotbench.study.share import is_exported
from spotbench.train.rundir import RunDir

ROOT = Path(__file__).resolve().parent.parent
STUDY = Path("docs/verdict-study")
REPORT_DIR = STUDY / "report"
PAGES = ("README.md", "docs/*.md")
"""The pages that may hold blocks, relative to the repository root (globs allowed)."""


@dataclass(frozen=True)
class Block:
    heading: str
    """The report section it copies."""
    table_only: bool = True
    """Only that section's first table, else the whole section."""
    columns: tuple[int, ...] | None = None
    """Only these columns of the table (by index), else all."""


BLOCKS = {
    "verdicts": Block("## Summary", columns=(0, 3)),
    "summary": Block("## Summary", table_only=False),
    "policies": Block("## Pretrained policies"),
    "contact": Block("## What contact sensing is worth (the same algorithm with and without it)"),
    "robustness": Block("## Robustness beyond training (stress suite)"),
    "transfer": Block("## Transfer to another engine (sim-to-sim)"),
}
"""Block name -> what of the report it copies. `verdicts` is the summary's claims and verdicts
alone, for the README; `summary` the whole summary, for docs/verdict-study.md."""
_LINK = re.compile(r"(!?\[[^\]]*\]\()([^)\s]+)(\))")


def _cells(row: str) -> list[str]:
    """The cells of a Markdown table row (no escaped pipes in the report's tables)."""
    return [c.strip() for c in row.strip().strip("|").split("|")]


def copied(report: str, block: Block) -> str:
    """What `block` copies from `report` ('' when the section is absent)."""
    if f"\n{block.heading}\n" not in report:
        return ""
    section = report.split(f"\n{block.heading}\n", 1)[1].split("\n## ", 1)[0].strip("\n")
    if not block.table_only:
        return section
    rows: list[str] = []
    for line in section.splitlines():
        if line.startswith("|"):
            rows.append(line)
        elif rows:
            break
    if block.columns is not None:
        rows = ["| " + " | ".join(_cells(r)[i] for i in block.columns) + " |" for r in rows]
    return "\n".join(rows)


def relinked(text: str, page: Path) -> str:
    """`text`, written beside the report, with its relative links made relative to `page` (a path
    relative to the repository root)."""

    def move(match: re.Match[str]) -> str:
        target = match.group(2)
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith(("#", "/")):
            return match.group(0)
        moved = Path(os.path.relpath(REPORT_DIR / target, page.parent)).as_posix()
        return f"{match.group(1)}{moved}{match.group(3)}"

    return _LINK.sub(move, text)


def updated(page_text: str, report: str, page: Path) -> tuple[str, list[str]]:
    """`page_text` with each block it marks replaced from `report`, and the names of those blocks."""
    found = []
    for name, block in BLOCKS.items():
        start, end = f"<!-- report:{name} -->", f"<!-- /report:{name} -->"
        if start not in page_text and end not in page_text:
            continue
        if page_text.count(start) != 1 or page_text.count(end) != 1:
            raise SystemExit(f"readme_verdict: {page} needs one {start} ... {end} pair")
        before, rest = page_text.split(start, 1)
        _, after = rest.split(end, 1)
        text = relinked(copied(report, block), page) or f"(no {name} in the report yet)"
        page_text = f"{before}{start}\n{text}\n{end}{after}"
        found.append(name)
    return page_text, found


def pages(root: Path) -> list[Path]:
    """PAGES under `root`, relative to it."""
    return sorted({p.relative_to(root) for pattern in PAGES for p in root.glob(pattern) if p.is_file()})


def _unfinished(folder: str, names: list[str]) -> set[str]:
    """What a copy of the study leaves out: every run not yet finished and exported (a finished
    run holds only what the study shares; spotbench.study.share prunes the rest)."""
    run = RunDir(Path(folder))
    if run.status.is_file() and not (run.state() == "finished" and is_exported(run.path)):
        return set(names)
    return set()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a page is behind the report")
    parser.add_argument("--smoke", action="store_true", help="update copies of the pages in a temporary folder")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        # The report is built from a copy of the study's finished runs, so that nothing is written
        # into the study (a run may be training in it) and the pages show what can be committed.
        study = Path(tmp) / STUDY
        shutil.copytree(ROOT / STUDY, study, ignore=_unfinished)
        report = write_report(study).read_text().replace(f"{study}/", f"{STUDY}/")
        root = ROOT
        if args.smoke:
            root = Path(tmp) / "pages"
            for page in pages(ROOT):
                (root / page).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy(ROOT / page, root / page)
        changed: list[tuple[Path, str]] = []
        placed: dict[str, Path] = {}
        for page in pages(root):
            text = (root / page).read_text()
            new, found = updated(text, report, page)
            for name in found:
                if name in placed:
                    raise SystemExit(f"readme_verdict: block {name} is on both {placed[name]} and {page}")
                placed[name] = page
            if new != text:
                changed.append((page, new))
        missing = [name for name in BLOCKS if name not in placed]
        if missing:
            raise SystemExit(f"readme_verdict: no page marks {', '.join(missing)} (<!-- report:NAME --> pairs)")
        where = ", ".join(f"{name} ({placed[name]})" for name in BLOCKS)
        if not changed:
            print(f"{where}: already the report's")
            return 0
        if args.check:
            behind = ", ".join(str(page) for page, _ in changed)
            print(f"{behind} behind docs/verdict-study's report: run python scripts/readme_verdict.py")
            return 1
        for page, new in changed:
            atomic_write_text(root / page, new)
        print(f"{where}: copied from the report of {STUDY}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
