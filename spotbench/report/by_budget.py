"""How the verdicts move with the budget (issue 43): for a study whose runs kept their policies at
milestones on the way (StudySpec.milestones, spotbench.train.milestones; the budget preset), the two
claims that the paper's budget decides, judged at every milestone and at the study's own budget,
and the metrics the paper sets beside them (energy, smoothness, slip, falls) at each budget.

A budget's numbers are those of the study as of that budget (report/data.py `as_of`): the same
runs, each with its milestone policy's own evaluations and its learning curve up to where that
policy was kept. Every verdict comes from claim_row, the claims table's own function, and every
interval from the claims' own statistics, so that the row of the study's own budget is its claims
table's verdict, and its P(PPO better than ARS) the claims table's P(ARS better than PPO) mirrored.

A study without milestones gets no section; a study beside a budget study (a sibling directory
BUDGET_STUDY whose spec has milestones and trains scenarios of this one: docs/verdict-study beside
docs/budget-study) gets one line in its budget section saying what the budget study found.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spotbench.errors import UsageError
from spotbench.report import figures
from spotbench.report.aggregate import Estimate, estimate, normalized
from spotbench.report.budget import trend
from spotbench.report.claims import (
    CLAIMS,
    CURVE_RETURN,
    METRIC,
    Claim,
    ClaimRow,
    claim_row,
    claim_scope,
    open_loop_value,
    seeded_scores,
)
from spotbench.report.data import StudyData, as_of, budgets, load_study, own_condition
from spotbench.report.markdown import fmt, fmt_estimate, fmt_probability, table
from spotbench.report.stats import probability_of_improvement, probability_of_improvement_ci
from spotbench.study.layout import SPEC_FILE, load_spec, run_dir
from spotbench.train.hyperparams import PAPER_TOTAL_STEPS
from spotbench.train.rundir import RunDir

BUDGET_CLAIMS = (
    "ARS reaches the highest final return on flat terrain with contact sensing",
    "ARS converges fastest",
)
"""The claims the paper's budget decides: a final return and a speed of learning, both of which an
algorithm still improving at a smaller budget could turn (the verdict study's budget section)."""
GAIT_METRICS = ("energy", "smoothness", "slip", "fall_rate")
"""What the paper sets beside the returns (Figures 3 and 4), shown at each budget."""
BUDGET_STUDY = "budget-study"
"""The sibling directory a study's budget section points at (docs/budget-study beside docs/verdict-study)."""
FIGURE = "fig_budget_improvement.png"


def budget_claims() -> list[Claim]:
    """BUDGET_CLAIMS as the claims table has them."""
    by_text = {c.text: c for c in CLAIMS}
    return [by_text[text] for text in BUDGET_CLAIMS]


def budget_label(steps: int) -> str:
    """'300 k', '1 M', '4 M' (and '0.6 k' for a tiny test budget)."""
    return f"{steps / 1e6:g} M" if steps >= 1_000_000 else f"{steps / 1e3:g} k"


def _span(values: Sequence[int]) -> str:
    if not values:
        return "no run"
    return f"{values[0]:,}" if values[0] == values[-1] else f"{values[0]:,} to {values[-1]:,}"


@dataclass(frozen=True)
class Judged:
    """One claim judged at one budget."""

    budget: int
    view: StudyData
    """The study as of that budget."""
    row: ClaimRow
    """The claims table's row for it (its verdict)."""
    estimates: dict[str, Estimate]
    """Per algorithm, the IQM of the claim's metric over its runs, with its 95 % CI."""
    runs: dict[str, int]
    improvement: dict[str, figures.Band]
    """Per algorithm other than the claimed best, P(it better than the best) and its 95 % CI."""


def judge(view: StudyData, budget: int, claim: Claim) -> Judged:
    """The claim at one budget: claim_row's verdict, and the numbers behind it. P(X better than
    the best) is 1 − P(best better than X) of the claims table, with its interval mirrored: ties
    count half, so in every bootstrap resample one is 1 minus the other."""
    scope = claim_scope(view, claim)
    seeded = seeded_scores(view, claim, scope)
    values = {a: [[v for _, v in task] for task in r] for a, r in seeded.items()}
    sign = -1.0 if claim.metric.lower_better else 1.0
    signed = {a: [[sign * v for v in task] for task in r] for a, r in values.items()}
    improvement = {}
    if claim.best in signed:
        for other in (a for a in view.spec.algos if a != claim.best):
            p = probability_of_improvement(signed[claim.best], signed[other])
            low, high = probability_of_improvement_ci(signed[claim.best], signed[other])
            improvement[other] = (1 - p, 1 - high, 1 - low)
    return Judged(
        budget,
        view,
        claim_row(view, claim),
        {a: estimate(r) for a, r in values.items()},
        {a: sum(len(task) for task in r) for a, r in values.items()},
        improvement,
    )


def _where(judged: Judged, claim: Claim) -> str:
    """The table's second cell: where each algorithm's policy was taken, or how far the curves go."""
    view, scope = judged.view, claim_scope(judged.view, claim)
    if claim.metric is CURVE_RETURN:
        ends = [view.curve_end(sc) for sc in scope.scenarios]
        return ", ".join(f"{e:,.0f}" if math.isfinite(e) else "no curve" for e in ends)
    return "; ".join(
        f"{a.upper()} {_span(sorted(n for sc in scope.scenarios for n in view.policy_steps(sc, a)))}"
        for a in view.spec.algos
    )


def _claim_table(data: StudyData, claim: Claim, rows: list[Judged]) -> list[str]:
    algos, best = data.spec.algos, claim.best
    others = [a for a in algos if a != best]
    scope = claim_scope(data, claim)
    gait = ", ".join(fmt(open_loop_value(data, claim, sc, scope)) for sc in scope.scenarios)
    if claim.metric is CURVE_RETURN:
        what = (
            "At a budget, each run's mean evaluation return over its learning-curve points up to where it kept "
            "that budget's policy, over the range of env steps every run of the scenario reached (the claims "
            "table's rule: *curve up to*)"
        )
        where = "curve up to (env steps)"
    else:
        conditions = ", ".join(scope.condition(sc) for sc in scope.scenarios)
        what = (
            f"At a budget, the final evaluation of the policy each run kept there, in {conditions} (the claims "
            "table's condition), with the protocol of the run's own final evaluation"
        )
        where = "env steps used"
    lines = [
        f"### {claim.text}{scope.note}: {claim.metric.heading}",
        "",
        f"{what}; the open-loop gait: {gait}. The paper's numbers: {claim.paper}.",
        "",
    ]
    header = [
        "budget",
        where,
        "runs",
        *(f"{a.upper()} (IQM [95 % CI])" for a in algos),
        *(f"P({o.upper()} better than {best.upper()})" for o in others),
        "verdict",
    ]
    body = []
    for j in rows:
        body.append(
            [
                budget_label(j.budget),
                _where(j, claim),
                ", ".join(f"{a.upper()} {j.runs.get(a, 0)}" for a in algos),
                *(fmt_estimate(j.estimates[a]) for a in algos),
                *(fmt_probability(*j.improvement[o]) if o in j.improvement else "no data" for o in others),
                j.row.verdict,
            ]
        )
    return lines + table(header, body)


def _caption(data: StudyData) -> str:
    spec = data.spec
    kept = ", ".join(f"{n:,}" for n in budgets(spec))
    return f"spotbench preset {spec.preset}: {spec.seeds} seeds, policies kept at {kept} env steps; 95 % CI"


def _curves(data: StudyData) -> list[str]:
    """The learning curves to the study's budget beside the paper's Figure 2, in words."""
    statuses = ", ".join(
        f"{a.upper()} {trend(data, a, sc).status}" + (f" ({sc})" if len(data.scenarios) > 1 else "")
        for sc in data.scenarios
        for a in data.spec.algos
    )
    return [
        f"### Learning curves to {budget_label(data.spec.steps)} beside the paper's Figure 2",
        "",
        f"The paper's Figure 2 (a to d: flat and rough terrain, with and without contact sensing) plots the "
        f"reward of ARS, SAC and PPO over {PAPER_TOTAL_STEPS:,} env steps, one curve per algorithm, without "
        "seeds or bands. Its panel (a), flat terrain with contact sensing, is the one these claims rest on: "
        "ARS rises fastest and ends highest (an average return of about 17.4), SAC improves gradually to about "
        "10.2, and PPO converges slowest, with the highest variance, to about 7.2 (section 5.1; the paper's "
        "reward weights are not given, so only the order carries over). Ours, in *Learning curves (paper "
        "Figure 2)* above: the IQM over seeds with its 95 % band per algorithm, each seed's curve thin, the "
        f"open-loop gait dashed and the milestones dotted. At the end of the curves: {statuses} (see *Budget*).",
        "",
        "![learning curves](fig2_learning_curves.png)",
        "",
    ]


def _paired_change(first: StudyData, last: StudyData, algo: str, metric: str) -> tuple[float, float, int]:
    """Per run, its value at the last budget minus at the first (the same run, the same evaluation
    episodes): the mean over runs, its standard error (NaN for fewer than two) and the runs paired."""
    diffs = []
    for sc in first.scenarios:
        before = dict(first.seed_scores(algo, sc, own_condition(sc), metric))
        for seed, value in last.seed_scores(algo, sc, own_condition(sc), metric):
            if seed in before and math.isfinite(value) and math.isfinite(before[seed]):
                diffs.append(value - before[seed])
    if not diffs:
        return math.nan, math.nan, 0
    se = float(np.std(diffs, ddof=1) / math.sqrt(len(diffs))) if len(diffs) > 1 else math.nan
    return float(np.mean(diffs)), se, len(diffs)


def _energy_sentence(data: StudyData, views: dict[int, StudyData]) -> list[str]:
    """Does each algorithm's energy, against ARS's, fall with training? (The paper: PPO 2.5 times ARS.)"""
    if "ars" not in data.spec.algos:
        return []
    first, last = min(views), max(views)
    lines = []
    for algo in (a for a in data.spec.algos if a != "ars"):
        ratios = ", ".join(
            f"{fmt_estimate(normalized(views[b], 'energy', 'ars')[algo])} at {budget_label(b)}" for b in sorted(views)
        )
        mean, se, n = _paired_change(views[first], views[last], algo, "energy")
        if n == 0:
            change = "no run has both evaluations"
        elif math.isnan(se):
            change = f"{fmt(mean)} (one run: no standard error)"
        else:
            direction = (
                "it falls with training"
                if mean + 2 * se < 0
                else "it rises with training"
                if mean - 2 * se > 0
                else "no change beyond the seed-to-seed spread"
            )
            change = f"{fmt(mean)} ± {fmt(2 * se)} Σu² per step (mean ± 2 SE over {n} runs): {direction}"
        paper = " The paper says PPO uses 2.5 times ARS's energy." if algo == "ppo" else ""
        lines.append(
            f"- Does {algo.upper()}'s energy fall with training?{paper} Ours, {algo.upper()} / ARS (the paper's "
            f"normalization, ARS = 1, IQM [95 % CI]): {ratios}. {algo.upper()}'s own energy from "
            f"{budget_label(first)} to {budget_label(last)}, run by run (the same run and evaluation episodes): "
            f"{change}."
        )
    return [*lines, ""]


def _gait_metrics(data: StudyData, views: dict[int, StudyData]) -> list[str]:
    order = sorted(views)
    lines = [
        "### Energy, smoothness, slip and falls with the budget",
        "",
        "Each policy kept at a budget, evaluated in its training scenario with randomized physics: IQM over "
        "seeds [95 % CI]; the open-loop gait, one deterministic policy, has one value at every budget. Lower is "
        "better in every row.",
        "",
    ]
    rows = []
    for key in GAIT_METRICS:
        metric = METRIC[key]
        for sc in data.scenarios:
            cond = own_condition(sc)
            for algo in data.spec.algos:
                cells = [fmt_estimate(estimate([views[b].scores(algo, sc, cond, key)])) for b in order]
                rows.append([metric.heading, sc, algo.upper(), *cells])
            rows.append(
                [metric.heading, sc, "open-loop gait", *[fmt(data.open_loop_score(sc, cond, key))] * len(order)]
            )
    lines += table(["metric", "scenario", "policy", *(budget_label(b) for b in order)], rows)
    return lines + _energy_sentence(data, views)


def by_budget_section(data: StudyData, out: Path) -> list[str]:
    """The section "How the verdicts move with the budget", and its figure; nothing for a study
    without milestones."""
    if not data.spec.milestones:
        return []
    views = {b: as_of(data, b) for b in budgets(data.spec)}
    claims = budget_claims()
    judged = {c.text: [judge(views[b], b, c) for b in sorted(views)] for c in claims}
    kept = ", ".join(f"{m:,}" for m in data.spec.milestones)
    lines = [
        "## How the verdicts move with the budget",
        "",
        f"The paper trained every run for {PAPER_TOTAL_STEPS:,} env steps. This study's runs also kept the policy "
        f"they had at {kept} env steps (RUN/milestones/<steps>/: the policy a run of that budget ends with, "
        "evaluated with the protocol of the run's own final evaluation, its episodes and seeds), so that one run "
        f"per seed gives the verdicts at every budget up to its own, {data.spec.steps:,}. At each budget: the "
        "verdict, by the claims table's rules (its last row is the claims table's own); the IQM of each "
        "algorithm with its 95 % CI; and the probability of improvement with its CI, P(PPO better than ARS) "
        "= 1 − P(ARS better than PPO) of the verdict (ties count half). *Env steps used* is where each run "
        "kept its policy, least to most: ARS never starts an update that could exceed a budget, so it keeps "
        "its policy up to one update short; PPO keeps the one after the rollout that reaches the budget.",
        "",
    ]
    missing = [m for b, v in views.items() if b != data.spec.steps for m in v.missing if m not in data.missing]
    if missing:
        lines += [f"Runs without a milestone, left out of its budget: {', '.join(missing)}.", ""]
    for claim in claims:
        rows = judged[claim.text]
        if rows[-1].row.verdict == "not tested":
            lines += [f"### {claim.text}", "", f"Not in this study ({rows[-1].row.ours}).", ""]
            continue
        lines += _claim_table(data, claim, rows)
    panels = {
        ("mean return over the learning curve" if c.metric is CURVE_RETURN else f"final {c.metric.label}"): {
            o: {j.budget: j.improvement[o] for j in judged[c.text]} for o in judged[c.text][-1].improvement
        }
        for c in claims
    }
    panels = {title: series for title, series in panels.items() if series}
    if panels:
        reference = claims[0].best
        figures.improvement_by_budget(panels, reference, out / FIGURE, _caption(data))
        lines += [
            f"P(each other algorithm better than {reference.upper()}) against the budget, with its 95 % CI band: "
            "above 0.5 the other algorithm tends to beat it, a band wholly above (below) 0.5 contradicts (supports) "
            "the claim.",
            "",
            f"![probability of improvement against the budget]({FIGURE})",
            "",
        ]
    return lines + _curves(data) + _gait_metrics(data, views)


def _head(verdict: str) -> str:
    """A verdict without its leave-one-out note ('supported; decided by ...' -> 'supported')."""
    return verdict.split(";", 1)[0]


def budget_study_pointer(data: StudyData) -> list[str]:
    """One line for the budget section of a study beside a budget study (BUDGET_STUDY, whose spec has
    milestones and whose scenarios this study trains): its verdicts at its own budget, and whether
    they held since its milestone at this study's budget, once all its runs are finished; until
    then, how many are. Nothing for a study with milestones of its own or without such a sibling."""
    sibling = data.path.parent / BUDGET_STUDY
    if data.spec.milestones or not (sibling / SPEC_FILE).is_file() or sibling.resolve() == data.path.resolve():
        return []
    try:
        spec = load_spec(sibling)
    except UsageError:
        return []  # not a study of this version: nothing to point at
    if not spec.milestones or not set(spec.scenarios) <= set(data.spec.scenarios):
        return []
    planned = [(a, sc, k) for a in spec.algos for sc in spec.scenarios for k in range(spec.seeds)]
    finished = sum(RunDir(run_dir(sibling, *key)).state() == "finished" for key in planned)
    what = (
        f"The budget study `{sibling}` ({' and '.join(a.upper() for a in spec.algos)}, "
        f"{', '.join(spec.scenarios)}, {spec.seeds} seeds x {spec.steps:,} env steps, policies also kept at "
        f"{', '.join(f'{m:,}' for m in spec.milestones)})"
    )
    claims = budget_claims()
    best = claims[0].best
    against = f"{' and '.join(a.upper() for a in spec.algos if a != best)} against {best.upper()}"
    if finished < len(planned):
        named = ", ".join(f"*{c.text}*" for c in claims)
        return [
            f"- {what} judges {named} at {spec.steps:,} env steps, {against}: {finished} of its {len(planned)} runs "
            f"finished so far; its verdicts come when all are (`spotbench report {sibling}`).",
            "",
        ]
    other = load_study(sibling)
    earlier = as_of(other, data.spec.steps) if data.spec.steps in spec.milestones else None
    parts = []
    for claim in claims:
        final = claim_row(other, claim).verdict
        text = f"*{claim.text}*: at {spec.steps:,} env steps, {final}"
        if earlier is not None:
            before = claim_row(earlier, claim).verdict
            held = "held" if _head(before) == _head(final) else "changed"
            text += f"; at {data.spec.steps:,}, this study's budget, {before} ({held} at {spec.steps:,})"
        parts.append(text)
    return [
        f"- {what}, {against} in {', '.join(spec.scenarios)}: "
        + "; ".join(parts)
        + f" (`spotbench report {sibling}`).",
        "",
    ]
