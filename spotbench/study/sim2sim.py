"""A study's sim-to-sim results (`spotbench sim2sim STUDY_DIR`): RUN/eval/sim2sim.json for every
finished run that keeps a policy (its pickle-free export, or its model), from
spotbench/evaluate/sim2sim.py, on the run's own terrain, for the study's episode length, with as
many episodes as the study evaluates each condition on that terrain unless told otherwise.

Idempotent: a run that has the file is skipped, so that a second call, or one after more runs have
finished, computes only what is missing; the file is written atomically, under the run's lock (the
one `spotbench study` takes), so that it never meets a run being exported or pruned. The open-loop
gait's episodes are run once per scenario and shared by its runs (the same seeds, the same
environment). The report's transfer section (report/build.py) reads these files.

A steering scenario's runs ('-steer') are also tracked on the named commands in both engines
(spotbench.evaluate.sim2sim's "tracking" entry: the study's tracking_seeds per command, as its
own tracking evaluation, unless told otherwise), the commanded gait's tracking likewise run once
per scenario and shared.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from spotbench.envs.rollout import EpisodeMetrics
from spotbench.errors import UsageError
from spotbench.evaluate.sim2sim import RESULT_FILE, choose_commands, episode_seconds, sim2sim, tracking_episodes
from spotbench.evaluate.tracking import TrackingEpisode
from spotbench.evaluate.watch import load_walker
from spotbench.fileio import write_json
from spotbench.scenarios import is_steering, parse_scenario
from spotbench.study.jobs import _locked
from spotbench.study.layout import load_spec, run_dir
from spotbench.study.share import keeps_policy
from spotbench.train.rundir import RunDir


def result_path(run: Path) -> Path:
    """Where a run keeps its sim-to-sim result."""
    return Path(run) / "eval" / RESULT_FILE


def check_tracking_options(
    study_dir: Path, scenarios: Sequence[str], tracking_seeds: int | None, commands: Sequence[str] | None
) -> None:
    """A UsageError for tracking options given to a study without a steering scenario, or for an
    unknown command, before any run is evaluated."""
    given = [name for name, value in (("--tracking-seeds", tracking_seeds), ("--commands", commands)) if value]
    if given and not any(is_steering(sc) for sc in scenarios):
        raise UsageError(
            f"{' '.join(given)}: the study {study_dir} has no steering scenario ('-steer'): nothing to track"
        )
    choose_commands(commands)


def sim2sim_study(
    study_dir: Path,
    episodes: int | None = None,
    log: Callable[[str], None] = print,
    progress: Callable[[str], None] | None = None,
    tracking_seeds: int | None = None,
    commands: Sequence[str] | None = None,
) -> list[Path]:
    """Write RUN/eval/sim2sim.json for every finished run of the study that keeps a policy and has
    none yet; `log` gets one line per run. Returns the files written. `tracking_seeds` and
    `commands` go to the steering scenarios' runs: a UsageError for a study that has none."""
    study_dir = Path(study_dir)
    spec = load_spec(study_dir)
    check_tracking_options(study_dir, spec.scenarios, tracking_seeds, commands)
    references: dict[str, dict[str, list[EpisodeMetrics]]] = {}
    tracked: dict[str, dict[str, list[TrackingEpisode]]] = {}
    written = []
    for scenario in spec.scenarios:
        terrain = parse_scenario(scenario)[0]
        count = episodes or spec.final_episodes_on(terrain)
        for algo in spec.algos:
            for seed in range(spec.seeds):
                run = run_dir(study_dir, algo, scenario, seed)
                label = f"{algo} {scenario} seed {seed}"
                if RunDir(run).state() != "finished":
                    log(f"{label}: not finished, skipped")
                    continue
                if result_path(run).is_file():
                    log(f"{label}: already has {result_path(run).relative_to(study_dir)}")
                    continue
                with _locked(run):
                    if not keeps_policy(run):
                        log(f"{label}: neither an export nor a model to evaluate, skipped")
                        continue
                    walker = load_walker(run)
                    seconds = episode_seconds(run, walker)
                    key = repr((count, walker.env_config(terrain, True, seconds)))
                    steer = walker.takes_command  # the tracking options are for the steering runs alone
                    result = sim2sim(
                        walker,
                        terrain,
                        seconds,
                        count,
                        references.get(key),
                        progress,
                        tracking_seeds=(tracking_seeds or spec.tracking_seeds) if steer else None,
                        commands=commands if steer else None,
                        tracking_reference=tracked.get(key),
                    )
                    references[key] = {
                        engine: [EpisodeMetrics(**e) for e in rows]
                        for engine, rows in result["episodes"]["open_loop"].items()
                    }
                    if "tracking" in result:
                        tracked[key] = {
                            engine: tracking_episodes(rows)
                            for engine, rows in result["tracking"]["episodes"]["open_loop"].items()
                        }
                    write_json(result_path(run), {"path": run.relative_to(study_dir).as_posix(), **result})
                written.append(result_path(run))
                log(f"{label}: {describe(result)} -> {result_path(run).relative_to(study_dir)}")
    return written


def describe(result: dict) -> str:
    """One line: the return in both engines, and whether the policy survives the change."""
    own, other = result["trained_in"], result["transferred_to"]
    r = result["gap"]["policy"]["return_mean"]
    relative = "" if r["relative"] is None else f" ({100 * r['relative']:+.1f} %)"
    survives = {
        None: f"does not beat the open-loop gait in {own}",
        True: f"beats the open-loop gait in {own} and in {other}: survives",
        False: f"beats the open-loop gait in {own}, not in {other}",
    }[result["survives"]]
    line = f"return {own} {r['own']:.4g} -> {other} {r['other']:.4g}{relative}; {survives}"
    if "tracking" not in result:
        return line
    t = result["tracking"]
    e = t["gap"]["policy"]["error"]
    tracks = {
        None: f"does not track in {own}",
        True: f"tracks in {own} and in {other}: survives",
        False: f"tracks in {own}, not in {other}",
    }[t["survives"]]
    return f"{line}; tracking error {own} {e['own']:.3g} -> {other} {e['other']:.3g} m/s; {tracks}"
