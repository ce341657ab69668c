"""The front door stays a front door: every relative link and image in README.md and docs/*.md
resolves (anchors by GitHub's heading slugs), every page of docs/ is linked from the README, the
README stays short, and the tables copied from the verdict study's report are the report's
(scripts/readme_verdict.py). Web links (http, https, mailto) are not followed."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from functools import cache
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 250
"""Issue 44: a README a newcomer reads in ten minutes; what is longer belongs in docs/."""

_FENCE = re.compile(r"^ {0,3}(```|~~~)")
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HEADING = re.compile(r"^ {0,3}(#{1,6})\s+(.*?)\s*#*\s*$")


def _prose(text: str) -> list[str]:
    """The lines of a Markdown page outside fenced code blocks, inline code spans removed."""
    lines, fenced = [], False
    for line in text.splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            lines.append(re.sub(r"`[^`]*`", "", line))
    return lines


def links(text: str) -> list[str]:
    """The targets of the page's inline links and images, [text](target) and ![alt](target)."""
    return [m.group(1) for line in _prose(text) for m in _LINK.finditer(line)]


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: its text (link targets and HTML dropped), lower case, every
    character but letters, digits, '_', '-' and spaces removed, each space a '-'."""
    text = re.sub(r"!?\[((?:[^\[\]]|\[[^\]]*\])*)\]\([^)]*\)", r"\1", heading)
    text = re.sub(r"<[^>]+>", "", text).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@cache
def anchors(page: Path) -> frozenset[str]:
    """The anchors GitHub gives a page's headings (a repeated one gets -1, -2, ...)."""
    seen: dict[str, int] = {}
    found = set()
    fenced = False
    for line in page.read_text().splitlines():
        if _FENCE.match(line):
            fenced = not fenced
            continue
        heading = None if fenced else _HEADING.match(line)
        if heading:
            base = slug(heading.group(2))
            n = seen.get(base, 0)
            seen[base] = n + 1
            found.add(base if n == 0 else f"{base}-{n}")
    return frozenset(found)


def _broken(page: Path) -> list[str]:
    bad = []
    for target in links(page.read_text()):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            bad.append(f"{target} (no {resolved.relative_to(ROOT) if resolved.is_relative_to(ROOT) else resolved})")
        elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
            bad.append(f"{target} (no heading #{anchor} in {resolved.relative_to(ROOT)})")
    return bad


def test_slugs_follow_githubs_rules():
    assert slug("Two engines: PyBullet and MuJoCo") == "two-engines-pybullet-and-mujoco"
    assert slug("The paper's grid") == "the-papers-grid"
    assert slug("What an Intel machine must run to confirm it") == "what-an-intel-machine-must-run-to-confirm-it"
    assert slug("Where it stands: complete, 60 of 60 runs") == "where-it-stands-complete-60-of-60-runs"
    assert slug("`spotbench study` and [Ray](https://ray.io)") == "spotbench-study-and-ray"
    assert slug("SAC's speed") == "sacs-speed"


def test_links_are_read_from_prose_not_code():
    text = 'see [a](a.md) and ![b](img/b.png "title")\n`[c](c.md)`\n```\n[d](d.md)\n```\n[e `x`](e.md#sec)'
    assert links(text) == ["a.md", "img/b.png", "e.md#sec"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    assert not _broken(page), f"{page.relative_to(ROOT)}: broken links: {_broken(page)}"


def test_every_docs_page_is_linked_from_the_readme():
    linked = {
        (ROOT / t.partition("#")[0]).resolve() for t in links(README.read_text()) if t.endswith(".md") or ".md#" in t
    }
    missing = [p.relative_to(ROOT) for p in PAGES[1:] if p.resolve() not in linked]
    assert not missing, f"docs pages the README does not link to: {missing}"


def test_the_readme_shows_the_robot_and_stays_short():
    text = README.read_text()
    assert "](docs/walk.gif)" in text, "the README's picture of the robot walking"
    lines = len(text.splitlines())
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines (at most {README_MAX_LINES}): move detail to docs/"


@cache
def _readme_verdict() -> ModuleType:
    spec = importlib.util.spec_from_file_location("readme_verdict", ROOT / "scripts" / "readme_verdict.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


def test_a_figure_copied_from_the_report_resolves_on_the_page_it_lands_on():
    rv = _readme_verdict()
    figure = "![learning curves](fig2_learning_curves.png) and [the report](report.md#summary)"
    for page in (Path("README.md"), Path("docs/verdict-study.md")):
        moved = rv.relinked(figure, page)
        for target in links(moved):
            assert (ROOT / page.parent / target.partition("#")[0]).is_file(), (page, moved)
    assert rv.relinked("[web](https://example.org/x.png) [here](#summary)", Path("README.md")).endswith("(#summary)")


def test_every_block_is_on_one_page_and_holds_the_committed_reports_table():
    """The cheap half of `readme_verdict.py --check`: the pages against the committed report (the
    slow test below rebuilds the report from the committed runs first)."""
    rv = _readme_verdict()
    report = (ROOT / rv.REPORT_DIR / "report.md").read_text()
    placed: dict[str, Path] = {}
    for page in rv.pages(ROOT):
        text = (ROOT / page).read_text()
        new, found = rv.updated(text, report, page)
        for name in found:
            assert name not in placed, f"block {name} on both {placed[name]} and {page}"
            placed[name] = page
        assert new == text, (
            f"{page} is behind docs/verdict-study/report/report.md: run python scripts/readme_verdict.py"
        )
    assert set(placed) == set(rv.BLOCKS)


@pytest.mark.slow
def test_the_pages_are_the_verdict_studys_report_rebuilt_from_its_runs():
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "readme_verdict.py"), "--check"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr[-3000:]
