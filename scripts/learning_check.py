"""Does each algorithm learn, within the budgets this machine affords? "Learns" (DESIGN.md): the
final deterministic policy beats the open-loop gait, paired on held-out seeds never used in
training (same terrain, physics draw and sensor noise per seed), by more than twice the standard
error of the paired difference.

    python scripts/learning_check.py --out runs/learning_check [--only ppo-flat ...]
    python scripts/learning_check.py --smoke     # every check for a few hundred steps, into a temporary folder

Checks (issue 9): ARS within 300 k steps on flat terrain with contact sensing and within 600 k on
rough terrain without it; PPO within 500 k and SAC within 200 k on flat terrain with contact
sensing. Rough ground is noisier, so it gets more evaluation episodes. Budgets differ per
algorithm because SAC's updates make it about 20 times slower per step here; the study gives all
three the same budget. Writes <out>/learning_check.json and .md (with the command).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from spotbench.envs.config import env_config_for
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.evaluate.paired import paired_comparison
from spotbench.seeds import HELD_OUT, block
from spotbench.train.policies import load_policy
from spotbench.train.runner import train

CHECKS = {
    "ars-flat": ("ars", "flat-contact", 300_000, 16),
    "ars-rough": ("ars", "rough-no-contact", 600_000, 40),
    "ppo-flat": ("ppo", "flat-contact", 500_000, 16),
    "sac-flat": ("sac", "flat-contact", 200_000, 16),
}
"""name -> (algorithm, scenario, env-step budget, held-out evaluation episodes)."""
SMOKE = {
    "ars": ({"n_delta": 2, "n_top": 1}, 400),
    "ppo": ({"rollout_length": 256, "batch_size": 64}, 256),
    "sac": ({"learning_starts": 100, "buffer_size": 1000}, 150),
}
"""--smoke: per algorithm, overrides and a budget that run in seconds (50-step episodes, 2 held-out
episodes): that the script runs, not whether anything learns."""
SMOKE_HORIZON = 50


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/learning_check"))
    parser.add_argument("--only", nargs="+", choices=list(CHECKS), default=list(CHECKS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: 2 for SAC, else 1)")
    parser.add_argument(
        "--budget", action="append", default=[], metavar="CHECK=STEPS", help="a smaller budget for a check"
    )
    parser.add_argument("--smoke", action="store_true", help="a few hundred steps per check: check that it runs")
    args = parser.parse_args()
    if args.smoke:
        import atexit
        import shutil
        import tempfile

        args.out = Path(tempfile.mkdtemp(prefix="spotbench-learning-check-"))
        atexit.register(shutil.rmtree, args.out, ignore_errors=True)
    budgets = {name: SMOKE[check[0]][1] if args.smoke else check[2] for name, check in CHECKS.items()}
    for item in args.budget:
        name, _, steps = item.partition("=")
        if name not in CHECKS or not steps.isdigit():
            parser.error(f"--budget expects CHECK=STEPS with CHECK one of {list(CHECKS)}, got {item!r}")
        budgets[name] = int(steps)
    results_path = args.out / "learning_check.json"
    results = json.loads(results_path.read_text()) if results_path.is_file() else {}
    for name in args.only:
        algo, scenario_id, _, episodes = CHECKS[name]
        budget = budgets[name]
        horizon = SMOKE_HORIZON if args.smoke else None
        episodes = 2 if args.smoke else episodes
        run_dir = args.out / name
        started = time.time()
        train(
            algo,
            scenario_id,
            0,
            budget,
            run_dir,
            workers=args.workers,
            eval_every=budget // 10,
            eval_episodes=1 if args.smoke else 10,
            threads=args.threads or (2 if algo == "sac" and not args.smoke else 1),
            resume=True,
            progress=False,
            horizon=horizon,
            hyperparams=SMOKE[algo][0] if args.smoke else None,
        )
        env = SpotMicroEnv(config=env_config_for(scenario_id, horizon))
        try:
            paired = paired_comparison(env, load_policy(run_dir), block(HELD_OUT, episodes))
        finally:
            env.close()
        status = json.loads((run_dir / "status.json").read_text())
        results[name] = {
            "algo": algo,
            "scenario": scenario_id,
            "budget": budget,
            "env_steps": status["env_steps"],
            "train_wall_s": status["wall_s"],
            "this_call_s": time.time() - started,
            **paired.as_dict(),
        }
        print(json.dumps({name: results[name]}), flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        results_path.write_text(json.dumps(results, indent=2) + "\n")
    command = "python scripts/learning_check.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    lines = [
        f"Produced by `{command}`; gain = mean paired difference over the held-out seeds, learned = gain > 2 SE.",
        "",
        (
            "| check | scenario | budget | steps used | train wall s | episodes | open loop | policy | gain | 2 SE "
            "| learned | falls | mean abs(a) | step change |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['scenario']} | {r['budget']} | {r['env_steps']} | {r['train_wall_s']:.0f} | "
            f"{r['episodes']} | {r['open_loop_return']:.1f} | "
            f"{r['policy_return']:.1f} | {r['gain']:+.1f} | {2 * r['gain_se']:.1f} | "
            f"{'yes' if r['learned'] else 'no'} | {r['policy_falls']} | "
            f"{r['mean_abs_action']:.3f} | {r['action_change']:.3f} |"
        )
    (args.out / "learning_check.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
