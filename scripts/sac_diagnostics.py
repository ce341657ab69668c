"""What a trained SAC run's policy and critic do, the measurements behind spotbench/train/sac.py:

    python scripts/sac_diagnostics.py RUN_DIR [--snapshot sac_8192_steps.zip] [--episodes 6]
    python scripts/sac_diagnostics.py --smoke     # a tiny SAC run of its own, 50-step episodes: that it runs

1. Jitter, and where it comes from: the final deterministic policy paired with the open-loop gait
   as it is, with ideal sensors (if it still jitters, the jitter is a closed-loop oscillation,
   not sensor noise passed on), and with an extra low-pass on its output (how much of its loss
   the jitter is).
2. Whether the critic's action-gradient carries signal at the gait: from a model snapshot (one
   taken before the actor first moves shows what the actor starts to follow), the mean over the
   open-loop gait's states of dQ/da at a = 0; then the gait with a constant offset along that
   direction and against it, paired with the plain gait.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import torch

from spotbench.envs.config import env_config_for
from spotbench.envs.rollout import Policy, evaluate_policy, open_loop_policy
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.evaluate.paired import paired_comparison
from spotbench.seeds import HELD_OUT, block
from spotbench.sim.sensors import NoiseConfig
from spotbench.train.policies import NORMALIZER_FILE, load_normalizer, load_policy
from spotbench.train.sac import SmoothSAC

SCENARIO = "flat-contact"
HORIZON: int | None = None
"""Episode length of every evaluation (None: the scenario's); --smoke sets 50."""
SMOKE = {"learning_starts": 100, "buffer_size": 1000, "checkpoint_every": 100}
"""--smoke: a SAC run of 150 steps with a snapshot, trained into a temporary folder."""


def low_passed(policy: Policy, alpha: float) -> Policy:
    """`policy` followed by y += alpha (a - y), restarted at the zero action when an episode
    starts (the gait's phases all read 0 only at a reset)."""
    state = {"y": np.zeros(14)}

    def act(obs: np.ndarray) -> np.ndarray:
        if not obs[8:12].any():
            state["y"] = np.zeros(14)
        state["y"] = state["y"] + alpha * (np.asarray(policy(obs), dtype=float) - state["y"])
        return state["y"]

    return act


def jitter(run: Path, seeds: list[int]) -> None:
    policy = load_policy(run)
    config = env_config_for(SCENARIO, HORIZON)
    rows = [
        ("as trained", config, policy),
        ("ideal sensors", dataclasses.replace(config, noise=NoiseConfig.ideal()), policy),
        ("extra low-pass, alpha 0.1", config, low_passed(policy, 0.1)),
    ]
    print("| policy | open loop | policy | gain | 2 SE | mean abs(a) | step change |\n|---|---|---|---|---|---|---|")
    for name, cfg, pol in rows:
        env = SpotMicroEnv(config=cfg)
        try:
            r = paired_comparison(env, pol, seeds)
        finally:
            env.close()
        print(
            f"| {name} | {r.open_loop_return:.1f} | {r.policy_return:.1f} | {r.gain:+.1f} | {2 * r.gain_se:.1f} "
            f"| {r.mean_abs_action:.3f} | {r.action_change:.3f} |"
        )


def critic_direction(run: Path, snapshot: str, seeds: list[int]) -> None:
    normalizer = load_normalizer(run / NORMALIZER_FILE)
    model = SmoothSAC.load(run / "snapshots" / snapshot, device="cpu")
    env = SpotMicroEnv(config=env_config_for(SCENARIO, HORIZON))
    try:
        states: list[np.ndarray] = []
        gait = open_loop_policy()

        def recorded(obs: np.ndarray) -> np.ndarray:
            states.append(normalizer.normalize_obs(obs))
            return gait(obs)

        base = np.array([m.episode_return for m in evaluate_policy(env, recorded, seeds)])
        obs = torch.as_tensor(np.array(states), dtype=torch.float32)
        actions = torch.zeros(len(obs), 14, requires_grad=True)
        torch.min(*model.critic(obs, actions)).sum().backward()
        grads = actions.grad.numpy()
        mean = grads.mean(0)
        print(
            f"\ncritic of {snapshot}: |mean dQ/da| {np.linalg.norm(mean):.2f}, "
            f"mean |dQ/da| per state {np.linalg.norm(grads, axis=1).mean():.2f}"
        )
        direction = mean / np.linalg.norm(mean)
        print("| constant offset | return | paired gain | 2 SE |\n|---|---|---|---|")
        for size in (0.05, 0.1, -0.05, -0.1):
            offset = (size * direction).astype(np.float32)
            r = np.array([m.episode_return for m in evaluate_policy(env, lambda o, a=offset: a, seeds)])
            d = r - base
            se2 = 2 * d.std(ddof=1) / np.sqrt(len(d))
            print(f"| {size:+.2f} x direction | {r.mean():.1f} | {d.mean():+.1f} | {se2:.1f} |")
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, nargs="?", help="a SAC run directory (training finished)")
    parser.add_argument("--snapshot", default=None, help="a file in RUN/snapshots for the critic check")
    parser.add_argument("--episodes", type=int, default=6, help="held-out paired evaluation episodes")
    parser.add_argument("--smoke", action="store_true", help="a tiny SAC run of its own: check that it runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.smoke:
        global HORIZON
        import atexit
        import shutil
        import tempfile

        from spotbench.train.runner import train

        HORIZON, args.episodes = 50, 2
        folder = Path(tempfile.mkdtemp(prefix="spotbench-sac-diagnostics-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        args.run = train(
            "sac",
            SCENARIO,
            0,
            150,
            folder / "sac",
            workers=1,
            eval_every=150,
            eval_episodes=1,
            horizon=HORIZON,
            hyperparams=SMOKE,
            progress=False,
        )
        args.snapshot = args.snapshot or sorted(p.name for p in (args.run / "snapshots").iterdir())[0]
    if args.run is None:
        parser.error("a SAC run directory is required")
    seeds = block(HELD_OUT, args.episodes)
    jitter(args.run, seeds)
    if args.snapshot:
        critic_direction(args.run, args.snapshot, seeds[:4])


if __name__ == "__main__":
    main()
