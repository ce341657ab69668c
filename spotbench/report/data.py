"""Reading a study directory into plain tables: learning curves, evaluation summaries and the
provenance (commit and fingerprint, train/fingerprint.py) per run.

Only the files the report needs are read (study/layout.py, train/rundir.py and, for a steering
scenario's tracking evaluations, spotbench/steering.py say where they are); each is checked, and
one that is not what it should be stops the report with a one-line error naming it. Other files
in the directory are ignored. A metric missing from an evaluation summary is NaN, which the
statistics carry through as "no data" (report/stats.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from spotbench.errors import UsageError
from spotbench.fileio import read_json
from spotbench.scenarios import (
    condition_name,
    evaluation_conditions,
    is_steering,
    other_terrain,
    paper_order,
    scenario_parts,
)
from spotbench.steering import TrackingEpisode, tracking_path
from spotbench.study.jobs import cores_used
from spotbench.study.layout import Session, load_spec, open_loop_dir, run_dir, sessions
from spotbench.study.spec import StudySpec
from spotbench.train.rundir import RunDir

Summary = dict[str, float]


@dataclass(frozen=True)
class Provenance:
    """What a run's (or the open-loop reference's) config.json says made it; None where it says
    nothing (made before spotbench recorded it, or outside a git checkout for the commit)."""

    env: str | None = None
    trainer: str | None = None
    commit: str | None = None
    dirty: bool = False

    @property
    def commit_label(self) -> str:
        if self.commit is None:
            return "not recorded"
        return f"`{self.commit[:10]}`" + (" with uncommitted changes" if self.dirty else "")


@dataclass(frozen=True)
class RunCost:
    """What a finished run took, as its status.json and config.json say: wall time of training and
    its learning-curve evaluations (NaN where not recorded), the cores it kept busy, and the CPU
    that finished it (None in runs made before spotbench recorded it)."""

    wall_s: float = math.nan
    cores: int | None = None
    cpu: dict[str, Any] | None = None


@dataclass(frozen=True)
class Tracking:
    """A policy's tracking evaluation on the named commands (RUN/eval/tracking-<scenario>-randomized.json,
    open-loop/<scenario>/eval/ for the commanded gait)."""

    file: Path
    seeds: tuple[int, ...]
    horizon: int
    episodes: tuple[TrackingEpisode, ...]


@dataclass
class RunData:
    curve: list[dict[str, float]]
    evals: dict[str, Summary]
    """Evaluation summaries by condition name."""
    provenance: Provenance = field(default_factory=Provenance)
    sim2sim: dict[str, Any] | None = None
    """The run's sim-to-sim result (RUN/eval/sim2sim.json, `spotbench sim2sim STUDY_DIR`), if made."""
    sim2sim_provenance: Provenance = field(default_factory=Provenance)
    """The code that computed that result (none recorded before spotbench recorded it)."""
    cost: RunCost = field(default_factory=RunCost)
    env_steps: int | None = None
    """In a study as of a milestone (as_of): the env steps at which the run kept that milestone's
    policy (its status.json); None in the study itself, whose curves end where their runs did."""
    tracking: Tracking | None = None
    """A steering run's tracking evaluation on the named commands, if made."""


@dataclass
class StudyData:
    path: Path
    spec: StudySpec
    runs: dict[tuple[str, str, int], RunData] = field(default_factory=dict)
    open_loop: dict[str, dict[str, Summary]] = field(default_factory=dict)
    """Per scenario, the open-loop gait's summaries by condition name."""
    open_loop_provenance: dict[str, Provenance] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    """Runs of the spec that have not finished."""
    sessions: list[Session] = field(default_factory=list)
    curve_every: int | None = None
    """Env steps between learning-curve evaluations, where not spec.steps // spec.eval_points: a
    study as of a milestone (as_of) keeps its runs' curves, evaluated at the full budget's spacing."""
    open_loop_tracking: dict[str, Tracking] = field(default_factory=dict)
    """Per steering scenario, the commanded open-loop gait's tracking evaluation, if made."""

    @property
    def scenarios(self) -> list[str]:
        """The study's scenarios in the order of the paper's Figure 2: flat before rough, with
        contact sensing before without."""
        return sorted(self.spec.scenarios, key=paper_order)

    def scores(self, algo: str, scenario: str, condition: str, metric: str) -> list[float]:
        """One value per finished run that was evaluated in `condition`: its summary's `metric`
        (NaN, "no data", when the summary lacks it)."""
        return [v for _, v in self.seed_scores(algo, scenario, condition, metric)]

    def seed_scores(self, algo: str, scenario: str, condition: str, metric: str) -> list[tuple[int, float]]:
        """scores() with the seed of each run."""
        out = []
        for seed in range(self.spec.seeds):
            run = self.runs.get((algo, scenario, seed))
            if run is not None and condition in run.evals:
                out.append((seed, run.evals[condition].get(metric, float("nan"))))
        return out

    def open_loop_score(self, scenario: str, condition: str, metric: str) -> float:
        """The open-loop gait's value (one deterministic policy); NaN when it was not evaluated."""
        return self.open_loop.get(scenario, {}).get(condition, {}).get(metric, float("nan"))

    def steps_used(self, scenario: str, algo: str | None = None) -> list[int]:
        """The env steps each run of the scenario (of `algo`, when given) reached, its curve's last point; sorted."""
        return sorted(
            int(max(r["env_steps"] for r in run.curve))
            for (a, sc, _), run in self.runs.items()
            if sc == scenario and algo in (None, a) and run.curve
        )

    def policy_steps(self, scenario: str, algo: str) -> list[int]:
        """The env steps at which each run's evaluated policy was taken: its milestone's in a study
        as of a milestone (as_of), otherwise where the run ended (steps_used); sorted."""
        kept = [
            run.env_steps
            for (a, sc, _), run in self.runs.items()
            if (a, sc) == (algo, scenario) and run.env_steps is not None
        ]
        return sorted(kept) if kept else self.steps_used(scenario, algo)

    def curve_end(self, scenario: str) -> float:
        """The last evaluation point of the learning curves that every run of the scenario reached:
        the range over which curves are compared, since ARS stops short of the budget and PPO past
        it. Curves are evaluated every spec.steps // spec.eval_points env steps (and at their end),
        so every run is scored on the same points."""
        fewest = min(self.steps_used(scenario), default=math.inf)
        every = self.curve_every or max(1, self.spec.steps // self.spec.eval_points)
        return fewest if math.isinf(fewest) else float(fewest // every * every)

    def curve_baseline(self, scenario: str) -> float:
        """The open-loop gait's return on the learning curves' episodes of the scenario (the same in
        every row of every curve of it); NaN when no run has a curve."""
        curves = [run.curve for (_, sc, _), run in sorted(self.runs.items()) if sc == scenario and run.curve]
        return curves[0][0]["baseline_return"] if curves else float("nan")

    def seed_curve_scores(self, algo: str, scenario: str) -> list[tuple[int, float]]:
        """Per run (with its seed), the mean evaluation return over its learning curve up to
        curve_end(scenario): how fast it learned, over the same range of env steps for every run."""
        end, out = self.curve_end(scenario), []
        for seed in range(self.spec.seeds):
            run = self.runs.get((algo, scenario, seed))
            points = [r["return_mean"] for r in run.curve if r["env_steps"] <= end] if run is not None else []
            if points:
                out.append((seed, sum(points) / len(points)))
        return out


def own_condition(scenario: str, randomize: bool = True) -> str:
    terrain, sensing, steer = scenario_parts(scenario)
    return condition_name(terrain, sensing, randomize, steer)


def cross_condition(scenario: str) -> str:
    """The other terrain, same sensing, randomized physics."""
    terrain, sensing, steer = scenario_parts(scenario)
    return condition_name(other_terrain(terrain), sensing, True, steer)


def paper_part(data: StudyData) -> StudyData | None:
    """The study restricted to its paper scenarios, those that eq. 5's return and the paper's claims
    judge: the study itself when it has no steering scenario, None when it has only steering ones
    (a commanded task is judged on how it tracks its commands: report/steering.py)."""
    paper = tuple(sc for sc in data.spec.scenarios if not is_steering(sc))
    if len(paper) == len(data.spec.scenarios):
        return data
    if not paper:
        return None
    return StudyData(
        data.path,
        replace(data.spec, scenario_list=paper),
        runs={key: run for key, run in data.runs.items() if key[1] in paper},
        open_loop={sc: v for sc, v in data.open_loop.items() if sc in paper},
        open_loop_provenance={sc: v for sc, v in data.open_loop_provenance.items() if sc in paper},
        missing=[m for m in data.missing if m.split()[1] in paper],
        sessions=data.sessions,
        curve_every=data.curve_every,
    )


def _summary(path: Path) -> Summary:
    summary = read_json(path, keys=("summary",), what="an evaluation file")["summary"]
    if not isinstance(summary, dict):
        raise UsageError(f"corrupt evaluation file {path}: its summary is not an object")
    try:
        return {k: float(v) for k, v in summary.items()}
    except (TypeError, ValueError):
        raise UsageError(f"corrupt evaluation file {path}: its summary holds a value that is not a number") from None


TRACKED_KEYS = (
    "command_name",
    "command",
    "seed",
    "rms_vx",
    "rms_vy",
    "rms_wz",
    "error",
    "mean_vx",
    "mean_vy",
    "mean_wz",
    "drift",
    "heading_drift",
    "fall",
    "survival_time",
    "path",
)


def _number(value: Any) -> float:
    """A JSON number (null, how a NaN may be written, is NaN); TypeError for anything else."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(value)
    return float(value)


def _tracked(record: Any) -> TrackingEpisode:
    if not isinstance(record, dict) or not set(TRACKED_KEYS) <= set(record):
        raise KeyError("episode")
    command = tuple(_number(v) for v in record["command"])
    path = [[_number(v) for v in point] for point in record["path"]]
    seed, fall = record["seed"], record["fall"]
    if len(command) != 3 or any(len(p) != 3 for p in path) or not isinstance(fall, bool):
        raise ValueError("episode")
    if isinstance(seed, bool) or not isinstance(seed, int) or not isinstance(record["command_name"], str):
        raise TypeError("episode")
    return TrackingEpisode(
        command_name=record["command_name"],
        command=command,  # type: ignore[arg-type]
        seed=seed,
        rms_vx=_number(record["rms_vx"]),
        rms_vy=_number(record["rms_vy"]),
        rms_wz=_number(record["rms_wz"]),
        error=_number(record["error"]),
        mean_vx=_number(record["mean_vx"]),
        mean_vy=_number(record["mean_vy"]),
        mean_wz=_number(record["mean_wz"]),
        drift=_number(record["drift"]),
        heading_drift=_number(record["heading_drift"]),
        fall=fall,
        survival_time=_number(record["survival_time"]),
        path=path,
    )


def _tracking(folder: Path, scenario: str) -> Tracking | None:
    """The tracking evaluation of a steering scenario's run or reference in `folder` (randomized
    physics); None for a paper scenario or when it was not made; a one-line error naming the file
    when it is not one."""
    if not is_steering(scenario):
        return None
    path = tracking_path(folder, scenario)
    if not path.is_file():
        return None
    record = read_json(path, keys=("scenario", "horizon", "seeds", "episodes"), what="a tracking evaluation")
    try:
        if record["scenario"] != scenario:
            raise ValueError("scenario")
        seeds = tuple(int(s) for s in record["seeds"])
        episodes = tuple(_tracked(e) for e in record["episodes"])
        horizon = record["horizon"]
        if isinstance(horizon, bool) or not isinstance(horizon, int) or not episodes:
            raise TypeError("horizon")
    except (KeyError, TypeError, ValueError):
        raise UsageError(
            f"corrupt tracking file {path}: not a tracking evaluation of {scenario} (spotbench.evaluate.tracking)"
        ) from None
    return Tracking(path, seeds, horizon, episodes)


def _evals(folder: Path, scenario: str) -> dict[str, Summary]:
    paths = {c.name: folder / "eval" / f"{c.name}.json" for c in evaluation_conditions(scenario)}
    return {c: _summary(p) for c, p in paths.items() if p.exists()}


SIM2SIM_FILE = "sim2sim.json"
"""spotbench.evaluate.sim2sim.RESULT_FILE (not imported: it loads the simulator)."""
SIM2SIM_KEYS = ("trained_in", "transferred_to", "seeds", "gap", "beats_open_loop", "survives")


def _sim2sim(folder: Path) -> tuple[dict[str, Any] | None, Provenance]:
    """The run's sim-to-sim result and the code that computed it, (None, empty) when it has none; a
    one-line error when it is malformed."""
    path = folder / "eval" / SIM2SIM_FILE
    if not path.is_file():
        return None, Provenance()
    result = read_json(path, keys=SIM2SIM_KEYS, what="a run's sim-to-sim result")
    own, other = result["trained_in"], result["transferred_to"]
    try:
        for who in ("policy", "open_loop"):
            for metric in ("return_mean", "mean_forward_velocity", "fall_rate"):
                entry = result["gap"][who][metric]
                for key in ("own", "other", "relative"):
                    value = entry[key]
                    if value is not None and not isinstance(value, (int, float)):
                        raise TypeError(key)
        if not all(isinstance(result["beats_open_loop"][e]["learned"], bool) for e in (own, other)):
            raise TypeError("learned")
    except (KeyError, TypeError):
        raise UsageError(f"corrupt file {path}: not a sim-to-sim result of `spotbench sim2sim`") from None
    return result, provenance_of(result, path)


def _provenance(folder: Path) -> Provenance:
    """The commit and fingerprint in folder/config.json; an empty Provenance without the file or
    without those keys; a one-line error when they are there but malformed."""
    path = folder / "config.json"
    if not path.is_file():
        return Provenance()
    config = read_json(path, what="a run's config.json")
    if not isinstance(config, dict):
        raise UsageError(f"corrupt file {path}: expected a JSON object (a run's config.json)")
    return provenance_of(config, path)


def provenance_of(record: dict[str, Any], path: Path) -> Provenance:
    """The commit and fingerprints a record read from `path` carries (a config.json, or an
    evaluation result: stress.json, sim2sim.json); an empty Provenance for one made before spotbench
    recorded them; a one-line error naming `path` when they are there but malformed."""
    fingerprint, commit = record.get("fingerprint") or {}, record.get("commit") or {}
    if not isinstance(fingerprint, dict) or not isinstance(commit, dict):
        raise UsageError(f"corrupt file {path}: 'fingerprint' and 'commit' must be objects or null")
    values = (fingerprint.get("env"), fingerprint.get("trainer"), commit.get("sha"))
    if not all(v is None or isinstance(v, str) for v in values):
        raise UsageError(f"corrupt file {path}: fingerprints and the commit must be strings")
    return Provenance(*values, dirty=bool(commit.get("dirty", False)))


def _cost(run: RunDir, algo: str) -> RunCost:
    """The run's RunCost; a one-line error naming the file when a recorded value is malformed."""
    status = read_json(run.status, what="a run's status.json")
    config = read_json(run.config, what="a run's config.json") if run.config.is_file() else {}
    wall_s, cpu = status.get("wall_s", math.nan), status.get("cpu")
    if isinstance(wall_s, bool) or not isinstance(wall_s, (int, float)) or not (cpu is None or isinstance(cpu, dict)):
        raise UsageError(f"corrupt file {run.status}: 'wall_s' must be a number and 'cpu' an object")
    workers = config.get("workers") if isinstance(config, dict) else None
    cores = cores_used(algo, workers) if isinstance(workers, int) and not isinstance(workers, bool) else None
    return RunCost(float(wall_s), cores, cpu)


MILESTONES_DIR = "milestones"
"""spotbench.train.milestones.MILESTONES_DIR (not imported: it loads torch): a run keeps the policy of
its milestone at m env steps as the finished run directory RUN/milestones/<m>/."""


def budgets(spec: StudySpec) -> list[int]:
    """The budgets a study's verdicts can be given at: its milestones and its own budget, ascending."""
    return sorted({*spec.milestones, spec.steps})


def as_of(data: StudyData, steps: int) -> StudyData:
    """The study as a study of budget `steps` (one of its milestones) would be: the same runs, each
    with its milestone's evaluations (RUN/milestones/<steps>/eval/, the same protocol as the run's
    own) and its provenance, and its learning curve up to the env steps at which that policy was
    kept (the curve such a run would have had; ARS, which never exceeds its budget, kept its
    policy short of it). A run without that milestone (resumed past it: spotbench.train.milestones)
    is missing. `steps` equal to the study's budget is the study itself."""
    if steps == data.spec.steps:
        return data
    if steps not in data.spec.milestones:
        raise UsageError(
            f"{steps:,} env steps is not a milestone of {data.path} "
            f"(its milestones: {', '.join(f'{m:,}' for m in data.spec.milestones) or 'none'})"
        )
    view = StudyData(
        data.path,
        replace(data.spec, steps=steps, milestones=()),
        open_loop=data.open_loop,
        open_loop_provenance=data.open_loop_provenance,
        missing=list(data.missing),
        sessions=data.sessions,
        curve_every=data.curve_every or max(1, data.spec.steps // data.spec.eval_points),
    )
    for (algo, scenario, seed), run in sorted(data.runs.items()):
        kept = RunDir(run_dir(data.path, algo, scenario, seed) / MILESTONES_DIR / str(steps))
        if kept.state() != "finished":
            view.missing.append(f"{algo} {scenario} seed {seed} (no {steps:,}-step milestone)")
            continue
        env_steps = read_json(kept.status, what="a milestone's status.json").get("env_steps")
        if isinstance(env_steps, bool) or not isinstance(env_steps, int):
            raise UsageError(f"corrupt file {kept.status}: 'env_steps' must be a whole number, got {env_steps!r}")
        view.runs[(algo, scenario, seed)] = RunData(
            [r for r in run.curve if r["env_steps"] <= env_steps],
            _evals(kept.path, scenario),
            _provenance(kept.path),
            cost=_cost(kept, algo),
            env_steps=env_steps,
            tracking=_tracking(kept.path, scenario),
        )
    return view


def load_study(study_dir: Path) -> StudyData:
    """Everything the report shows, read from `study_dir`."""
    study_dir = Path(study_dir)
    data = StudyData(study_dir, load_spec(study_dir))
    for scenario in data.scenarios:
        data.open_loop[scenario] = _evals(open_loop_dir(study_dir, scenario), scenario)
        data.open_loop_provenance[scenario] = _provenance(open_loop_dir(study_dir, scenario))
        gait = _tracking(open_loop_dir(study_dir, scenario), scenario)
        if gait is not None:
            data.open_loop_tracking[scenario] = gait
        for algo in data.spec.algos:
            for seed in range(data.spec.seeds):
                run = RunDir(run_dir(study_dir, algo, scenario, seed))
                if run.state() != "finished":
                    data.missing.append(f"{algo} {scenario} seed {seed}")
                    continue
                curve = run.curve_rows()
                if not curve:  # the trainer evaluates once more before it marks a run finished
                    raise UsageError(f"{run.curve} has no learning-curve point, yet its run is marked finished")
                sim2sim, sim2sim_provenance = _sim2sim(run.path)
                data.runs[(algo, scenario, seed)] = RunData(
                    curve,
                    _evals(run.path, scenario),
                    _provenance(run.path),
                    sim2sim,
                    sim2sim_provenance,
                    _cost(run, algo),
                    tracking=_tracking(run.path, scenario),
                )
    data.sessions = sessions(study_dir)
    if not data.runs:
        raise UsageError(f"{study_dir} has no finished runs yet: run `spotbench study` first")
    return data
