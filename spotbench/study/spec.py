"""What a study runs: the grid algorithms x terrains x sensing x seeds (or an explicit list of
scenarios), each run's budget, and how it is evaluated. Three presets:

- paper: the paper's grid, ARS, SAC and PPO x flat, rough x contact, no-contact x 5 seeds x 4 M
  steps, Table 1's hyperparameters, 10 s episodes.
- quick: all three algorithms on flat terrain with and without contact sensing (each policy also
  evaluated on rough terrain), 2 seeds, 30 k steps each, sized to finish in under 30 minutes on a
  2-core machine, with Table 1's hyperparameters.
  Its one deviation, printed in every report made from it: 4 s episodes (200 steps), so that ARS
  (64 directions x 2 rollouts) fits one update of at most 25.6 k steps in the budget; at 10 s
  episodes an update costs 64 k. SAC, at one gradient step per env step (~55 steps/s on one core),
  is what bounds the budget. (With 8 directions instead, ARS's updates were mostly noise: its return
  fell from 25 to -31 over 9 updates.)

- verdict: the study that judges the paper's claims within one workstation's reach: ARS, SAC and
  PPO x the paper's four scenarios (VERDICT_SCENARIOS: flat-contact and rough-no-contact, its
  easiest and hardest, which the study trained first, then flat-no-contact and rough-contact) x 5 seeds
  (rliable's minimum per cell, and what leaves a 4-run cell after dropping any one seed) x 300 k
  env steps, 10 s episodes (500 steps, as the paper preset), Table 1's hyperparameters with
  hyperparams.py's stated deviations, and SAC's precision fixed in the spec (VERDICT_SAC_PRECISION,
  never "auto", so that every machine that continues the study trains SAC alike), one core per
  run (SAC, most of the cost, uses one anyway: with one environment worker each, the local pool
  runs as many runs at once as there are cores: 10 h instead of 18 h on 2 cores). Its finished
  runs are shareable: each is exported pickle-free and its pickles deleted (study/share.py), so
  that the study directory can be committed and continued from what is committed.

  Its evaluation episodes, from the open-loop gait's 10 s return over 40 (60) randomized
  episodes on the STUDY seeds (measured for this preset): flat ground mean 230, SD 35, no falls;
  rough ground mean 4 to 8, SD 81 to 84, 13 to 15 % of episodes falling. A run's mean over n
  episodes has a standard error of SD / sqrt(n), to be set against the differences between
  algorithms, which at this budget are tens of return units (SAC +52 above the gait at 200 k
  steps, 2 SE 15.5, scripts/learning_check.py):
  * final evaluations, 20 episodes per flat condition (SE 8) and 80 per rough condition (SE 9):
    rough ground needs (81 / 35)^2 ~ 5 times the episodes for the same precision; 4 times gives
    nearly the same SE for every condition, so that each cell's bootstrap interval is the spread
    of the seeds, not of the episodes. All policies meet the same seeds, so their differences
    pair and are more precise still.
  * learning curves, 20 points of 10 episodes on flat ground (SE 11 a point) and 20 on rough
    (SE 18): the report's "still improving" test compares a quarter of the curve (5 points, SE
    5 and 8 per seed) with the quarter before, and consecutive points share their episodes.
  Evaluation costs at most 170 k env steps per flat-trained run and 310 k per rough-trained one
  (falls end episodes early), under a tenth of the study's core-hours: SAC's training is most of
  the rest.

- budget: the verdict study's flat-contact cell at the paper's budget, where two of its claims are
  decided ("ARS reaches the highest final return on flat terrain with contact sensing" and
  "ARS converges fastest"): ARS and PPO x 5 seeds x 4 M env steps, with the verdict preset's
  trainer settings (one worker per run, SAC's precision fixed should SAC be added with --algos)
  and its evaluation protocol (10 curve episodes, 20 per final condition, the same seeds), 80
  learning-curve points (one per 50 k steps: at least one per ARS update of up to 64 k). Each
  run keeps its policy at BUDGET_MILESTONES, each evaluated and exported as a finished run of
  that budget (spotbench.train.milestones), so that one 4 M run per seed says how each verdict
  moves with the budget; the 300 k milestone is the policy a verdict-study run of that seed
  ends with, where training reproduces.

- steer: steering policies (issue 41, docs/steering.md): ARS, SAC and PPO x 5 seeds on flat ground
  without contact sensing, the scenario most SpotMicro builds have (no foot switches), with
  velocity commands on (flat-no-contact-steer), STEER_STEPS env steps each, the verdict preset's
  trainer settings. Its runs are judged by how they track the named commands against the
  commanded open-loop gait (spotbench.evaluate.tracking; eval/tracking-*.json), not by eq. 5's
  return, which a commanded task does not pay.

Every preset trains in PyBullet; `engine` ("mujoco", `spotbench study --engine mujoco`) trains and
evaluates every run of a study, and its open-loop references, in that engine instead. A spec in
PyBullet is recorded without the key, as it was before the env had an engine, so that a study.json
without one (docs/quick-study, docs/verdict-study) means PyBullet and plans the same jobs.

Evaluation episodes of the paper and quick presets: the open-loop gait's 10 s return varies by
about 45 between flat-ground seeds (more on rough ground), so a learning-curve point of 10
episodes has a standard error near 14 and the paper preset's final evaluations (20 episodes, the
same seeds for every policy, so differences pair) resolve gains of about 20; the quick preset
halves both to stay within its 30 minutes. The paired held-out checks of scripts/learning_check.py
use 16 (flat) and 40 (rough) episodes.
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, field, fields, replace
from typing import Any

from spotbench.errors import UsageError
from spotbench.scenarios import SENSING, TERRAINS, parse_scenario, scenario_name
from spotbench.sim.config import DEFAULT_ENGINE, ENGINES
from spotbench.steering import TRACKING_SEEDS
from spotbench.train.hyperparams import ALGORITHMS, PAPER_TOTAL_STEPS, params_for

VERDICT_SAC_PRECISION = "bfloat16"
"""SAC's precision in the verdict study: explicit, so that a machine that continues the study trains
SAC as the first did (a machine without AMX or AVX-512 BF16 emulates bfloat16: slower, not
different); bfloat16 because the machine the study was sized for has AMX, and SAC's update is
most of the study's cost (spotbench.train.precision)."""


VERDICT_SCENARIOS = ("flat-contact", "rough-no-contact", "flat-no-contact", "rough-contact")
"""The verdict study's scenarios in the order it trained them: first the paper's easiest and
hardest (its first 30 runs), then the other two of Figure 2's four panels, appended so that the
committed study grows into them (study.runner.adds_scenarios) without changing a run it has."""


BUDGET_MILESTONES = (300_000, 1_000_000, 2_000_000)
"""The budget study's shorter budgets: the verdict study's, a quarter and half the paper's."""


STEER_STEPS = 300_000
"""The steering study's budget, one for all three algorithms (issue 41: at most 1 M), chosen from
its pilot (docs/steering.md: ARS and PPO seed 0 to 1 M with a 300 k milestone): at 300 k both
already track the ten named commands better than the commanded gait (ARS 0.025 and PPO 0.017 m/s
against the gait's 0.046, each gain over twice its standard error), and ARS's 1 M policy is only
0.005 m/s better than its 300 k one; 300 k is also the verdict study's budget, at a third of 1 M's
cost (9.7 core-hours against about 30 at the Intel Xeon's rates)."""


@dataclass(frozen=True)
class StudySpec:
    preset: str
    algos: tuple[str, ...]
    terrains: tuple[str, ...]
    sensing: tuple[str, ...]
    seeds: int
    steps: int
    horizon: int
    eval_points: int
    """Evaluations along each learning curve."""
    curve_episodes: int
    final_episodes: int
    """Episodes per post-training evaluation condition."""
    workers: int | None = None
    """Environment workers per run (None: all cores for a single run, 1 when runs share cores)."""
    hyperparams: dict[str, dict[str, Any]] = field(default_factory=dict)
    scenario_list: tuple[str, ...] = ()
    """The scenarios trained, when not every terrain x sensing pair ('flat-contact', ...); empty:
    the whole grid. Each must be a pair of `terrains` and `sensing`."""
    curve_episodes_by_terrain: dict[str, int] = field(default_factory=dict)
    """Learning-curve episodes of the runs trained on a terrain, where not curve_episodes."""
    final_episodes_by_terrain: dict[str, int] = field(default_factory=dict)
    """Episodes per evaluation condition on a terrain, where not final_episodes."""
    shareable: bool = False
    """Finished runs are exported pickle-free into RUN/export/ and their pickles and checkpoints
    deleted, and the study directory gets a .gitignore that keeps anything else out of git."""
    engine: str = DEFAULT_ENGINE
    """The physics engine of every run and reference of the study (spotbench.sim.config.ENGINES)."""
    milestones: tuple[int, ...] = ()
    """Shorter budgets at which each run's policy is kept, evaluated like the final one and (in a
    shareable study) exported (spotbench.train.milestones): RUN/milestones/<steps>/."""
    tracking_seeds: int = TRACKING_SEEDS
    """Held-out seeds per named command of a steering scenario's tracking evaluation
    (spotbench.evaluate.tracking); read only for steering scenarios. Fewer make a quicker, coarser
    check (a tiny test study); the paired test needs at least 2."""

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise UsageError(f"unknown engine {self.engine!r}: choose one of {', '.join(ENGINES)}")
        for name, values, allowed in (
            ("algos", self.algos, ALGORITHMS),
            ("terrains", self.terrains, TERRAINS),
            ("sensing", self.sensing, SENSING),
        ):
            if not values:
                raise UsageError(f"--{name} needs at least one value")
            bad = [v for v in values if v not in allowed]
            if bad:
                raise UsageError(f"unknown {name} {bad}: choose from {', '.join(allowed)}")
        for name in ("seeds", "steps", "horizon", "eval_points", "curve_episodes", "final_episodes", "tracking_seeds"):
            if getattr(self, name) < 1:
                raise UsageError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("curve_episodes_by_terrain", "final_episodes_by_terrain"):
            counts = getattr(self, name)
            if not isinstance(counts, dict):
                raise UsageError(f"{name} must map terrains to episode counts, got {counts!r}")
            for terrain, n in counts.items():
                if terrain not in TERRAINS:
                    raise UsageError(f"unknown terrain {terrain!r} in {name}: choose from {', '.join(TERRAINS)}")
                if not isinstance(n, int) or isinstance(n, bool) or n < 1:
                    raise UsageError(f"{name}[{terrain!r}] must be a positive whole number, got {n!r}")
        for sc in self.scenario_list:
            try:
                terrain, sensing = parse_scenario(sc)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
            if terrain not in self.terrains or sensing not in self.sensing:
                raise UsageError(
                    f"scenario {sc!r} is not one of the study's terrains ({', '.join(self.terrains)}) "
                    f"x sensing ({', '.join(self.sensing)})"
                )
        if len(set(self.scenario_list)) != len(self.scenario_list):
            raise UsageError(f"scenario_list names a scenario twice: {', '.join(self.scenario_list)}")
        if self.workers is not None and self.workers < 1:
            raise UsageError(f"workers must be positive, got {self.workers}")
        for algo, overrides in self.hyperparams.items():
            params_for(algo, overrides)  # validates names
        if any(not isinstance(m, int) or isinstance(m, bool) or not 0 < m < self.steps for m in self.milestones):
            raise UsageError(
                f"milestones must be whole numbers of env steps below the budget {self.steps}, got {self.milestones}"
            )

    @property
    def scenarios(self) -> list[str]:
        """The scenarios trained: scenario_list, or every terrain x sensing pair."""
        if self.scenario_list:
            return list(self.scenario_list)
        return [scenario_name(t, s) for t in self.terrains for s in self.sensing]

    def curve_episodes_on(self, terrain: str) -> int:
        """Learning-curve episodes of a run trained on `terrain`."""
        return self.curve_episodes_by_terrain.get(terrain, self.curve_episodes)

    def final_episodes_on(self, terrain: str) -> int:
        """Episodes of one post-training evaluation condition on `terrain`."""
        return self.final_episodes_by_terrain.get(terrain, self.final_episodes)

    def as_dict(self) -> dict[str, Any]:
        """The spec as study.json records it: without `engine` for PyBullet, as before the env had one,
        without `milestones` when there are none, and without `tracking_seeds` at its default."""
        record = asdict(self)
        if record["engine"] == DEFAULT_ENGINE:
            del record["engine"]
        if not record["milestones"]:
            del record["milestones"]  # as before studies had milestones
        if record["tracking_seeds"] == TRACKING_SEEDS:
            del record["tracking_seeds"]  # as before tracking could be made smaller
        return record

    @classmethod
    def from_dict(cls, record: Any, source: str = "study spec") -> StudySpec:
        """The inverse of as_dict (JSON lists become tuples); a UsageError naming `source` when
        `record` is not a spec of this version."""
        names = {f.name for f in fields(cls)}
        required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
        if not isinstance(record, dict) or not names >= set(record) >= required:
            keys = sorted(record) if isinstance(record, dict) else type(record).__name__
            raise UsageError(f"{source} is not a study spec: expected the keys {', '.join(sorted(names))}, got {keys}")
        try:
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})
        except (TypeError, ValueError, AttributeError, UsageError) as exc:
            raise UsageError(f"{source} is not a valid study spec: {exc}") from None


_VERDICT = StudySpec(
    preset="verdict",
    algos=ALGORITHMS,
    terrains=TERRAINS,
    sensing=SENSING,
    scenario_list=VERDICT_SCENARIOS,
    seeds=5,
    steps=300_000,
    horizon=500,
    eval_points=20,
    curve_episodes=10,
    curve_episodes_by_terrain={"rough": 20},
    final_episodes=20,
    final_episodes_by_terrain={"rough": 80},
    workers=1,
    hyperparams={"sac": {"precision": VERDICT_SAC_PRECISION}},
    shareable=True,
)
"""The verdict study (docs/verdict-study). The budget and steer presets are variations of it, so
that they share its trainer settings and evaluation protocol by construction (the budget issue's
"the verdict preset's trainer settings, and its evaluation protocol")."""

PRESETS: dict[str, StudySpec] = {
    "paper": StudySpec(
        preset="paper",
        algos=ALGORITHMS,
        terrains=TERRAINS,
        sensing=SENSING,
        seeds=5,
        steps=PAPER_TOTAL_STEPS,
        horizon=500,
        eval_points=20,
        curve_episodes=10,
        final_episodes=20,
    ),
    "quick": StudySpec(
        preset="quick",
        algos=ALGORITHMS,
        terrains=("flat",),
        sensing=SENSING,
        seeds=2,
        steps=30_000,
        horizon=200,
        eval_points=6,
        curve_episodes=5,
        final_episodes=10,
        workers=1,
    ),
    "verdict": _VERDICT,
    "budget": replace(
        _VERDICT,
        preset="budget",
        algos=("ars", "ppo"),
        terrains=("flat",),
        sensing=("contact",),
        scenario_list=("flat-contact",),
        steps=PAPER_TOTAL_STEPS,
        eval_points=80,
        milestones=BUDGET_MILESTONES,
    ),
    "steer": replace(
        _VERDICT,
        preset="steer",
        terrains=("flat",),
        sensing=("no-contact",),
        scenario_list=("flat-no-contact-steer",),
        steps=STEER_STEPS,
        curve_episodes_by_terrain={},  # flat only: the verdict preset's rough-ground counts are not read
        final_episodes_by_terrain={},
    ),
}


def make_spec(preset: str, **overrides: Any) -> StudySpec:
    """A preset with command-line overrides (None values are ignored). Overriding the terrains or
    the sensing of a preset with a scenario list keeps the listed scenarios that remain."""
    if preset not in PRESETS:
        raise UsageError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
    changes = {k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items() if v is not None}
    base = PRESETS[preset]
    if base.scenario_list and ("terrains" in changes or "sensing" in changes) and "scenario_list" not in changes:
        terrains, sensing = changes.get("terrains", base.terrains), changes.get("sensing", base.sensing)
        kept = tuple(
            sc for sc in base.scenario_list if parse_scenario(sc) in {(t, s) for t in terrains for s in sensing}
        )
        if not kept:
            raise UsageError(
                f"the {preset} preset trains {', '.join(base.scenario_list)}: none is left with terrains "
                f"{', '.join(terrains)} and sensing {', '.join(sensing)}"
            )
        changes["scenario_list"] = kept
    return replace(base, **changes)
