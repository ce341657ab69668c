"""Post-training evaluation (paper 4.3): deterministic episodes of a trained run, or of the
built-in open-loop gait, in a chosen terrain, sensing and randomization, with per-episode metrics
written next to the run.

Files: <dir>/eval/<terrain>-<sensing>-<randomized|nominal>.json with the episodes and their
summary. Seeds are fixed (spotbench.seeds.STUDY) and differ from the training curve's, so every
policy meets the same terrains, physics draws and sensor noise.

A run is evaluated in the physics engine it was trained in (its config.json's env.engine; a run
recorded before the env had an engine was trained in PyBullet). Evaluated in another engine
(`spotbench evaluate --engine`), its files go to <dir>/eval/<engine>/, so that they never replace
the run's own evaluations.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from spotbench.envs.config import env_config_for, run_engine
from spotbench.envs.rollout import Policy, evaluate_policy, open_loop_policy, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.fileio import read_json, write_json
from spotbench.scenarios import SENSING, TERRAINS, condition_name, parse_scenario, scenario_name
from spotbench.seeds import STUDY, block
from spotbench.sim.config import DEFAULT_ENGINE, ENGINES
from spotbench.train.policies import load_policy

RUN_CONFIG_KEYS = ("algo", "scenario", "seed", "env")


def eval_path(out_dir: Path, terrain: str, sensing: str, randomize: bool, engine: str | None = None) -> Path:
    """Where an evaluation is written: eval/<condition>.json in the run's own engine (None), or
    eval/<engine>/<condition>.json in another."""
    folder = Path(out_dir) / "eval"
    return (folder if engine is None else folder / engine) / f"{condition_name(terrain, sensing, randomize)}.json"


def _check(terrain: str, sensing: str, episodes: int) -> None:
    if terrain not in TERRAINS:
        raise UsageError(f"unknown terrain {terrain!r}: choose one of {', '.join(TERRAINS)}")
    if sensing not in SENSING:
        raise UsageError(f"unknown sensing {sensing!r}: choose one of {', '.join(SENSING)}")
    if episodes < 1:
        raise UsageError(f"episodes must be positive, got {episodes}")


def run_evaluation(
    policy: Policy,
    out_dir: Path,
    terrain: str,
    sensing: str,
    randomize: bool,
    episodes: int,
    horizon: int | None = None,
    label: str = "",
    engine: str = DEFAULT_ENGINE,
    path: Path | None = None,
) -> Path:
    """Evaluate `policy` in `engine` and write its episodes and summary to `path` (default:
    eval_path's for the run's own engine); returns the file written."""
    _check(terrain, sensing, episodes)
    config = env_config_for(scenario_name(terrain, sensing), horizon, engine=engine)
    if not randomize:
        config = replace(config, randomize=False)
    env = SpotMicroEnv(config=config)
    try:
        episodes_out = evaluate_policy(env, policy, block(STUDY, episodes))
    finally:
        env.close()
    path = path or eval_path(out_dir, terrain, sensing, randomize)
    write_json(
        path,
        {
            "policy": label,
            "terrain": terrain,
            "sensing": sensing,
            "randomize": randomize,
            "horizon": config.horizon,
            "engine": engine,
            "summary": summarize(episodes_out),
            "episodes": [e.as_dict() for e in episodes_out],
        },
    )
    return path


def evaluate_run(
    run_dir: Path,
    episodes: int = 10,
    terrain: str | None = None,
    sensing: str | None = None,
    randomize: bool = True,
    engine: str | None = None,
) -> Path:
    """Evaluate a finished run's final policy; terrain, sensing and engine default to its own
    (in another engine than its own, the file goes to eval/<engine>/). A policy's input size fixes
    its sensing: evaluating it under the other sensing is refused."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise UsageError(f"{run_dir} is not a run directory")
    path = run_dir / "config.json"
    config = read_json(path, keys=RUN_CONFIG_KEYS, what="a training run's config.json")
    try:
        own_terrain, own_sensing = parse_scenario(str(config["scenario"]))
        horizon = int(config["env"]["horizon"])
    except (ValueError, TypeError, KeyError):
        raise UsageError(f"corrupt file {path}: no valid 'scenario' and 'env.horizon'") from None
    own_engine = run_engine(config, path)
    terrain = terrain or own_terrain
    sensing = sensing or own_sensing
    engine = engine or own_engine
    if sensing != own_sensing:
        raise UsageError(
            f"{run_dir} was trained with sensing {own_sensing!r}; its policy cannot read {sensing!r} observations"
        )
    _check(terrain, sensing, episodes)
    if engine not in ENGINES:
        raise UsageError(f"unknown engine {engine!r}: choose one of {', '.join(ENGINES)}")
    label = f"{config['algo']} seed {config['seed']}"
    path = eval_path(run_dir, terrain, sensing, randomize, None if engine == own_engine else engine)
    return run_evaluation(
        load_policy(run_dir), run_dir, terrain, sensing, randomize, episodes, horizon, label, engine, path
    )


def evaluate_open_loop(
    out_dir: Path,
    terrain: str,
    sensing: str,
    randomize: bool = True,
    episodes: int = 10,
    horizon: int | None = None,
    engine: str = DEFAULT_ENGINE,
) -> Path:
    """The built-in reference policy (zero action), evaluated the same way, in `engine`."""
    return run_evaluation(
        open_loop_policy(), out_dir, terrain, sensing, randomize, episodes, horizon, "open-loop gait", engine
    )


def print_evaluation(path: Path) -> None:
    data = read_json(path)
    s = data["summary"]
    print(
        f"{data['policy']} on {condition_name(data['terrain'], data['sensing'], data['randomize'])} "
        f"in {data.get('engine', DEFAULT_ENGINE)}: {s['episodes']} episodes -> {path}"
    )
    for key, value in s.items():
        if key != "episodes":
            print(f"  {key:22} {value:10.4g}")
