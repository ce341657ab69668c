"""`spotbench report STUDY_DIR`: figures and report.md, our results beside the paper's.

The document is a summary of the verdicts, a sequence of sections (SECTIONS), each a function from
the study's data to its Markdown lines, drawing its figure if it has one, and the claims table; the
paper's claims are judged once (report/claims.py), and the same rows feed both summary and table.
A steering scenario (issue 41) is judged on how it tracks its commands (report/steering.py), never
on eq. 5's return: the paper's sections and claims read the study's other scenarios only
(report/data.py paper_part), and a study of steering scenarios alone has none of them.
Reads JSON and CSV, draws PNGs: it imports neither torch nor PyBullet.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from spotbench.fileio import atomic_write_text
from spotbench.report import figures
from spotbench.report.aggregate import OPEN_LOOP, Estimate, estimate, normalized, references, tasks
from spotbench.report.budget import trend
from spotbench.report.by_budget import budget_study_pointer, by_budget_section
from spotbench.report.claims import (
    CLAIMS,
    CURVE_RETURN,
    LEAVE_ONE_OUT_SAMPLES,
    METRICS,
    MIN_SEEDS_FOR_VERDICT,
    Claim,
    ClaimRow,
    Scope,
    Seeded,
    claim_row,
    claim_scope,
    open_loop_value,
    seeded_scores,
)
from spotbench.report.cost import cost_section
from spotbench.report.data import StudyData, load_study, own_condition, paper_part
from spotbench.report.gaits import gait_strip
from spotbench.report.markdown import fmt, fmt_estimate, fmt_probability
from spotbench.report.markdown import table as _table
from spotbench.report.policies import policies_section
from spotbench.report.provenance import code_lines, commits, different_code, shared_env_fingerprint
from spotbench.report.robustness import HEAT_MAP_FIGURE, load_stress, robustness_claims, robustness_section
from spotbench.report.sensing import contact_claim, contact_section
from spotbench.report.stats import (
    iqm_ci,
    normalized_iqm,
    probability_of_improvement,
    probability_of_improvement_ci,
)
from spotbench.report.steering import steering_scenarios, steering_section, steering_summary
from spotbench.report.transfer import transfer_section
from spotbench.sim.config import DEFAULT_ENGINE
from spotbench.steering import TRACKING_COMMANDS
from spotbench.study.layout import Session
from spotbench.train.hyperparams import PAPER_TOTAL_STEPS

SEEDS_ADVISED = 5
"""rliable's authors ask for at least 5 runs per task before reading much into an interval."""


def _provenance(data: StudyData) -> str:
    spec = data.spec
    overrides = "; ".join(f"{a}: {o}" for a, o in spec.hyperparams.items() if o) or "none"
    return (
        f"preset `{spec.preset}`: {spec.steps:,} env steps per run, {spec.seeds} seeds, scenarios "
        f"{', '.join(data.scenarios)}, "
        f"{spec.horizon}-step episodes, {_evaluations(data)}; hyperparameters of "
        "Table 1 "
        f"(with spotbench/train/hyperparams.py's stated deviations), overridden: {overrides}"
        + ("" if spec.engine == DEFAULT_ENGINE else f"; physics engine {spec.engine}")
    )


def _evaluations(data: StudyData) -> str:
    """What the final evaluations are: episodes per condition of the paper's scenarios, and the
    steering scenarios' tracking evaluation."""
    paper = paper_part(data)
    parts = [] if paper is None else [f"evaluation episodes per condition: {_episodes(paper)}"]
    if steering_scenarios(data):
        parts.append(f"tracking evaluation: {len(TRACKING_COMMANDS)} named commands x {data.spec.tracking_seeds} seeds")
    return "; ".join(parts)


def _episodes(data: StudyData) -> str:
    """'20' or '20 on flat ground, 80 on rough': the final evaluations' episodes per condition."""
    counts = {t: data.spec.final_episodes_on(t) for t in ("flat", "rough")}
    if len(set(counts.values())) == 1:
        return str(data.spec.final_episodes)
    return ", ".join(f"{n} on {t} ground" for t, n in counts.items() if t in _evaluated_terrains(data))


def _evaluated_terrains(data: StudyData) -> set[str]:
    from spotbench.scenarios import evaluation_conditions

    return {c.terrain for sc in data.scenarios for c in evaluation_conditions(sc)}


def _curve_return(data: StudyData) -> str:
    """What a learning curve's return sums: eq. 5's reward, which a steering scenario's reward
    changes (command tracking in place of the forward term, under the commands each evaluation
    episode draws)."""
    steer = steering_scenarios(data)
    if not steer:
        return "Σ eq. 5 reward per episode"
    tracking = "command tracking in place of eq. 5's forward term, under the commands each episode draws"
    if len(steer) == len(data.scenarios):
        return f"Σ reward per episode, with {tracking}"
    return f"Σ eq. 5 reward per episode; in {', '.join(steer)} with {tracking}"


def _caption(data: StudyData) -> str:
    """The figures' own caption (a PNG may travel without the report)."""
    spec = data.spec
    return f"spotbench preset {spec.preset}: {spec.seeds} seeds x {spec.steps:,} env steps; IQM over seeds, 95 % CI"


def _no_data_note(gaps: list[str]) -> list[str]:
    return (
        [f"No data (no finished run evaluated there, or summaries without the metric): {'; '.join(gaps)}.", ""]
        if gaps
        else []
    )


# --- sections -----------------------------------------------------------------------------------
Section = Callable[[StudyData, Path], list[str]]


def _wall_time(sessions: Sequence[Session]) -> str:
    """The study's wall time from the sessions that recorded it (timing.json), saying what that
    count leaves out: a study run in stretches can have had sessions killed outright."""
    cores = sorted({s.cores for s in sessions if s.cores is not None})
    on = "" if not cores else f" on {cores[0]} cores" if len(cores) == 1 else f" on {cores[0]} to {cores[-1]} cores"
    n = len(sessions)
    return (
        f"Wall time of the study: {sum(s.wall_s for s in sessions) / 60:.1f} min{on}, over the {n} "
        f"session{'s' if n > 1 else ''} that recorded {'themselves' if n > 1 else 'itself'} in timing.json "
        "(a session killed outright records nothing)"
    )


def _setup(data: StudyData, out: Path) -> list[str]:
    lines = ["## Set-up", "", f"- {_provenance(data)}."]
    if data.sessions:
        lines.append(f"- {_wall_time(data.sessions)}.")
    lines.append(
        "- Every number below is the interquartile mean (IQM) over seeds with a 95 % stratified-bootstrap confidence "
        "interval "
        "in brackets (50,000 resamples); each seed's value is its mean over the evaluation episodes (deterministic "
        "policy, "
        "fixed evaluation seeds shared by all algorithms). The open-loop gait (zero action) is evaluated on the same "
        "seeds."
    )
    lines.append(
        "- ∞ is a value, not an error: the cost of transport of a robot that made no forward progress is infinite. "
        "It is "
        'ranked with the other runs (the IQM trims it like any extreme run), never dropped. "no data" means no run was '
        "evaluated there, or its evaluation lacks the metric."
    )
    if data.spec.seeds < SEEDS_ADVISED:
        lines.append(
            f"- With {data.spec.seeds} seeds per cell the bootstrap intervals understate the uncertainty (rliable's "
            "authors "
            f"ask for at least {SEEDS_ADVISED} runs): read them as the spread of what was observed."
        )
    lines.append(f"- {budget_statement(data)}")
    if data.missing:
        lines.append(f"- Missing (not finished) runs, left out: {', '.join(data.missing)}.")
    return [*lines, ""]


def budget_statement(data: StudyData) -> str:
    """Whose budget the verdicts are at, in one sentence."""
    steps = data.spec.steps
    short = _short_of_budget(data).lstrip("; ")
    short = f" ({short})" if short else ""
    if steps >= PAPER_TOTAL_STEPS:
        return f"Verdicts at {steps:,} env steps per run{short}, the paper's budget ({PAPER_TOTAL_STEPS:,}) or more."
    return (
        f"Every verdict below is at this study's budget, {steps:,} env steps per run{short}, not the paper's "
        f"{PAPER_TOTAL_STEPS:,} ({100 * steps / PAPER_TOTAL_STEPS:.1f} % of it): an algorithm that was still improving "
        "when its budget ran out could rank otherwise at 4 M (the budget section says which were)."
    )


def _code(data: StudyData, out: Path) -> list[str]:
    return code_lines(data)


LEARNING_CURVES_FIGURE = "fig2_learning_curves.png"
"""The learning curves' figure, in the report folder (the summary shows it too)."""


def _learning_curves(data: StudyData, out: Path) -> list[str]:
    figures.learning_curves(data, out / LEARNING_CURVES_FIGURE, _caption(data), marks=data.spec.milestones)
    return [
        "## Learning curves (paper Figure 2)",
        "",
        f"Evaluation return ({_curve_return(data)}) over environment steps: the IQM over seeds with its 95 % "
        "bootstrap band, each seed's own curve as a thin line, and the open-loop gait on the same episodes (dashed).",
        "",
        f"![learning curves]({LEARNING_CURVES_FIGURE})",
        "",
    ]


def _budget(data: StudyData, out: Path) -> list[str]:
    lines = [
        f"## Budget: still improving at {data.spec.steps:,} env steps?",
        "",
        "Per run, the change of its learning curve from the quarter of its points before last to its last quarter "
        f"(mean evaluation return of each, {_curve_return(data)}); below, the mean change over seeds ± 2 standard "
        "errors (seed to seed). *Still improving* when the whole ± 2 SE range is above 0, *declining* when below, "
        "otherwise *levelled off*. "
        + (
            "A claim whose algorithms were still moving could change with a larger budget "
            "(the claims table says which). "
            if paper_part(data) is not None
            else "A comparison whose algorithms were still moving could change with a larger budget. "
        )
        + "*Env steps used* is each run's count at its end (least to most): ARS "
        "never starts an update that could exceed the budget (two full-horizon rollouts per direction), so it "
        "ends up to one such update short; SAC stops at the budget, PPO at the end of the rollout that reaches it.",
        "",
    ]
    rows = []
    for sc in data.scenarios:
        for algo in data.spec.algos:
            used = _span(data.steps_used(sc, algo))
            t = trend(data, algo, sc)
            if not t.changes:
                change = "no data"
            elif math.isnan(t.se):
                change = f"{fmt(t.mean)} (one run: no standard error)"
            else:
                change = f"{fmt(t.mean)} ± {fmt(2 * t.se)}"
            rows.append([algo.upper(), sc, str(len(t.changes)), used, change, t.status])
        baseline = data.curve_baseline(sc)
        rows.append(["open-loop gait", sc, "—", "—", f"0 (a fixed policy: {fmt(baseline)} throughout)", "—"])
    header = ["policy", "scenario", "runs", "env steps used", "change over the last quarter", "at the end"]
    return lines + _table(header, rows) + budget_study_pointer(data)


def _span(values: Sequence[int]) -> str:
    """'246,000' or '246,000 to 256,000'; 'no data' for none."""
    if not values:
        return "no data"
    return f"{values[0]:,}" if values[0] == values[-1] else f"{values[0]:,} to {values[-1]:,}"


def _short_of_budget(data: StudyData) -> str:
    """'; ARS used 246,000 to 256,000, see *Budget* for why' for the algorithms whose runs stopped more
    than 5 % short of the budget, so that the summary's budget is the one each algorithm had."""
    short = []
    for algo in data.spec.algos:
        used = sorted(n for sc in data.scenarios for n in data.steps_used(sc, algo))
        if used and used[0] < 0.95 * data.spec.steps:
            short.append(f"{algo.upper()} used {_span(used)}")
    if not short:
        return ""
    return f"; {', '.join(short)}, see *Budget* for why"


def _per_seed(data: StudyData, out: Path) -> list[str]:
    figures.seed_returns(data, out / "fig_seeds.png", _caption(data))
    lines = [
        "## Per seed: every run behind the IQMs",
        "",
        "Each run's value, so that an outlying seed is seen, not only the IQM: first its final evaluation return "
        "(Σ eq. 5 reward per episode, randomized physics, its training scenario), then, per claim of the paper, the "
        "values its verdict is computed from. Every supported or contradicted verdict in the claims table was also "
        "recomputed without each run in turn, and says so when one run decides it.",
        "",
        "![final return per seed](fig_seeds.png)",
        "",
    ]
    returns = {
        a: [data.seed_scores(a, sc, own_condition(sc), "return_mean") for sc in data.scenarios] for a in data.spec.algos
    }
    gait = [data.open_loop_score(sc, own_condition(sc), "return_mean") for sc in data.scenarios]
    lines += _seed_table(data, data.scenarios, returns, gait)
    for claim in CLAIMS:
        scope = claim_scope(data, claim)
        if not scope.scenarios or claim.best not in data.spec.algos:
            continue  # "not in this study" (the claims table says so)
        gait = [open_loop_value(data, claim, sc, scope) for sc in scope.scenarios]
        table = _seed_table(data, scope.scenarios, seeded_scores(data, claim, scope), gait)
        lines += [f"### {claim.text}{scope.note}: {claim.metric.heading}{_curve_range(data, claim, scope)}", ""]
        lines += table
    return lines


def _curve_range(data: StudyData, claim: Claim, scope: Scope) -> str:
    """', up to 255,000 env steps (flat-contact), ...' for the convergence claim, whose curves are cut there."""
    if claim.metric is not CURVE_RETURN:
        return ""
    ends = [
        f"{data.curve_end(sc):,.0f} env steps ({sc})" for sc in scope.scenarios if math.isfinite(data.curve_end(sc))
    ]
    return f", up to {', '.join(ends)}" if ends else ""


def _seed_table(
    data: StudyData, scenarios: Sequence[str], seeded: dict[str, Seeded], gait: Sequence[float]
) -> list[str]:
    """One row per algorithm and scenario with each seed's value ("—" for a run not in the study),
    and the open-loop gait's value in every seed's column."""
    seeds = range(data.spec.seeds)
    rows = []
    for t, sc in enumerate(scenarios):
        for algo in data.spec.algos:
            values = dict(seeded[algo][t])
            rows.append([algo.upper(), sc, *(fmt(values[k]) if k in values else "—" for k in seeds)])
        rows.append(["open-loop gait", sc, *([fmt(gait[t])] * len(seeds))])
    return _table(["policy", "scenario", *(f"seed {k}" for k in seeds)], rows)


def _final_performance(data: StudyData, out: Path) -> list[str]:
    lines = [
        "## Final performance in the training scenario (randomized physics)",
        "",
        "Units in each column's heading.",
        "",
    ]
    gaps = []
    for sc in data.scenarios:
        cond = own_condition(sc)
        rows = []
        for algo in data.spec.algos:
            cells = [estimate([data.scores(algo, sc, cond, m.key)]) for m in METRICS]
            gaps += [f"{m.label} of {algo.upper()} in {sc}" for m, e in zip(METRICS, cells) if not e.has_data]
            rows.append([algo.upper(), *(fmt_estimate(e) for e in cells)])
        open_loop = [data.open_loop_score(sc, cond, m.key) for m in METRICS]
        gaps += [f"{m.label} of the open-loop gait in {sc}" for m, v in zip(METRICS, open_loop) if math.isnan(v)]
        rows.append(["open-loop gait", *(fmt(v) for v in open_loop)])
        lines += [f"### {sc}", "", *_table(["policy", *(m.heading for m in METRICS)], rows)]
        lines += _against_open_loop(data, sc, open_loop[0])
    return lines + _no_data_note(gaps)


def against_open_loop(algo: str, e: Estimate, open_loop: float, steps: int) -> str:
    """One sentence: did `algo` improve on the open-loop gait it starts from, in words. A final
    return below the gait is a budget too small for that algorithm, not a finding about it."""
    name = algo.upper()
    if not e.has_data or math.isnan(open_loop):
        return f"- {name}: no data to compare with the open-loop gait."
    if e.low > open_loop:
        return (
            f"- {name} improves on the open-loop gait ({fmt(e.value)} against {fmt(open_loop)}; the whole CI above it)."
        )
    if e.high < open_loop:
        return (
            f"- {name} ends below the open-loop gait it starts from ({fmt(e.value)} against {fmt(open_loop)}): "
            f"{steps:,} env steps are too few for {name} to improve on it here, which says nothing about "
            f"{name} at the paper's budget."
        )
    return (
        f"- {name} is not distinguishable from the open-loop gait at {steps:,} env steps "
        f"(its CI contains {fmt(open_loop)})."
    )


def _against_open_loop(data: StudyData, scenario: str, open_loop_return: float) -> list[str]:
    cond = own_condition(scenario)
    return [
        "",
        *(
            against_open_loop(
                algo, estimate([data.scores(algo, scenario, cond, "return_mean")]), open_loop_return, data.spec.steps
            )
            for algo in data.spec.algos
        ),
        "",
    ]


def _improvement(data: StudyData, out: Path) -> list[str]:
    lines = [
        "## Probability of improvement (return, all scenarios, stratified)",
        "",
        "The probability (0 to 1) that a run of the row's algorithm has a higher final return than a run of the "
        "column's "
        "in the same scenario, averaged over scenarios, with its 95 % CI; against the open-loop gait (one "
        "deterministic policy), the fraction of the row's runs above it.",
        "",
    ]
    rows = []
    open_loop = references(data, "return_mean", OPEN_LOOP)
    for a in data.spec.algos:
        cells = []
        x = tasks(data, a, "return_mean", data.scenarios)
        for b in data.spec.algos:
            y = tasks(data, b, "return_mean", data.scenarios)
            cells.append(
                "—"
                if a == b
                else fmt_probability(probability_of_improvement(x, y), *probability_of_improvement_ci(x, y))
            )
        cells.append(
            fmt_probability(probability_of_improvement(x, open_loop), *probability_of_improvement_ci(x, open_loop))
        )
        rows.append([a.upper(), *cells])
    return lines + _table(["P(row > column)", *(a.upper() for a in data.spec.algos), "open-loop gait"], rows)


def _stability(data: StudyData, out: Path) -> list[str]:
    figures.slip_and_falls(data, out / "fig3_slip_fall.png", _caption(data))
    return [
        "## Stability: foot slip and falls (paper Figure 3)",
        "",
        "Foot slip in m/s (tangential speed of the contact points of feet pressing on the ground); "
        "fall rate as the fraction of evaluation episodes that ended in a fall.",
        "",
        "![slip and falls](fig3_slip_fall.png)",
        "",
    ]


def _energy(data: StudyData, out: Path) -> list[str]:
    figures.energy_and_smoothness(data, out / "fig4_energy_smoothness.png", _caption(data))
    lines = [
        "## Energy and smoothness (paper Figure 4)",
        "",
        "Ratios (dimensionless) to a reference in the same scenario: the open-loop gait = 1 (top) and ARS = 1 as the "
        "paper did "
        "(bottom). The open-loop gait is one deterministic policy evaluated on the runs' own episodes, so its value "
        "is a fixed "
        "divisor and its intervals carry no reference uncertainty; with ARS = 1, each bootstrap resample also "
        "resamples ARS's "
        "runs, so the intervals carry ARS's seed-to-seed spread. The paper's energy, Σu², is 0 for the open-loop "
        "gait, so only "
        "the ARS normalization exists for it; mechanical energy is what the battery pays.",
        "",
        "![energy and smoothness](fig4_energy_smoothness.png)",
        "",
    ]
    rows = []
    for metric, title in figures.ENERGY_METRICS:
        for reference in (OPEN_LOOP, "ars"):
            if reference == "ars" and "ars" not in data.spec.algos:
                continue
            values = normalized(data, metric, reference)
            rows.append(
                [
                    title,
                    f"{reference} = 1",
                    *(fmt_estimate(values[a]) if values[a].has_data else "not defined" for a in data.spec.algos),
                    _open_loop_ratio(data, metric, reference),
                ]
            )
    header = ["metric", "normalization", *(a.upper() for a in data.spec.algos), "open-loop gait"]
    return lines + _table(header, rows)


def _open_loop_ratio(data: StudyData, metric: str, reference: str) -> str:
    """The open-loop gait's value over the reference's (1 for itself), with the CI that the
    reference's runs give it."""
    gait = references(data, metric, OPEN_LOOP)
    refs = references(data, metric, reference)
    e = Estimate(normalized_iqm(gait, refs), *iqm_ci(gait, refs))
    if reference == OPEN_LOOP:
        return "1 (the reference)" if e.has_data else "not defined"
    return fmt_estimate(e) if e.has_data else "not defined"


def _terrain(data: StudyData, out: Path) -> list[str]:
    figures.terrain_performance(data, out / "fig5_terrain.png", _caption(data))
    return [
        "## Terrain and sensing (paper Figure 5)",
        "",
        "Evaluation return (Σ eq. 5 reward per episode) of each policy in its "
        "training scenario (randomized and nominal physics) and on the other terrain.",
        "",
        "![terrain performance](fig5_terrain.png)",
        "",
    ]


def _runs_per_cell(data: StudyData) -> str:
    """How many runs the study's cells (algorithm x scenario) hold, against the planned seeds."""
    cells = [(a, sc) for a in data.spec.algos for sc in data.scenarios]
    counts = sorted(sum(1 for key in data.runs if key[:2] == cell) for cell in cells)
    held = str(counts[0]) if counts[0] == counts[-1] else f"{counts[0]} to {counts[-1]}"
    return f"{held} runs per cell of the {data.spec.seeds} planned"


def summary(data: StudyData, rows: Sequence[ClaimRow]) -> list[str]:
    """The verdicts in short, before everything else: per claim the paper's numbers, our IQMs and
    the verdict, with the budget, the seeds and the code behind them, then the learning curves and,
    when the study has stress results, the robustness heat map (the figures their sections draw).
    Its rows are the claims table's own, shortened, so that the two cannot disagree. The README
    copies its claim and verdict columns, docs/verdict-study.md all of it (scripts/readme_verdict.py)."""
    trained = commits(run.provenance for run in data.runs.values())
    reason = different_code(data, data.spec.algos, data.scenarios)
    code = (
        f"one code (env fingerprint `{shared_env_fingerprint(data)}`)" if reason is None else f"not one code ({reason})"
    )
    lines = [
        "## Summary",
        "",
        f"Verdicts at {data.spec.steps:,} env steps per run (the paper trained for {PAPER_TOTAL_STEPS:,}"
        f"{_short_of_budget(data)}), "
        f"{_runs_per_cell(data)}, trained at {'commits' if ', ' in trained else 'commit'} {trained}, {code}; made "
        "by `spotbench report STUDY_DIR`. The report's claims table gives the probabilities of improvement behind "
        "each verdict and whether a larger budget could change it.",
        "",
    ]
    lines += _table(["claim (paper)", "paper's numbers", "ours (IQM over seeds)", "verdict"], [r.short() for r in rows])
    lines += [
        "The learning curves (the report's *Learning curves*: the IQM over seeds with its 95 % bootstrap band, each "
        "seed a thin line, the open-loop gait dashed):",
        "",
        f"![learning curves]({LEARNING_CURVES_FIGURE})",
        "",
    ]
    if load_stress(data).runs:
        lines += [
            "How much of its nominal return each algorithm, and the open-loop gait, keeps under each perturbation "
            "family beyond training (the report's *Robustness beyond training*; 1: all of it):",
            "",
            f"![robustness per algorithm and family]({HEAT_MAP_FIGURE})",
            "",
        ]
    return lines


def _steering_only_summary(data: StudyData) -> list[str]:
    """The summary of a study of steering scenarios alone: why the paper's claims are not judged,
    and how each algorithm tracks (report/steering.py)."""
    trained = commits(run.provenance for run in data.runs.values())
    reason = different_code(data, data.spec.algos, data.scenarios)
    code = (
        f"one code (env fingerprint `{shared_env_fingerprint(data)}`)" if reason is None else f"not one code ({reason})"
    )
    return [
        "## Summary",
        "",
        f"No claim of the paper is judged here: every scenario of this study ({', '.join(data.scenarios)}) is a "
        "steering one, and a commanded task is judged on how well it walks where it is told (*Steering* below), not "
        "on eq. 5's return, which its reward replaces with command tracking.",
        "",
        f"Policies of {data.spec.steps:,} env steps per run (the paper trained for {PAPER_TOTAL_STEPS:,}"
        f"{_short_of_budget(data)}), {_runs_per_cell(data)}, trained at {'commits' if ', ' in trained else 'commit'} "
        f"{trained}, {code}; made by `spotbench report STUDY_DIR`.",
        "",
        *steering_summary(data),
    ]


def _steering_beside(data: StudyData) -> list[str]:
    """The summary's lines on a study's steering scenarios beside its paper ones."""
    return [
        f"The steering scenarios ({', '.join(steering_scenarios(data))}) are judged on how well they walk where they "
        "are told (*Steering* below), not by the paper's claims, which their reward does not pay:",
        "",
        *steering_summary(data),
    ]


def _paper(section: Section) -> Section:
    """`section` on the study's paper scenarios only (report/data.py paper_part); nothing for a study
    of steering scenarios alone."""

    @functools.wraps(section)
    def on_paper_scenarios(data: StudyData, out: Path) -> list[str]:
        paper = paper_part(data)
        return [] if paper is None else section(paper, out)

    return on_paper_scenarios


def _claims(data: StudyData, rows: Sequence[ClaimRow]) -> list[str]:
    lines = [
        "## The paper's claims beside ours",
        "",
        "Verdict from the probability of improvement: *supported* when the claimed algorithm beats every other with "
        "a CI above "
        "0.5, *contradicted* when one beats it with a CI below 0.5, otherwise not resolved; a claim *in all "
        "scenarios* is judged in each scenario (supported only if in every one, contradicted if in any one), the "
        "others over all scenarios pooled; with fewer than "
        f"{MIN_SEEDS_FOR_VERDICT} runs per cell no verdict is given, only the direction of our data. Returns are on "
        "different "
        "scales (the paper gives no reward weights), so orderings are compared, not raw values. Units are those of "
        "the tables "
        "above; convergence is scored by each run's mean evaluation return over its learning curve, up to the fewest "
        "env steps any run of the scenario reached (so that a run that stopped short of the budget is compared over "
        "the same range).",
        "",
        f"- {budget_statement(data)}",
        "- Leave-one-out: each supported or contradicted verdict was recomputed without each run in turn "
        f"({LEAVE_ONE_OUT_SAMPLES:,} resamples each); a verdict that dropping one run changes says *decided by* that "
        "run, and what it becomes without it.",
        "- No verdict is given across runs that do not share one env fingerprint and, per algorithm, one trainer "
        "fingerprint (see *One code*).",
        "- The last column says whether a larger budget could change the verdict: the algorithms whose learning "
        "curves were still moving at the end (see *Budget*).",
        "",
    ]
    header = ["claim (paper)", "paper's numbers", "ours", "verdict", "with a larger budget"]
    return lines + _table(header, [r.cells() for r in rows])


SECTIONS: tuple[Section, ...] = (
    _setup,
    _code,
    _learning_curves,
    _budget,
    _paper(by_budget_section),  # only for studies whose runs kept milestones (report/by_budget.py)
    cost_section,
    _paper(_final_performance),
    _paper(gait_strip),  # only for studies whose runs keep an export (report/gaits.py)
    _paper(policies_section),  # likewise (report/policies.py)
    _paper(_per_seed),
    _paper(_improvement),
    _paper(_stability),
    _paper(_energy),
    _paper(_terrain),
    _paper(contact_section),  # only for studies that trained a terrain with and without contacts (report/sensing.py)
    _paper(transfer_section),  # only for studies with sim-to-sim results (`spotbench sim2sim STUDY_DIR`)
    _paper(robustness_section),  # only for studies with stress results (`spotbench stress STUDY_DIR`)
    steering_section,  # only for studies with a steering scenario (report/steering.py)
)
"""The report's sections between its summary and its claims table, in order; _paper(section) reads
the paper's scenarios only (a steering scenario is judged on tracking: report/steering.py)."""


def write_report(study_dir: Path) -> Path:
    """Read a study, draw its figures and write report.md into STUDY_DIR/report/; returns its path."""
    data = load_study(study_dir)
    out = Path(study_dir) / "report"
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# spotbench study report: `{data.spec.preset}`", ""]
    paper = paper_part(data)
    rows: list[ClaimRow] = []
    if paper is None:  # steering scenarios alone: no claim of the paper to judge
        lines += _steering_only_summary(data)
    else:
        rows = [claim_row(paper, c) for c in CLAIMS] + [r for r in (contact_claim(paper),) if r is not None]
        rows += robustness_claims(paper)
        lines += summary(paper, rows)
        if paper is not data:
            lines += _steering_beside(data)
    for section in SECTIONS:
        lines += section(data, out)
    if paper is not None:
        lines += _claims(paper, rows)
    atomic_write_text(out / "report.md", "\n".join(lines).rstrip("\n") + "\n")
    return out / "report.md"
