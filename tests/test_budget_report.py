"""The report's section "How the verdicts move with the budget" (report/by_budget.py) on a real tiny
study with milestones, trained once by the study machinery itself (ARS and PPO x 3 seeds, policies
kept at 600 and 1,200 of 2,000 env steps); the study as of a milestone (report/data.py as_of); and
the line a study beside a budget study gets in its budget section."""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path

import pytest
from test_report import make_study

from spotbench.report.build import write_report
from spotbench.report.by_budget import FIGURE, budget_claims
from spotbench.report.data import as_of, load_study
from spotbench.study.runner import run_study
from spotbench.study.spec import make_spec

MILESTONES = (600, 1200)
STEPS = 2000
LABELS = ("0.6 k", "1.2 k", "2 k")
# ARS: an update costs at most 2 x 4 directions x 50 steps = 400; PPO: rollouts of 256 steps.
TINY_BUDGET = {
    "steps": STEPS,
    "milestones": MILESTONES,
    "seeds": 3,
    "horizon": 50,
    "eval_points": 10,
    "curve_episodes": 1,
    "curve_episodes_by_terrain": {},
    "final_episodes": 2,
    "final_episodes_by_terrain": {},
    "hyperparams": {"ars": {"n_delta": 4, "n_top": 2}, "ppo": {"rollout_length": 256, "batch_size": 128}},
    "shareable": False,
}


@pytest.fixture(scope="module")
def budget_study(tmp_path_factory) -> Path:
    """The tiny budget study, trained and reported once."""
    study = run_study(make_spec("budget", **TINY_BUDGET), tmp_path_factory.mktemp("b") / "budget-study", progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "All-NaN slice" and the like are failures here
        write_report(study)
    return study


def _section(text: str, heading: str) -> str:
    return text.split(f"\n{heading}\n", 1)[1].split("\n## ", 1)[0]


def _rows(section: str, claim: str) -> list[list[str]]:
    """The data rows of the claim's table in the section, split into cells."""
    part = section.split(f"### {claim}", 1)[1].split("\n### ", 1)[0]
    lines = [line for line in part.splitlines() if line.startswith("|")][2:]
    return [[c.strip() for c in line.strip("|").split(" | ")] for line in lines]


def _numbers(text: str) -> list[float]:
    """'0.22 [0.00, 0.56]' -> [0.22, 0.0, 0.56]."""
    return [float(x) for x in re.findall(r"\d+\.\d+", text)]


def test_the_section_gives_each_claim_at_every_budget_and_draws_its_figure(budget_study):
    text = (budget_study / "report" / "report.md").read_text()
    section = _section(text, "## How the verdicts move with the budget")
    for claim in budget_claims():
        rows = _rows(section, claim.text)
        assert [r[0] for r in rows] == list(LABELS)  # one row per budget, smallest first
        for row in rows:
            assert row[2] == "ARS 3, PPO 3" and "[" in row[3] and "[" in row[4] and row[6]
    returns = _rows(section, budget_claims()[0].text)
    for label, milestone, row in zip(LABELS, MILESTONES, returns):  # each milestone's actual env steps
        ars, ppo = (int(n.replace(",", "")) for n in re.findall(r"[\d,]{3,}", row[1]))
        assert ars <= milestone <= ppo, (label, row[1])
    assert (budget_study / "report" / FIGURE).stat().st_size > 10_000 and f"]({FIGURE})" in section
    assert "](fig2_learning_curves.png)" in section and "Figure 2" in section
    assert "Does PPO's energy fall with training? The paper says PPO uses 2.5 times ARS's energy." in section
    metrics = section.split("### Energy, smoothness, slip and falls", 1)[1]
    for heading in ("energy", "smoothness", "foot slip", "fall rate"):
        assert f"| {heading} (" in metrics
    assert "| 0.6 k | 1.2 k | 2 k |" in metrics


def test_the_last_budget_is_the_claims_tables_own_verdict(budget_study):
    text = (budget_study / "report" / "report.md").read_text()
    section = _section(text, "## How the verdicts move with the budget")
    claims_table = _section(text, "## The paper's claims beside ours")
    for claim in budget_claims():
        row = next(line for line in claims_table.splitlines() if line.startswith(f"| {claim.text}"))
        cells = [c.strip() for c in row.strip("|").split(" | ")]
        theirs = _numbers(cells[2].split("P(ARS better than PPO) = ", 1)[1])  # P(ARS > PPO) [CI]
        last = _rows(section, claim.text)[-1]
        mine = _numbers(last[5])  # P(PPO > ARS) [CI]: the same probability, mirrored
        expected = [1 - theirs[0], 1 - theirs[2], 1 - theirs[1]]
        assert mine == pytest.approx(expected, abs=0.0101), (claim.text, last[5], cells[2])
        assert last[6] == cells[3]  # the same verdict


def test_the_study_as_of_a_milestone_is_its_milestone_policies_and_curves_up_to_them(budget_study):
    data = load_study(budget_study)
    assert as_of(data, STEPS) is data
    for milestone in MILESTONES:
        view = as_of(data, milestone)
        assert view.spec.steps == milestone and set(view.runs) == set(data.runs) and not view.missing
        for (algo, scenario, seed), run in view.runs.items():
            kept = budget_study / "runs" / algo / scenario / f"seed{seed}" / "milestones" / str(milestone)
            assert run.env_steps == json.loads((kept / "status.json").read_text())["env_steps"]
            assert (run.env_steps <= milestone) if algo == "ars" else (run.env_steps >= milestone)
            saved = json.loads((kept / "eval" / "flat-contact-randomized.json").read_text())["summary"]
            assert run.evals["flat-contact-randomized"]["return_mean"] == pytest.approx(saved["return_mean"])
            full = data.runs[(algo, scenario, seed)].curve
            assert run.curve == [r for r in full if r["env_steps"] <= run.env_steps] and len(run.curve) < len(full)
        assert view.curve_end("flat-contact") % (STEPS // 10) == 0  # the full budget's curve spacing


def test_a_study_without_milestones_has_no_such_section(tmp_path):
    text = write_report(make_study(tmp_path / "study")).read_text()
    assert "How the verdicts move with the budget" not in text and FIGURE not in text
    assert "budget study" not in text


def test_a_study_beside_a_budget_study_points_at_it(budget_study, tmp_path):
    verdict = make_study(tmp_path / "verdict-study", spec_changes={"steps": MILESTONES[0]})
    sibling = shutil.copytree(budget_study, tmp_path / "budget-study")
    budget = _section(write_report(verdict).read_text(), "## Budget: still improving at 600 env steps?")
    line = next(line for line in budget.splitlines() if "The budget study" in line)
    assert f"`{sibling}` (ARS and PPO, flat-contact, 3 seeds x 2,000 env steps" in line
    for claim in budget_claims():
        assert f"*{claim.text}*: " in line
    assert line.count("(held at 2,000)") + line.count("(changed at 2,000)") == 2
    (sibling / "runs" / "ppo" / "flat-contact" / "seed2" / "status.json").unlink()
    budget = _section(write_report(verdict).read_text(), "## Budget: still improving at 600 env steps?")
    assert "5 of its 6 runs finished so far" in budget
