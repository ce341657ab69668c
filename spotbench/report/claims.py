"""The paper's claims as data and the one function that judges them (`claim_row`), whose rows feed
both the report's summary and its claims table.

A claim says one algorithm is best on one metric over a scope of scenarios. It is judged from the
probability of improvement over seeds (rliable's), never from raw values: the paper gives no
reward weights, so only orderings carry over. A verdict needs MIN_SEEDS_FOR_VERDICT runs per cell,
one code across the runs compared, and is tested against dropping each run in turn.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

from spotbench.report.aggregate import estimate
from spotbench.report.budget import budget_note
from spotbench.report.data import StudyData, cross_condition, own_condition
from spotbench.report.markdown import fmt, fmt_probability
from spotbench.report.provenance import describe, different_code
from spotbench.report.stats import BOOTSTRAP_SAMPLES, probability_of_improvement, probability_of_improvement_ci

MIN_SEEDS_FOR_VERDICT = 3
"""Below this many runs per cell a bootstrap over seeds cannot bound anything honestly (with two
runs every resample is one of three), so no claim is called supported or contradicted."""
LEAVE_ONE_OUT_SAMPLES = 10_000
"""Bootstrap resamples of each leave-one-out interval (one per run dropped: dozens per claim); the
2.5 % quantile is then within ~0.16 percentage points of the exact bootstrap's."""


@dataclass(frozen=True)
class Metric:
    key: str
    """The evaluation summary's key (envs/rollout.py)."""
    label: str
    unit: str
    lower_better: bool

    @property
    def heading(self) -> str:
        return f"{self.label} ({self.unit})"


METRICS = (
    Metric("return_mean", "return", "Σ eq. 5 reward per episode", False),
    Metric("mean_forward_velocity", "speed", "m/s", False),
    Metric("slip", "foot slip", "m/s", True),
    Metric("fall_rate", "fall rate", "fraction of episodes", True),
    Metric("energy", "energy", "Σu² per step", True),
    Metric("mech_energy", "mech. energy", "J per episode", True),
    Metric("cost_of_transport", "cost of transport", "dimensionless", True),
    Metric("smoothness", "smoothness", "Σq̈² per step, rad²/s⁴", True),
    Metric("posture", "posture", "|roll|+|pitch|, rad", True),
)
METRIC = {m.key: m for m in METRICS}
CURVE_RETURN = Metric("curve_return", "mean return over the learning curve", "Σ reward per episode", False)
"""A run's mean evaluation return over its learning curve, up to the env steps every run of its
scenario reached (StudyData.curve_end): how fast it got good."""


@dataclass(frozen=True)
class Claim:
    """A claim of the paper's section 5 that `best` is best on `metric`, over `scope`: 'flat-contact',
    'all' (every scenario of the study) or 'rough' (rough-terrain scenarios, or, when the study
    trained none, its flat-trained policies evaluated on rough terrain)."""

    text: str
    paper: str
    best: str
    metric: Metric
    scope: Literal["flat-contact", "all", "rough"]
    each_scenario: bool = False
    """Judged in each scenario of the scope ("in all scenarios"): supported only when supported in
    every one, contradicted when another algorithm beats it in any one; otherwise pooled over them
    (the probability of improvement over tasks, which lets a win in one scenario cancel a loss in
    another)."""


CLAIMS = (
    Claim(
        "ARS reaches the highest final return on flat terrain with contact sensing",
        "ARS 17.4, SAC 10.2, PPO 7.2",
        "ars",
        METRIC["return_mean"],
        "flat-contact",
    ),
    Claim("SAC has the lowest foot slip in all scenarios", "SAC lowest (Fig. 3a)", "sac", METRIC["slip"], "all", True),
    Claim(
        "SAC has the lowest fall rate in all scenarios", "SAC lowest (Fig. 3b)", "sac", METRIC["fall_rate"], "all", True
    ),
    Claim(
        "ARS uses the least energy (normalized to ARS = 1)", "ARS 1.0, SAC 1.5, PPO 2.5", "ars", METRIC["energy"], "all"
    ),
    Claim("SAC moves its joints most smoothly", "SAC 0.8, ARS 1.2, PPO 2.2", "sac", METRIC["smoothness"], "all"),
    Claim(
        "SAC performs best on rough terrain, with and without contact sensing",
        "SAC highest (Fig. 5)",
        "sac",
        METRIC["return_mean"],
        "rough",
        True,
    ),
    Claim("ARS converges fastest", "ARS fastest in all panels of Fig. 2", "ars", CURVE_RETURN, "all"),
)


def verdict(intervals: Sequence[tuple[float, float]], runs: int) -> str:
    """The verdict on "X is best" from the 95 % CIs of P(X better than Y), one per other algorithm
    Y, with `runs` the fewest runs in any cell compared: supported when every interval lies above
    0.5, contradicted when one lies below, otherwise not resolved; below MIN_SEEDS_FOR_VERDICT runs
    only the direction the data point in."""
    if not intervals or any(math.isnan(low) or math.isnan(high) for low, high in intervals):
        return "no data"
    above = [low > 0.5 for low, _ in intervals]
    below = [high < 0.5 for _, high in intervals]
    if runs < MIN_SEEDS_FOR_VERDICT:
        few = f"not resolved: {runs} run{'s' if runs != 1 else ''} per cell"
        if all(above):
            return f"{few} (our data point the same direction as the paper)"
        if any(below):
            return f"{few} (our data point the opposite direction)"
        return few
    if all(above):
        return "supported"
    if any(below):
        return "contradicted"
    return "not resolved at this budget and seed count"


Seeded = list[list[tuple[int, float]]]
"""Per scenario of a claim's scope, (seed, score) of each run."""


@dataclass(frozen=True)
class Scope:
    """Where a claim is judged: the study's scenarios in its scope, the evaluation condition read in
    each, and a note when the study judged it on a stand-in (flat-trained policies on rough terrain)."""

    scenarios: list[str]
    condition: Callable[[str], str]
    note: str


def claim_scope(data: StudyData, claim: Claim) -> Scope:
    """The scenarios and conditions of this study that a claim is judged on: those of its scope
    where every algorithm has MIN_SEEDS_FOR_VERDICT runs, when any has (a study still growing,
    as the verdict study into its last two scenarios, is judged where it can be, and says which
    scenarios wait for runs); otherwise all of its scope, whose verdict then says how few runs
    there are."""
    rough = [s for s in data.scenarios if s.startswith("rough")]
    if claim.scope == "rough" and not rough:
        flat = [s for s in data.scenarios if s.startswith("flat")]
        return _judged_where_complete(
            data, Scope(flat, cross_condition, " (ours: flat-trained policies evaluated on rough terrain)")
        )
    scenarios = {
        "flat-contact": [s for s in data.scenarios if s == "flat-contact"],
        "all": data.scenarios,
        "rough": rough,
    }[claim.scope]
    return _judged_where_complete(data, Scope(scenarios, own_condition, ""))


def _judged_where_complete(data: StudyData, scope: Scope) -> Scope:
    def runs(algo: str, scenario: str) -> int:
        return sum(1 for a, sc, _ in data.runs if (a, sc) == (algo, scenario))

    complete = [sc for sc in scope.scenarios if all(runs(a, sc) >= MIN_SEEDS_FOR_VERDICT for a in data.spec.algos)]
    waiting = [sc for sc in scope.scenarios if sc not in complete]
    if not complete or not waiting:
        return scope
    note = (
        f"{scope.note} (judged on {', '.join(complete)}; {', '.join(waiting)}: "
        f"fewer than {MIN_SEEDS_FOR_VERDICT} runs of each algorithm yet)"
    )
    return Scope(complete, scope.condition, note)


def seeded_scores(data: StudyData, claim: Claim, scope: Scope) -> dict[str, Seeded]:
    """Per algorithm, its runs' (seed, score) per scenario of the scope: the data a verdict rests on."""

    def runs(algo: str, scenario: str) -> list[tuple[int, float]]:
        if claim.metric is CURVE_RETURN:
            return data.seed_curve_scores(algo, scenario)
        return data.seed_scores(algo, scenario, scope.condition(scenario), claim.metric.key)

    return {algo: [runs(algo, sc) for sc in scope.scenarios] for algo in data.spec.algos}


def open_loop_value(data: StudyData, claim: Claim, scenario: str, scope: Scope) -> float:
    """The open-loop gait's value on the claim's metric in one scenario of its scope."""
    if claim.metric is CURVE_RETURN:
        return data.curve_baseline(scenario)
    return data.open_loop_score(scenario, scope.condition(scenario), claim.metric.key)


def _values(seeded: Seeded) -> list[list[float]]:
    return [[v for _, v in task] for task in seeded]


def _judge(
    runs: dict[str, list[list[float]]],
    best: str,
    others: Sequence[str],
    sign: float,
    samples: int,
    each: Sequence[str] | None = None,
) -> tuple[str, list[str]]:
    """The verdict on `best` against `others` and the probabilities of improvement behind it:
    pooled over the scenarios (tasks), or, with `each` (the scenarios' names), one per scenario."""
    signed = {a: [[sign * v for v in t] for t in r] for a, r in runs.items()}
    groups = [(None, list(range(len(signed[best]))))]
    if each is not None:
        groups = [(name, [t]) for t, name in enumerate(each) if signed[best][t]]
    texts, intervals = [], []
    for other in others:
        for name, tasks in groups:
            x, y = [signed[best][t] for t in tasks], [signed[other][t] for t in tasks]
            low, high = probability_of_improvement_ci(x, y, samples=samples)
            where = "" if name is None else f" in {name}"
            text = fmt_probability(probability_of_improvement(x, y), low, high)
            texts.append(f"P({best.upper()} better than {other.upper()}){where} = {text}")
            intervals.append((low, high))
    fewest = min((len(t) for a in (best, *others) for t in runs[a] if t), default=0)
    return verdict(intervals, fewest), texts


def leave_one_out(
    seeded: dict[str, Seeded],
    best: str,
    others: Sequence[str],
    sign: float,
    scenarios: Sequence[str],
    result: str,
    each: bool = False,
) -> str:
    """Whether a supported or contradicted verdict survives dropping any one run: '' when it
    does, otherwise which runs decide it ('decided by SAC seed 3 (flat-contact): without it,
    not resolved ...')."""
    fewest = min((len(t) for a in (best, *others) for t in seeded[a] if t), default=0)
    if fewest - 1 < MIN_SEEDS_FOR_VERDICT:
        return f"; not tested against dropping a run (a cell of {fewest - 1} runs gives no verdict)"
    deciders: dict[str, list[tuple[str, str, int]]] = {}
    for algo in (best, *others):
        for t, task in enumerate(seeded[algo]):
            for i, (seed, _) in enumerate(task):
                dropped = {a: _values(r) for a, r in seeded.items()}
                dropped[algo][t] = [v for j, (_, v) in enumerate(task) if j != i]
                without, _ = _judge(dropped, best, others, sign, LEAVE_ONE_OUT_SAMPLES, scenarios if each else None)
                if without != result:
                    deciders.setdefault(without, []).append((algo, scenarios[t], seed))
    if not deciders:
        return ""
    runs = [key for keys in deciders.values() for key in keys]
    becomes = " or ".join(deciders)
    if len(runs) == 1:
        algo, scenario, seed = runs[0]
        return f"; decided by {algo.upper()} seed {seed} ({scenario}): without it, {becomes}"
    return f"; fragile: dropping any one of {len(runs)} runs ({describe(runs)}) makes it {becomes}"


def _open_loop_values(data: StudyData, claim: Claim, scope: Scope) -> str:
    """The open-loop gait's value on the claim's metric in each scenario of its scope."""
    values = {sc: open_loop_value(data, claim, sc, scope) for sc in scope.scenarios}
    if len(values) == 1:
        return f"open-loop gait {fmt(next(iter(values.values())))}"
    return "open-loop gait " + ", ".join(f"{fmt(v)} ({sc})" for sc, v in values.items())


@dataclass(frozen=True)
class ClaimRow:
    """One claim judged: what the claims table prints in full and the summary in short."""

    claim: str
    """The claim's text, with a note when the study judged it on a stand-in scope."""
    paper: str
    ours: str
    """Our IQM per algorithm and the open-loop gait's value on the claim's metric, or 'not in this study'."""
    probabilities: tuple[str, ...]
    """P(best better than each other algorithm) with its 95 % CI."""
    verdict: str
    budget: str
    """Whether a larger budget could change the verdict (budget_note's cell; '' when the claim is not tested)."""

    def cells(self) -> list[str]:
        """The claims table's row."""
        return [self.claim, self.paper, "; ".join((self.ours, *self.probabilities)), self.verdict, self.budget]

    def short(self) -> list[str]:
        """The summary's row: no probabilities, no budget."""
        return [self.claim, self.paper, self.ours, self.verdict]


def claim_row(data: StudyData, claim: Claim) -> ClaimRow:
    """Judge one claim: our IQMs and the open-loop gait's value, the probabilities of improvement,
    the verdict (with the runs that decide it, if one run does) and whether a larger budget could
    change it."""
    scope = claim_scope(data, claim)
    scenarios, note = scope.scenarios, scope.note
    seeded = seeded_scores(data, claim, scope)
    runs = {a: _values(r) for a, r in seeded.items()}
    others = [a for a in data.spec.algos if a != claim.best]
    if claim.best not in runs or not others or not any(runs[claim.best]):
        return ClaimRow(claim.text + note, claim.paper, "not in this study", (), "not tested", "")
    sign = -1.0 if claim.metric.lower_better else 1.0
    each = scenarios if claim.each_scenario else None
    result, probabilities = _judge(runs, claim.best, others, sign, BOOTSTRAP_SAMPLES, each)
    ours = (
        f"IQM {claim.metric.heading}: "
        + ", ".join(f"{a.upper()} {fmt(estimate(r).value)}" for a, r in runs.items())
        + f"; {_open_loop_values(data, claim, scope)}"
    )
    budget = budget_note(data, [claim.best, *others], scenarios)
    reason = different_code(data, [claim.best, *others], scenarios)
    if reason is not None and result != "no data":
        result = f"no verdict: not one code ({reason})"
    elif result in ("supported", "contradicted"):
        result += leave_one_out(seeded, claim.best, others, sign, scenarios, result, claim.each_scenario)
    return ClaimRow(claim.text + note, claim.paper, ours, tuple(probabilities), result, budget)
