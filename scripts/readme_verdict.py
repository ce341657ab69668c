"""Copy the verdict study's tables from its report into the README, so that the README says what
the committed study says and no table is retyped by hand.

    python scripts/readme_verdict.py            # rebuild docs/verdict-study's report, update README.md
    python scripts/readme_verdict.py --check    # exit 1 if README.md is behind the study's report
    python scripts/readme_verdict.py --smoke    # update a copy of README.md in a temporary folder

The README marks each copied table with a pair of comments, `<!-- report:NAME -->` and
`<!-- /report:NAME -->`; NAME is one of BLOCKS, each one report section or its first table.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from spotbench.fileio import atomic_write_text
from spotbench.report.build import write_report
from spotbench.study.share import is_exported
from spotbench.train.rundir import RunDir

ROOT = Path(__file__).resolve().parent.parent
STUDY = Path("docs/verdict-study")
BLOCKS = {
    "summary": ("## Summary", False),
    "policies": ("## Pretrained policies", True),
    "contact": ("## What contact sensing is worth (the same algorithm with and without it)", True),
    "robustness": ("## Robustness beyond training (stress suite)", True),
    "transfer": ("## Transfer to another engine (sim-to-sim)", True),
}
"""README block -> the report section it copies, and whether only that section's first table."""


def copied(report: str, heading: str, table_only: bool) -> str:
    """The section under `heading` in `report`, or its first Markdown table ('' when absent)."""
    if f"\n{heading}\n" not in report:
        return ""
    section = report.split(f"\n{heading}\n", 1)[1].split("\n## ", 1)[0].strip("\n")
    if not table_only:
        return section
    rows: list[str] = []
    for line in section.splitlines():
        if line.startswith("|"):
            rows.append(line)
        elif rows:
            break
    return "\n".join(rows)


def updated(readme: str, report: str) -> str:
    """`readme` with each marked block replaced by its table from `report`."""
    for name, (heading, table_only) in BLOCKS.items():
        start, end = f"<!-- report:{name} -->", f"<!-- /report:{name} -->"
        if readme.count(start) != 1 or readme.count(end) != 1:
            raise SystemExit(f"readme_verdict: README needs one {start} ... {end} pair")
        before, rest = readme.split(start, 1)
        _, after = rest.split(end, 1)
        text = copied(report, heading, table_only) or f"(no {name} in the report yet)"
        readme = f"{before}{start}\n{text}\n{end}{after}"
    return readme


def _unfinished(folder: str, names: list[str]) -> set[str]:
    """What a copy of the study leaves out: every run not yet finished and exported (a finished
    run holds only what the study shares; spotbench.study.share prunes the rest)."""
    run = RunDir(Path(folder))
    if run.status.is_file() and not (run.state() == "finished" and is_exported(run.path)):
        return set(names)
    return set()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if README.md is behind the report")
    parser.add_argument("--smoke", action="store_true", help="update a copy of README.md in a temporary folder")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        # The report is built from a copy of the study's finished runs, so that nothing is written
        # into the study (a run may be training in it) and the README shows what can be committed.
        study = Path(tmp) / STUDY
        shutil.copytree(ROOT / STUDY, study, ignore=_unfinished)
        report = write_report(study).read_text().replace(f"{study}/", f"{STUDY}/")
        readme_path = ROOT / "README.md"
        if args.smoke:
            readme_path = Path(shutil.copy(readme_path, Path(tmp) / "README.md"))
        readme = readme_path.read_text()
        new = updated(readme, report)
        if new == readme:
            print(f"README.md: {', '.join(BLOCKS)} are already the report's")
            return 0
        if args.check:
            print("README.md is behind docs/verdict-study's report: run python scripts/readme_verdict.py")
            return 1
        atomic_write_text(readme_path, new)
        print(f"README.md: {', '.join(BLOCKS)} copied from the report of {STUDY}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
