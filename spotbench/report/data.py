"""Reading a study directory into plain tables: learning curves and evaluation summaries per run.

Only the files the report needs are read (study/layout.py and train/rundir.py say where they
are); each is checked, and one that is not what it should be stops the report with a one-line
error naming it. Other files in the directory are ignored. A metric missing from an evaluation
summary is NaN, which the statistics carry through as "no data" (report/stats.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from spotbench.errors import UsageError
from spotbench.fileio import read_json
from spotbench.scenarios import condition_name, evaluation_conditions, other_terrain, parse_scenario
from spotbench.study.layout import load_spec, open_loop_dir, run_dir, wall_times
from spotbench.study.spec import StudySpec
from spotbench.train.rundir import RunDir

Summary = dict[str, float]


@dataclass
class RunData:
    curve: list[dict[str, float]]
    evals: dict[str, Summary]
    """Evaluation summaries by condition name."""


@dataclass
class StudyData:
    path: Path
    spec: StudySpec
    runs: dict[tuple[str, str, int], RunData] = field(default_factory=dict)
    open_loop: dict[str, dict[str, Summary]] = field(default_factory=dict)
    """Per scenario, the open-loop gait's summaries by condition name."""
    missing: list[str] = field(default_factory=list)
    """Runs of the spec that have not finished."""
    wall_s: float | None = None

    @property
    def scenarios(self) -> list[str]:
        return self.spec.scenarios

    def scores(self, algo: str, scenario: str, condition: str, metric: str) -> list[float]:
        """One value per finished run that was evaluated in `condition`: its summary's `metric`
        (NaN, "no data", when the summary lacks it)."""
        out = []
        for seed in range(self.spec.seeds):
            run = self.runs.get((algo, scenario, seed))
            if run is not None and condition in run.evals:
                out.append(run.evals[condition].get(metric, float("nan")))
        return out

    def open_loop_score(self, scenario: str, condition: str, metric: str) -> float:
        """The open-loop gait's value (one deterministic policy); NaN when it was not evaluated."""
        return self.open_loop.get(scenario, {}).get(condition, {}).get(metric, float("nan"))

    def curve_scores(self, algo: str, scenario: str) -> list[float]:
        """Per run, the mean evaluation return over its learning curve (how fast it learned)."""
        out = []
        for seed in range(self.spec.seeds):
            run = self.runs.get((algo, scenario, seed))
            if run is not None:
                out.append(sum(r["return_mean"] for r in run.curve) / len(run.curve))
        return out


def own_condition(scenario: str, randomize: bool = True) -> str:
    terrain, sensing = parse_scenario(scenario)
    return condition_name(terrain, sensing, randomize)


def cross_condition(scenario: str) -> str:
    """The other terrain, same sensing, randomized physics."""
    terrain, sensing = parse_scenario(scenario)
    return condition_name(other_terrain(terrain), sensing, True)


def _summary(path: Path) -> Summary:
    summary = read_json(path, keys=("summary",), what="an evaluation file")["summary"]
    if not isinstance(summary, dict):
        raise UsageError(f"corrupt evaluation file {path}: its summary is not an object")
    try:
        return {k: float(v) for k, v in summary.items()}
    except (TypeError, ValueError):
        raise UsageError(f"corrupt evaluation file {path}: its summary holds a value that is not a number") from None


def _evals(folder: Path, scenario: str) -> dict[str, Summary]:
    paths = {c: folder / "eval" / f"{c}.json" for c in (condition_name(*t) for t in evaluation_conditions(scenario))}
    return {c: _summary(p) for c, p in paths.items() if p.exists()}


def load_study(study_dir: Path) -> StudyData:
    """Everything the report shows, read from `study_dir`."""
    study_dir = Path(study_dir)
    data = StudyData(study_dir, load_spec(study_dir))
    for scenario in data.scenarios:
        data.open_loop[scenario] = _evals(open_loop_dir(study_dir, scenario), scenario)
        for algo in data.spec.algos:
            for seed in range(data.spec.seeds):
                run = RunDir(run_dir(study_dir, algo, scenario, seed))
                if run.state() != "finished":
                    data.missing.append(f"{algo} {scenario} seed {seed}")
                    continue
                curve = run.curve_rows()
                if not curve:  # the trainer evaluates once more before it marks a run finished
                    raise UsageError(f"{run.curve} has no learning-curve point, yet its run is marked finished")
                data.runs[(algo, scenario, seed)] = RunData(curve, _evals(run.path, scenario))
    sessions = wall_times(study_dir)
    data.wall_s = sum(sessions) if sessions else None
    if not data.runs:
        raise UsageError(f"{study_dir} has no finished runs yet: run `spotbench study` first")
    return data
