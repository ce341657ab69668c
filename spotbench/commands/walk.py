"""`spotbench walk`: the open-loop Bezier trot, measured the way every policy is."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from spotbench.envs.config import REWARD_TERMS, scenario
from spotbench.envs.rollout import open_loop_policy, run_episode, summarize
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.fileio import atomic_path


def walk(
    terrain: str = "flat",
    seconds: float = 10.0,
    episodes: int = 3,
    seed: int = 0,
    randomize: bool = True,
    gif: Path | None = None,
) -> dict:
    """Run the zero-action gait for `episodes` episodes of `seconds` and return per-episode and
    mean figures. With `gif`, the first episode is rendered to an animated GIF."""
    if gif is not None and gif.suffix.lower() != ".gif":
        raise UsageError(f"--gif must name a .gif file, got {gif}")
    config = scenario(terrain, randomize=randomize)
    config = replace(config, horizon=max(1, int(round(seconds / config.control_dt))))
    env = SpotMicroEnv(config=config, render_mode="rgb_array" if gif else None)
    policy = open_loop_policy()
    rows = []
    try:
        for i in range(episodes):
            frames: list | None = [] if (gif is not None and i == 0) else None
            m = run_episode(env, policy, seed=seed + i, frames=frames)
            rows.append(m)
            if frames:
                _write_gif(gif, frames[::2], fps=int(round(0.5 / env.dt)))
    finally:
        env.close()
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
        "terrain": terrain,
        "randomize": randomize,
        "seconds": seconds,
        "episodes": per_episode,
        "mean_distance": summary["distance"],
        "mean_forward_velocity": summary["mean_forward_velocity"],
        "falls": int(sum(m.fall for m in rows)),
        "reward_terms": {k: float(np.mean([m.reward_terms[k] for m in rows])) for k in REWARD_TERMS},
        "gif": str(gif) if gif else None,
    }


def _write_gif(path: Path, frames: list[np.ndarray], fps: int) -> None:
    import imageio.v3 as iio

    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=int(1000 / fps), loop=0)


def print_walk(result: dict) -> None:
    print(
        f"open-loop trot on {result['terrain']} terrain, {result['seconds']:g} s episodes, "
        f"randomization {'on' if result['randomize'] else 'off'}"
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
