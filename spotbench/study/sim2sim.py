"""A study's sim-to-sim results (`spotbench sim2sim STUDY_DIR`): RUN/eval/sim2sim.json for every
finished run that keeps a policy (its pickle-free export, or its model), from
spotbench/evaluate/sim2sim.py, on the run's own terrain, for the study's episode length, with as
many episodes as the study evaluates each condition on that terrain unless told otherwise.

Idempotent: a run that has the file is skipped, so that a second call, or one after more runs have
finished, computes only what is missing; the file is written atomically, under the run's lock (the
one `spotbench study` takes), so that it never meets a run being exported or pruned. The open-loop
gait's episodes are run once per scenario and shared by its runs (the same seeds, the same
environment). The report's transfer section (report/build.py) reads these files.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from spotbench.envs.rollout import EpisodeMetrics
from spotbench.evaluate.sim2sim import RESULT_FILE, episode_seconds, sim2sim
from spotbench.evaluate.watch import load_walker
from spotbench.fileio import write_json
from spotbench.scenarios import parse_scenario
from spotbench.study.jobs import _locked
from spotbench.study.layout import load_spec, run_dir
from spotbench.study.share import keeps_policy
from spotbench.train.rundir import RunDir


def result_path(run: Path) -> Path:
    """Where a run keeps its sim-to-sim result."""
    return Path(run) / "eval" / RESULT_FILE


def sim2sim_study(
    study_dir: Path,
    episodes: int | None = None,
    log: Callable[[str], None] = print,
    progress: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write RUN/eval/sim2sim.json for every finished run of the study that keeps a policy and has
    none yet; `log` gets one line per run. Returns the files written."""
    study_dir = Path(study_dir)
    spec = load_spec(study_dir)
    references: dict[str, dict[str, list[EpisodeMetrics]]] = {}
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
                    result = sim2sim(walker, terrain, seconds, count, references.get(key), progress)
                    references[key] = {
                        engine: [EpisodeMetrics(**e) for e in rows]
                        for engine, rows in result["episodes"]["open_loop"].items()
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
    return f"return {own} {r['own']:.4g} -> {other} {r['other']:.4g}{relative}; {survives}"
