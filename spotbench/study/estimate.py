"""What a study will cost before it runs (`spotbench study --dry-run`): its jobs, the environment
steps and updates per algorithm, and the core-hours and wall time they take, here and on a cluster.

The rates are measurements, not guesses: `rates.json` beside this file holds, per CPU measured,
the training rates of `benchmarks/training_speed.py` and the evaluation rates of `spotbench
bench`, with the machine they were measured on. A plan takes this CPU's measurement, else one of a
CPU with the same features (the AVX2-only AMD EPYC trains SAC 1.5 times slower than the Intel
Xeon with AVX-512 and AMX, so another kind's rates mislead), else the first; `python
benchmarks/training_speed.py --record` adds or replaces this CPU's.
Training cost is core-seconds per env step at the measured worker count nearest the job's (a run
on K workers measured at R steps/s costs K / R; PPO's is far from linear in K); evaluation is
single-core rollouts of full episodes, an upper bound since falls end episodes early.
Wall time assumes the jobs pack the cores perfectly and is never less than the longest job.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.machine import FAST_BF16_CPU_FLAGS, cpu_record, describe
from spotbench.scenarios import parse_scenario
from spotbench.steering import TRACKING_COMMANDS
from spotbench.study.jobs import Job, is_done
from spotbench.study.spec import StudySpec
from spotbench.train.hyperparams import ARSParams, PPOParams, SACParams, params_for

RATES_FILE = Path(__file__).with_name("rates.json")
DEFAULT_CLUSTER_CPUS = (16, 64, 256)


@dataclass(frozen=True)
class Rates:
    machine: str
    source: str
    train: dict[str, dict[int, float]]
    """algorithm -> {environment workers: training env steps/s} as measured."""
    evaluation: dict[str, float]
    """terrain -> single-core env steps/s."""
    cpu: dict[str, Any] | None = None
    """The CPU they were measured on (spotbench.machine.cpu_record), None where not recorded."""

    def train_core_s_per_step(self, algo: str, workers: int) -> float:
        """At the measured worker count nearest `workers` (the larger on a tie): a run's cores are
        not all busy all the time (PPO's epochs of updates run on one while its other workers
        wait), so its cost per step depends on how many it holds (the quick and verdict presets
        give each run one)."""
        measured = min(self.train[algo], key=lambda w: (abs(w - workers), -w))
        return measured / self.train[algo][measured]


def _rates(data: dict[str, Any]) -> Rates:
    return Rates(
        machine=data["machine"],
        source=data["source"],
        train={
            algo: {int(m["workers"]): float(m["env_steps_per_s"]) for m in measured}
            for algo, measured in data["train"].items()
        },
        evaluation={terrain: float(v) for terrain, v in data["eval_env_steps_per_s"].items()},
        cpu=data.get("cpu"),
    )


def _measurements(path: Path) -> list[dict[str, Any]]:
    return read_json(path, keys=("measurements",), what="measured training rates")["measurements"]


def load_rates(path: Path = RATES_FILE, cpu: dict[str, Any] | None = None) -> Rates:
    """The rates measured on `cpu` (default: this one), else on a CPU with its features, else the
    first recorded (format_plan then notes that they are another CPU's)."""
    cpu = cpu or cpu_record()
    found = _measurements(path)
    if not found:
        raise UsageError(f"{path} holds no measured rates: python benchmarks/training_speed.py --record measures them")
    flags = set(cpu.get("flags", ()))
    same_kind = [m for m in found if set((m.get("cpu") or {}).get("flags", ())) == flags]
    return _rates(next((m for m in found if same_cpu(m.get("cpu"), cpu)), (same_kind or found)[0]))


def same_cpu(a: dict[str, Any] | None, b: dict[str, Any] | None) -> bool:
    """Whether two CPU records (spotbench.machine.cpu_record) name the same CPU for its rates: the
    same model and flags, whatever else they hold (the committed rates.json's records predate the
    vendor, which the model name says in its wording anyway); None (not recorded) matches nothing."""
    if a is None or b is None:
        return False
    return a.get("model") == b.get("model") and set(a.get("flags", ())) == set(b.get("flags", ()))


def record_rates(measurement: dict[str, Any], path: Path = RATES_FILE) -> None:
    """Put `measurement` (with its "cpu") into rates.json in place of the one of the same CPU
    (same_cpu), keeping every other CPU's."""
    found = _measurements(path) if Path(path).is_file() else []
    kept = [m for m in found if not same_cpu(m.get("cpu"), measurement["cpu"])]
    write_json(path, {"measurements": [*kept, measurement]})


def updates(algo: str, steps: int, params: ARSParams | SACParams | PPOParams, horizon: int) -> int:
    """Updates one run makes: SAC's and PPO's gradient steps, ARS's policy updates (at least:
    episodes cut short by falls leave room for more)."""
    if isinstance(params, SACParams):
        return max(0, steps - params.learning_starts) * params.gradient_steps
    if isinstance(params, PPOParams):
        return (
            math.ceil(steps / params.rollout_length)
            * params.n_epochs
            * math.ceil(params.rollout_length / params.batch_size)
        )
    return steps // (2 * params.n_delta * horizon)


@dataclass(frozen=True)
class JobCost:
    job: Job
    train_steps: int
    eval_steps: int
    wall_s: float
    """On the job's own cores (job.cpus)."""
    train_wall_s: float = 0.0
    """Of wall_s, the training and its learning curve: what a finished run's status.json records."""

    @property
    def core_s(self) -> float:
        return self.wall_s * self.job.cpus


def left_to_train(job: Job) -> Job:
    """The job as far as cost goes: a run with a checkpoint has only its remaining env steps left
    (an unreadable checkpoint counts as none: the run starts again)."""
    try:
        done = int(json.loads((job.out_dir / "checkpoint" / "state.json").read_text())["env_steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return job
    return dataclasses.replace(job, steps=max(0, job.steps - done))


def job_cost(job: Job, rates: Rates) -> JobCost:
    episode = job.horizon
    own = parse_scenario(job.scenario)[0]
    final = [(c.terrain, c.episodes * episode) for c in job.conditions]
    final += [(own, job.tracking * len(TRACKING_COMMANDS) * episode)] if job.tracking else []
    if job.algo == "open-loop":
        evals, train_s, curve = final, 0.0, []
    else:
        curve_points = math.ceil(job.steps / job.eval_every) + 1
        evals = final * (1 + len(job.milestones))  # each milestone's policy meets the final conditions
        curve = [(own, (curve_points + 1) * job.curve_episodes * episode)]  # +1: the open-loop baseline
        train_s = job.steps * rates.train_core_s_per_step(job.algo, job.workers) / job.cpus
    curve_s = sum(n / rates.evaluation[terrain] for terrain, n in curve)
    eval_s = sum(n / rates.evaluation[terrain] for terrain, n in evals)
    return JobCost(
        job,
        job.steps if job.algo != "open-loop" else 0,
        sum(n for _, n in [*evals, *curve]),
        train_s + curve_s + eval_s,
        train_s + curve_s,
    )


def pool_wall_s(costs: Sequence[JobCost], slots: int) -> float:
    """The local process pool: `slots` jobs at a time, whatever each one's cores."""
    longest = max((c.wall_s for c in costs), default=0.0)
    return max(sum(c.wall_s for c in costs) / slots, longest)


def cluster_wall_s(costs: Sequence[JobCost], cpus: int) -> float:
    """A CPU-aware scheduler (Ray) on `cpus` cores: each job holds job.cpus of them."""
    longest = max((c.wall_s for c in costs), default=0.0)
    return max(sum(c.core_s for c in costs) / cpus, longest)


def _terrains(spec: StudySpec) -> list[str]:
    """The terrains the study evaluates on (its own and, for transfer, the other)."""
    from spotbench.scenarios import TERRAINS, evaluation_conditions, is_steering

    paper = [sc for sc in spec.scenarios if not is_steering(sc)]
    used = {c.terrain for sc in paper for c in evaluation_conditions(sc)}
    return [t for t in TERRAINS if t in used]


def _evaluation_text(spec: StudySpec) -> str:
    """What the final evaluations are: episodes per condition, and the steering scenarios' tracking."""
    from spotbench.scenarios import is_steering

    parts = []
    if _terrains(spec):
        parts.append(
            "evaluation episodes per condition: "
            + ", ".join(f"{t} {spec.final_episodes_on(t)}" for t in _terrains(spec))
        )
    if any(is_steering(sc) for sc in spec.scenarios):
        parts.append(f"tracking: {len(TRACKING_COMMANDS)} named commands x {spec.tracking_seeds} seeds")
    return "; ".join(parts)


def _trained_terrains(spec: StudySpec) -> list[str]:
    from spotbench.scenarios import parse_scenario

    trained = {parse_scenario(sc)[0] for sc in spec.scenarios}
    return [t for t in spec.terrains if t in trained]


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")


def duration(seconds: float) -> str:
    if seconds >= 2 * 86400:
        return f"{seconds / 86400:.1f} days"
    if seconds >= 2 * 3600:
        return f"{seconds / 3600:.1f} h"
    if seconds >= 120:
        return f"{seconds / 60:.0f} min"
    return f"{seconds:.0f} s"


def format_plan(
    spec: StudySpec,
    jobs: Sequence[Job],
    study_dir: Path,
    rates: Rates,
    cores: int,
    slots: int,
    cluster_cpus: Sequence[int] = DEFAULT_CLUSTER_CPUS,
    only: Sequence[str] | None = None,
    cpu: dict[str, Any] | None = None,
) -> str:
    """The dry-run report, as printed: `cores` and `slots` are this machine's and its local
    executor's jobs at a time; `only`, the algorithms selected to run now (study --only); `cpu`,
    this machine's CPU (default: spotbench.machine.cpu_record())."""
    todo = [job for job in jobs if not is_done(job)]
    costs = [job_cost(left_to_train(job), rates) for job in todo]
    runs = [job for job in jobs if job.algo != "open-loop"]
    algos = [a for a in spec.algos if only is None or a in only]
    lines = [
        f"study {spec.preset!r} into {study_dir} (dry run: nothing written)",
        f"{_count(len(jobs), 'job')}: {_count(len(jobs) - len(runs), 'open-loop reference')} "
        f"and {_count(len(runs), 'training run')} "
        f"({len(algos)} {'algorithm' if len(algos) == 1 else 'algorithms'} x {len(spec.scenarios)} scenarios "
        f"x {spec.seeds} seeds), {spec.steps:,} env steps each, {spec.horizon}-step episodes"
        + (f"; {len(jobs) - len(todo)} already done in {study_dir} (not counted)" if len(todo) < len(jobs) else ""),
        f"scenarios: {', '.join(spec.scenarios)}; "
        + _evaluation_text(spec)
        + f"; learning curve: {spec.eval_points} points of "
        + ", ".join(f"{spec.curve_episodes_on(t)} episodes ({t})" for t in _trained_terrains(spec)),
    ]
    if only is not None:
        rest = [a for a in spec.algos if a not in only]
        lines.append(
            f"only {', '.join(algos)} now (and the open-loop references); "
            + (f"{', '.join(rest)} left for a later call" if rest else "nothing left for later")
            + ": the study's spec is unchanged"
        )
    hyperparams = "; ".join(
        f"{a} " + ", ".join(f"{k}={v}" for k, v in o.items()) for a, o in spec.hyperparams.items() if o
    )
    if hyperparams or spec.shareable:
        table1 = (
            f"hyperparameters beyond Table 1's defaults: {hyperparams}" if hyperparams else "Table 1's hyperparameters"
        )
        shared = "; finished runs exported pickle-free, their pickles deleted (shareable)" if spec.shareable else ""
        lines.append(table1 + shared)
    resumed = [
        (job, job.steps - cost.job.steps) for job, cost in zip(todo, costs, strict=True) if cost.job.steps < job.steps
    ]
    if resumed:
        lines.append(
            "resuming from their checkpoints, counted by the env steps they have left: "
            + ", ".join(f"{job.label} at {done:,}" for job, done in resumed)
        )
    lines += ["", f"{'job':36} {'runs':>4} {'CPUs':>4} {'each':>10}"]
    groups: dict[tuple[str, str], list[JobCost]] = {}
    for cost in costs:
        groups.setdefault((cost.job.algo, cost.job.scenario), []).append(cost)
    for (algo, scenario), group in groups.items():
        seeds = "" if algo == "open-loop" else f" seeds {','.join(str(c.job.seed) for c in group)}"
        lines.append(
            f"{algo + ' ' + scenario + seeds:36} {len(group):4d} {group[0].job.cpus:4d} "
            f"{duration(max(c.wall_s for c in group)):>10}"
        )
    lines += [
        "",
        (
            f"{'algorithm':10} {'runs':>4} {'train env steps':>16} {'eval env steps':>15} "
            f"{'updates':>18} {'core-hours':>10}"
        ),
    ]
    for algo in (*algos, "open-loop"):
        group = [c for c in costs if c.job.algo == algo]
        if not group:
            continue
        count = ""
        if algo != "open-loop":
            n = sum(updates(algo, c.job.steps, params_for(algo, c.job.hyperparams), c.job.horizon) for c in group)
            count = f">={n:,} policy" if algo == "ars" else f"{n:,} gradient"
        lines.append(
            f"{algo:10} {len(group):4d} {sum(c.train_steps for c in group):16,} "
            f"{sum(c.eval_steps for c in group):15,} {count:>18} {sum(c.core_s for c in group) / 3600:10,.1f}"
        )
    total = sum(c.core_s for c in costs)
    lines += [
        (
            f"{'total':10} {len(costs):4d} {sum(c.train_steps for c in costs):16,} "
            f"{sum(c.eval_steps for c in costs):15,} {'':>18} {total / 3600:10,.1f}"
        ),
        "(eval env steps: at most, episodes that fall end early; ARS's updates: at least, for the same reason)",
        "",
        (
            f"wall time, this machine ({cores} cores, local executor, {slots} {'job' if slots == 1 else 'jobs'} "
            f"at a time): {duration(pool_wall_s(costs, slots))}"
        ),
        f"wall time, Ray on this machine ({cores} CPUs): {duration(cluster_wall_s(costs, cores))}",
    ]
    for cpus in cluster_cpus:
        lines.append(f"wall time, Ray cluster of {cpus} CPUs: {duration(cluster_wall_s(costs, cpus))}")
    if costs:
        longest = max(costs, key=lambda c: c.wall_s)
        lines.append(f"  (never less than the longest job, {longest.job.label}: {duration(longest.wall_s)})")
    lines.append(f"rates: {rates.source}; measured on {rates.machine}")
    cpu = cpu or cpu_record()
    return "\n".join(lines + machine_notes(spec, algos, rates, cpu) + observed_notes(jobs, rates, cpu))


OBSERVED_TOLERANCE = 1.25
"""How far (as a ratio, either way) the study's own finished runs on this CPU may have taken from
what the rates plan before the plan says so."""


def observed_notes(jobs: Sequence[Job], rates: Rates, cpu: dict[str, Any]) -> list[str]:
    """What the study's finished runs on this CPU took against what the rates plan for them, per
    algorithm, where the two differ by more than OBSERVED_TOLERANCE: a benchmark's short run can
    miss what a long one meets (a slower host of the same model, work beside it), and the plan's
    reader should see the difference before trusting its times. The runs' own times are their
    status.json's wall_s (training and learning curve); the plan is not changed by them, so that
    it stays a function of the committed rates."""
    from spotbench.train.rundir import RunDir

    took: dict[str, list[tuple[float, float]]] = {}  # algorithm -> [(wall_s, planned s)] of its finished runs
    for job in jobs:
        run = RunDir(job.out_dir)
        if job.algo == "open-loop" or run.state() != "finished":
            continue
        record = read_json(run.status)
        if same_cpu(record.get("cpu"), cpu) and isinstance(record.get("wall_s"), int | float):
            took.setdefault(job.algo, []).append((float(record["wall_s"]), job_cost(job, rates).train_wall_s))
    notes = []
    for algo, pairs in took.items():
        wall, planned = sum(w for w, _ in pairs), sum(p for _, p in pairs)
        ratio = wall / planned if planned else 0.0
        if ratio and max(ratio, 1 / ratio) > OBSERVED_TOLERANCE:
            notes.append(
                f"note: this study's {_count(len(pairs), f'finished {algo} run')} on this CPU trained in "
                f"{duration(wall / len(pairs))} each on average (their status.json), where these rates plan "
                f"{duration(planned / len(pairs))}: {ratio:.2f} times the plan, and the times above may be off "
                "by as much"
            )
    return notes


def machine_notes(spec: StudySpec, algos: Sequence[str], rates: Rates, cpu: dict[str, Any]) -> list[str]:
    """What the plan's times cannot know: that the rates come from another CPU than this one, and
    that this CPU has no native bfloat16 for a precision the spec pins."""
    notes = []
    if not same_cpu(rates.cpu, cpu):
        measured = describe(rates.cpu) if rates.cpu else "a CPU they do not name"
        notes.append(
            f"note: the rates were measured on {measured}, not on this CPU, {describe(cpu)}: the times above are "
            "that CPU's; `python benchmarks/training_speed.py --record` measures this one's"
        )
    pinned = [a for a in algos if spec.hyperparams.get(a, {}).get("precision") == "bfloat16"]
    if pinned and not set(cpu.get("flags", ())) & FAST_BF16_CPU_FLAGS:
        notes.append(
            f"note: this CPU has no native bfloat16 and the spec pins {', '.join(pinned)} to it: its bfloat16 "
            "products are computed in float32 from bfloat16 operands here (the same numbers up to the order of "
            "the sums, at about float32's speed)"
        )
    return notes
