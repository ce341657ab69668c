"""Reading a study directory into plain tables: curves and evaluation summaries per run."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from spotbench.errors import UsageError
from spotbench.evaluate.evaluator import condition_name
from spotbench.study.runner import load_spec, open_loop_dir, run_dir
from spotbench.train.rundir import RunDir


@dataclass
class RunData:
    curve: list[dict[str, float]]
    evals: dict[str, dict[str, float]]
    status: dict


@dataclass
class StudyData:
    path: Path
    spec: dict
    runs: dict[tuple[str, str, int], RunData] = field(default_factory=dict)
    open_loop: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    wall_s: float | None = None

    @property
    def scenarios(self) -> list[str]:
        return [f"{t}-{s}" for t in self.spec["terrains"] for s in self.spec["sensing"]]

    def scores(self, algo: str, scenario: str, condition: str, metric: str) -> list[float]:
        """One value per seed: the run's evaluation summary `metric` in `condition`."""
        out = []
        for seed in range(self.spec["seeds"]):
            run = self.runs.get((algo, scenario, seed))
            if run is not None and condition in run.evals:
                out.append(float(run.evals[condition][metric]))
        return out


def own_condition(scenario: str, randomize: bool = True) -> str:
    terrain, _, sensing = scenario.partition("-")
    return condition_name(terrain, sensing, randomize)


def cross_condition(scenario: str) -> str:
    terrain, _, sensing = scenario.partition("-")
    return condition_name("rough" if terrain == "flat" else "flat", sensing, True)


def _evals(folder: Path) -> dict[str, dict[str, float]]:
    out = {}
    for path in sorted((folder / "eval").glob("*.json")) if (folder / "eval").is_dir() else []:
        try:
            out[path.stem] = json.loads(path.read_text())["summary"]
        except (json.JSONDecodeError, KeyError) as exc:
            raise UsageError(f"corrupt evaluation file {path}: {exc}") from None
    return out


def load_study(study_dir: Path) -> StudyData:
    study_dir = Path(study_dir)
    spec = load_spec(study_dir)
    data = StudyData(study_dir, spec)
    for scenario in data.scenarios:
        data.open_loop[scenario] = _evals(open_loop_dir(study_dir, scenario))
        for algo in spec["algos"]:
            for seed in range(spec["seeds"]):
                folder = run_dir(study_dir, algo, scenario, seed)
                run = RunDir(folder)
                if run.state() != "finished":
                    data.missing.append(f"{algo} {scenario} seed {seed}")
                    continue
                data.runs[(algo, scenario, seed)] = RunData(run.curve_rows(), _evals(folder), json.loads(run.status.read_text()))
    timing = study_dir / "timing.json"
    if timing.is_file():
        data.wall_s = sum(s["wall_s"] for s in json.loads(timing.read_text())["sessions"])
    if not data.runs:
        raise UsageError(f"{study_dir} has no finished runs yet: run `spotbench study` first")
    return data
