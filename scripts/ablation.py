"""Candidate fixes for SAC and PPO, side by side at one budget, one training seed and the same
held-out evaluation seeds, each paired with the open-loop gait:

    python scripts/ablation.py --algo ppo --steps 100000 --out runs/ablation
    python scripts/ablation.py --algo ppo --steps 100000 --only table1 low-std
    python scripts/ablation.py --algo sac --smoke     # one candidate, a few hundred steps: that it runs

Writes <out>/<algo>-ablation.md (the table, with the command that produced it) and .json; a
later call adds its candidates to the results already there.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from spotbench.envs.config import env_config_for
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.evaluate.paired import open_loop_returns, paired_comparison
from spotbench.gait.bezier import GaitConfig
from spotbench.seeds import HELD_OUT, block
from spotbench.train.hyperparams import params_for
from spotbench.train.policies import load_policy
from spotbench.train.runner import train
from spotbench.train.spec import json_round_trip

SCENARIO = "flat-contact"
TABLE1 = {"normalize_observations": False, "initial_action_std": 0.2}
"""The settings as they stood before this ablation (Table 1 plus an initial std of 0.2)."""
UNFILTERED = GaitConfig(action_filter_hz=0.0)
"""The paper's environment: actions reach the gait unfiltered."""
FILTERED = GaitConfig(action_filter_hz=4.0)
"""The default since this ablation."""
PLAIN_SAC = {
    "actor_delay": 0,
    "n_steps": 1,
    "actor_learning_rate": None,
    "temporal_smoothness": 0.0,
    "spatial_smoothness": 0.0,
}
"""SB3's SAC update, before spotbench.train.sac's changes."""
DELAYED = {**PLAIN_SAC, "actor_delay": 10_000}
"""Only the actor's delay."""
CANDIDATES: dict[str, dict[str, tuple[dict[str, Any], dict[str, Any]]]] = {
    "ppo": {
        "table1": (TABLE1, {"gait": UNFILTERED}),
        "obs-norm": ({"initial_action_std": 0.2}, {"gait": UNFILTERED}),
        "obs+reward-norm": ({"initial_action_std": 0.2, "normalize_rewards": True}, {"gait": UNFILTERED}),
        "low-std": ({"initial_action_std": 0.018, "normalize_rewards": True}, {"gait": UNFILTERED}),
        "low-std-no-reward-norm": ({"initial_action_std": 0.018}, {"gait": UNFILTERED}),
        "filter-4hz": ({"initial_action_std": 0.2}, {"gait": FILTERED}),
        "filter-4hz-std-0.1": ({"initial_action_std": 0.1}, {"gait": FILTERED}),
        "filter-4hz-std-0.1-reward-norm": ({"initial_action_std": 0.1, "normalize_rewards": True}, {"gait": FILTERED}),
        "filter-4hz-last-action": ({"initial_action_std": 0.2}, {"gait": FILTERED, "last_action_observation": True}),
    },
    "sac": {
        "table1": ({**TABLE1, **PLAIN_SAC}, {"gait": UNFILTERED}),
        "obs-norm": ({"initial_action_std": 0.2, **PLAIN_SAC}, {"gait": UNFILTERED}),
        "low-std": (
            {"initial_action_std": 0.02, "target_entropy_per_action": -2.5, **PLAIN_SAC},
            {"gait": UNFILTERED},
        ),
        "filter-4hz": ({"initial_action_std": 0.2, **PLAIN_SAC}, {"gait": FILTERED}),
        "filter-4hz-std-0.1": (
            {"initial_action_std": 0.1, "target_entropy_per_action": -0.9, **PLAIN_SAC},
            {"gait": FILTERED},
        ),
        "filter-4hz-last-action": (
            {"initial_action_std": 0.2, **PLAIN_SAC},
            {"gait": FILTERED, "last_action_observation": True},
        ),
        "filter-4hz-warmup-10k": (
            {"initial_action_std": 0.2, "learning_starts": 10_000, **PLAIN_SAC},
            {"gait": FILTERED},
        ),
        "filter-4hz-critic-first-10k": (DELAYED, {"gait": FILTERED}),
        "caps-1": ({**DELAYED, "temporal_smoothness": 1.0, "spatial_smoothness": 1.0}, {"gait": FILTERED}),
        "caps-10": ({**DELAYED, "temporal_smoothness": 10.0, "spatial_smoothness": 10.0}, {"gait": FILTERED}),
        "caps-10-nstep-5": (
            {**DELAYED, "n_steps": 5, "temporal_smoothness": 10.0, "spatial_smoothness": 10.0},
            {"gait": FILTERED},
        ),
        "nstep-5": ({**DELAYED, "n_steps": 5}, {"gait": FILTERED}),
        "caps-10-actor-lr-3e-5": (
            {**DELAYED, "actor_learning_rate": 3e-5, "temporal_smoothness": 10.0, "spatial_smoothness": 10.0},
            {"gait": FILTERED},
        ),
    },
}
"""name -> (hyperparameter overrides, environment overrides) per algorithm; environment
overrides apply to every algorithm of a comparison alike."""
SMOKE = {
    "ppo": ({"rollout_length": 256, "batch_size": 64}, 300),
    "sac": ({"learning_starts": 100, "buffer_size": 1000}, 150),
}
"""--smoke: overrides added to the first candidate's and a budget of a few hundred steps, trained
in 50-step episodes into a temporary folder, 2 held-out episodes: that it runs, not what it finds."""
SMOKE_HORIZON = 50


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", choices=sorted(CANDIDATES), required=True)
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--episodes", type=int, default=12, help="held-out paired evaluation episodes")
    parser.add_argument("--only", nargs="+", default=None, help="candidate names to run")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: 2 for SAC, else 1)")
    parser.add_argument("--out", type=Path, default=Path("runs/ablation"))
    parser.add_argument("--table-only", action="store_true", help="rewrite the table from the results on disk")
    parser.add_argument("--smoke", action="store_true", help="one candidate, a few hundred steps: check that it runs")
    args = parser.parse_args()
    horizon = None
    if args.smoke:
        import atexit
        import shutil
        import tempfile

        args.steps, args.episodes, horizon = SMOKE[args.algo][1], 2, SMOKE_HORIZON
        args.out = Path(tempfile.mkdtemp(prefix="spotbench-ablation-"))
        atexit.register(shutil.rmtree, args.out, ignore_errors=True)
        args.only = args.only or list(CANDIDATES[args.algo])[:1]
    names = args.only or list(CANDIDATES[args.algo])
    unknown = set(names) - set(CANDIDATES[args.algo])
    if unknown:
        parser.error(f"unknown candidates {sorted(unknown)}: known are {list(CANDIDATES[args.algo])}")
    seeds = block(HELD_OUT, args.episodes)
    results_path = args.out / f"{args.algo}-ablation.json"
    results: dict[str, dict] = json.loads(results_path.read_text()) if results_path.is_file() else {}
    for name in [] if args.table_only else names:
        hyper, env_over = CANDIDATES[args.algo][name]
        if args.smoke:
            hyper = {**hyper, **SMOKE[args.algo][0]}
        run_dir = args.out / f"{args.algo}-{name}"
        started = time.time()
        train(
            args.algo,
            SCENARIO,
            0,
            args.steps,
            run_dir,
            workers=args.workers,
            hyperparams=hyper,
            env_overrides=env_over,
            horizon=horizon,
            eval_every=args.steps // 5,
            resume=True,
            progress=False,
            threads=args.threads or (2 if args.algo == "sac" and not args.smoke else 1),
        )
        env = SpotMicroEnv(config=env_config_for(SCENARIO, horizon, **env_over))
        try:
            result = paired_comparison(env, load_policy(run_dir), seeds, open_loop_returns(env, seeds))
        finally:
            env.close()
        results[name] = {
            "hyperparams": json.loads((run_dir / "config.json").read_text())["hyperparams"],
            "env": {k: (f"{v}" if k == "gait" else v) for k, v in env_over.items()},
            "seconds": time.time() - started,
            **result.as_dict(),
        }
        print(json.dumps({name: results[name]}), flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        results_path.write_text(json.dumps(results, indent=2) + "\n")  # kept if a later candidate is stopped
    command = "python scripts/ablation.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    lines = [
        (
            f"# {args.algo.upper()} ablation: {args.steps} env steps, training seed 0, "
            f"{args.episodes} held-out seeds ({SCENARIO})"
        ),
        "",
        f"Produced by `{command}`. Gain: policy return minus open-loop return, paired per seed; learned: gain > 2 SE.",
        "",
        (
            "| candidate | settings (where they differ from today's defaults) | open loop | policy | gain | 2 SE "
            "| learned | falls | mean abs(a) "
            "| at bounds | step change |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    defaults = json_round_trip(asdict(params_for(args.algo)))
    for name, r in results.items():
        changed = {k: v for k, v in r["hyperparams"].items() if defaults.get(k) != v}
        settings = ", ".join(f"{k}={v}" for k, v in {**changed, **r["env"]}.items())
        for gait in (FILTERED, UNFILTERED):
            settings = settings.replace(f"gait={gait}", f"action filter {gait.action_filter_hz:g} Hz")
        lines.append(
            f"| {name} | {settings} | {r['open_loop_return']:.1f} | {r['policy_return']:.1f} | {r['gain']:+.1f} | "
            f"{2 * r['gain_se']:.1f} | "
            f"{'yes' if r['learned'] else 'no'} | {r['policy_falls']} | {r['mean_abs_action']:.3f} | "
            f"{r['action_at_bounds']:.1%} | {r['action_change']:.3f} |"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{args.algo}-ablation.md").write_text("\n".join(lines) + "\n")
    results_path.write_text(json.dumps(results, indent=2) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
