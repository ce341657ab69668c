"""`spotbench walk`: the open-loop Bezier trot, or a trained policy (`--policy`), measured the way
every policy is; as a table, JSON, a GIF or in PyBullet's window (spotbench/evaluate/watch.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spotbench.envs.config import REWARD_TERMS
from spotbench.envs.rollout import summarize
from spotbench.errors import UsageError
from spotbench.evaluate.watch import OPEN_LOOP, load_walker, walk_episodes, write_gif


def walk(
    terrain: str = "flat",
    seconds: float = 10.0,
    episodes: int = 3,
    seed: int = 0,
    randomize: bool = True,
    gif: Path | None = None,
    policy: Path | None = None,
    gui: bool = False,
    engine: str | None = None,
) -> dict:
    """Run the zero-action gait, or the policy at `policy` (a run directory or an export), for
    `episodes` episodes of `seconds` in `engine` (default: the one the policy was trained in,
    PyBullet for the open-loop gait) and return per-episode and mean figures. With `gif`, the
    first episode is rendered to an animated GIF; with `gui`, every episode plays in the engine's
    window in real time."""
    if gif is not None and gif.suffix.lower() != ".gif":
        raise UsageError(f"--gif must name a .gif file, got {gif}")
    if gif is not None and gui:
        raise UsageError("--gif and --gui: choose one (the GIF is rendered off-screen)")
    walker = load_walker(policy)
    frames: list[np.ndarray] | None = [] if gif is not None else None
    engine = engine or walker.engine
    rows = walk_episodes(walker, terrain, seconds, episodes, seed, randomize, frames=frames, gui=gui, engine=engine)
    if gif is not None and frames:
        write_gif(gif, frames, walker.env_config(terrain, randomize).control_dt)
    per_episode = [
        {
            "seed": seed + i,
            "distance": m.distance,
            "mean_forward_velocity": m.mean_forward_velocity,
            "fell": m.fall,
            "return": m.episode_return,
            "reward_terms": m.reward_terms,
        }
        for i, m in enumerate(rows)
    ]
    summary = summarize(rows)
    return {
        "policy": walker.label,
        "policy_path": str(policy) if policy is not None else None,
        "terrain": terrain,
        "engine": engine,
        "randomize": randomize,
        "seconds": seconds,
        "episodes": per_episode,
        "mean_distance": summary["distance"],
        "mean_forward_velocity": summary["mean_forward_velocity"],
        "falls": int(sum(m.fall for m in rows)),
        "reward_terms": {k: float(np.mean([m.reward_terms[k] for m in rows])) for k in REWARD_TERMS},
        "gif": str(gif) if gif else None,
    }


def print_walk(result: dict) -> None:
    what = "open-loop trot" if result["policy"] == OPEN_LOOP else f"policy {result['policy']} ({result['policy_path']})"
    print(
        f"{what} on {result['terrain']} terrain, {result['seconds']:g} s episodes, "
        f"randomization {'on' if result['randomize'] else 'off'}, engine {result['engine']}"
    )
    print(
        f"{'seed':>5} {'distance m':>11} {'speed m/s':>10} {'fell':>5} {'return':>8}  "
        + " ".join(f"{k:>10}" for k in REWARD_TERMS)
    )
    for e in result["episodes"]:
        terms = " ".join(f"{e['reward_terms'][k]:10.2f}" for k in REWARD_TERMS)
        print(
            f"{e['seed']:5d} {e['distance']:11.2f} {e['mean_forward_velocity']:10.3f} "
            f"{str(e['fell']):>5} {e['return']:8.1f}  {terms}"
        )
    print(
        f"mean distance {result['mean_distance']:.2f} m, mean speed {result['mean_forward_velocity']:.3f} m/s, "
        f"falls {result['falls']}/{len(result['episodes'])}"
    )
    if result["gif"]:
        print(f"animation: {result['gif']}")
