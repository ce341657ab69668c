"""What a study runs: the grid algorithms x terrains x sensing x seeds, each run's budget, and how
it is evaluated. Two presets:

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

Evaluation episodes: the open-loop gait's 10 s return varies by about 45 between flat-ground seeds
(more on rough ground), so a learning-curve point of 10 episodes has a standard error near 14 and
the paper preset's final evaluations (20 episodes, the same seeds for every policy, so differences
pair) resolve gains of about 20; the quick preset halves both to stay within its 30 minutes. The
paired held-out checks of scripts/learning_check.py use 16 (flat) and 40 (rough) episodes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from spotbench.errors import UsageError
from spotbench.scenarios import SENSING, TERRAINS, scenario_name
from spotbench.train.hyperparams import ALGORITHMS, PAPER_TOTAL_STEPS, params_for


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

    def __post_init__(self) -> None:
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
        for name in ("seeds", "steps", "horizon", "eval_points", "curve_episodes", "final_episodes"):
            if getattr(self, name) < 1:
                raise UsageError(f"{name} must be positive, got {getattr(self, name)}")
        if self.workers is not None and self.workers < 1:
            raise UsageError(f"workers must be positive, got {self.workers}")
        for algo, overrides in self.hyperparams.items():
            params_for(algo, overrides)  # validates names

    @property
    def scenarios(self) -> list[str]:
        return [scenario_name(t, s) for t in self.terrains for s in self.sensing]

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, record: Any, source: str = "study spec") -> StudySpec:
        """The inverse of as_dict (JSON lists become tuples); a UsageError naming `source` when
        `record` is not a spec of this version."""
        names = {f.name for f in fields(cls)}
        required = names - {"workers", "hyperparams"}
        if not isinstance(record, dict) or not names >= set(record) >= required:
            keys = sorted(record) if isinstance(record, dict) else type(record).__name__
            raise UsageError(f"{source} is not a study spec: expected the keys {', '.join(sorted(names))}, got {keys}")
        try:
            return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in record.items()})
        except (TypeError, ValueError, AttributeError, UsageError) as exc:
            raise UsageError(f"{source} is not a valid study spec: {exc}") from None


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
}


def make_spec(preset: str, **overrides: Any) -> StudySpec:
    """A preset with command-line overrides (None values are ignored)."""
    if preset not in PRESETS:
        raise UsageError(f"unknown preset {preset!r}: choose one of {', '.join(PRESETS)}")
    changes = {k: (tuple(v) if isinstance(v, list) else v) for k, v in overrides.items() if v is not None}
    return replace(PRESETS[preset], **changes)
