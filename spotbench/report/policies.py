"""The report's table of pretrained policies: every run of the study that keeps a pickle-free
export (a shareable study's RUN/export), with its held-out return beside the open-loop gait's on
the same episodes, and the best seed of each algorithm and scenario marked. The list of the verdict
study's policies in docs/verdict-study.md#the-pretrained-policies is this table (copied by
scripts/readme_verdict.py).

The evaluation seeds are the study's (spotbench.seeds.STUDY), which no training run ever sees.
"""

from __future__ import annotations

import math
from pathlib import Path

from spotbench.report.data import StudyData, own_condition
from spotbench.report.markdown import table
from spotbench.report.robustness import OWNER_HEADER, load_stress, owner_cells, owner_view
from spotbench.scenarios import parse_scenario
from spotbench.study.layout import run_dir


def exported_runs(data: StudyData, algo: str, scenario: str) -> list[tuple[int, float, Path]]:
    """(seed, mean held-out return, run directory) of each run of `algo` in `scenario` that keeps an
    export and was evaluated in its own scenario."""
    from spotbench.deploy.bundle import SPEC_FILE

    runs = []
    for seed, value in data.seed_scores(algo, scenario, own_condition(scenario), "return_mean"):
        folder = run_dir(data.path, algo, scenario, seed)
        if math.isfinite(value) and (folder / "export" / SPEC_FILE).is_file():
            runs.append((seed, value, folder))
    return runs


def best_exports(data: StudyData, scenario: str) -> dict[str, tuple[int, float, Path]]:
    """Per algorithm: the seed, mean return and export folder of its best exported run in `scenario`
    (highest mean held-out return; the lower seed on a tie)."""
    best = {}
    for algo in data.spec.algos:
        runs = exported_runs(data, algo, scenario)
        if runs:
            seed, value, folder = _best(runs)
            best[algo] = (seed, value, folder / "export")
    return best


def _best(runs: list[tuple[int, float, Path]]) -> tuple[int, float, Path]:
    """The run of highest return; the lower seed on a tie."""
    return max(runs, key=lambda r: (r[1], -r[0]))


def _percent(fraction: float) -> str:
    return f"{fraction:.0%}" if math.isfinite(fraction) else "no data"


def policies_section(data: StudyData, out: Path) -> list[str]:
    """The section's Markdown (nothing when no run of the study has an export). With stress results
    (`spotbench stress STUDY_DIR`), what a robot owner choosing an export needs besides: its worst
    family's robustness, the largest push it survives, and the recommended export of each scenario
    (report/robustness.py's owner_view)."""
    views = owner_view(load_stress(data))
    rows = []
    for scenario in data.scenarios:
        condition = own_condition(scenario)
        episodes = data.spec.final_episodes_on(parse_scenario(scenario)[0])
        gait = data.open_loop_score(scenario, condition, "return_mean")
        for algo in data.spec.algos:
            falls = dict(data.seed_scores(algo, scenario, condition, "fall_rate"))
            runs = exported_runs(data, algo, scenario)
            best_seed = _best(runs)[0] if runs else None
            for seed, value, folder in runs:
                marked = " **(best)**" if seed == best_seed else ""
                rows.append(
                    [
                        f"`{folder}`{marked}",
                        f"{algo.upper()} seed {seed}",
                        scenario,
                        f"{value:.1f} ({episodes} episodes)",
                        f"{gait:.1f}",
                        _percent(falls.get(seed, math.nan)),
                        *(owner_cells(views.get((algo, scenario, seed))) if views else []),
                    ]
                )
    if not rows:
        return []
    lines = [
        "## Pretrained policies",
        "",
        "Every run that keeps its pickle-free export, with its mean return (Σ eq. 5 reward per episode, randomized "
        "physics, its own scenario) on the study's evaluation seeds, which no training run sees, beside the open-loop "
        "gait's on the same episodes; *best* marks each algorithm's best seed in each scenario. Watch one with "
        "`spotbench walk --policy RUN_DIR --gif FILE`; docs/robot.md puts one on a robot."
        + (
            " With the stress suite's results: each export's worst perturbation family and its robustness there "
            "(mean return over the family's levels / its nominal return), the largest push it survived without a "
            "fall, and *recommended*: the export of each scenario whose worst family is least bad (see *Robustness "
            "beyond training*)."
            if views
            else ""
        ),
        "",
    ]
    header = ["run (its export/)", "policy", "scenario", "held-out return", "open-loop gait", "falls"]
    return lines + table(header + (OWNER_HEADER if views else []), rows)
